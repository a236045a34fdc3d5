//! Picking: the dataset point a frame draws at a pixel, found exactly.
//!
//! The frame's splat rule is run again on the CPU, in f64, for the one pixel:
//! every point of the nodes the converged frame draws that passes the
//! session's filter is projected and sized as both splat paths size it
//! (splat_lod.wgsl: the spacing of the deepest drawn level at its place,
//! `point_size × spacing × proj_scale / distance` clamped to the frame's
//! pixel range), its footprint is tested for the pixel with the compute
//! path's row spans (splat_compute.wgsl `span`, `row_span`), and the nearest
//! covering point wins, as the depth pass's `atomicMax` keeps it. The answer
//! is a point of the dataset, read back with every attribute
//! ([`crate::dataset::read_point`]), not a position rebuilt from a depth
//! buffer. Whether anything is drawn at the pixel is the frame's to say (its
//! linear depth, 0 where nothing is): a drawn pixel no splat covers is a gap
//! the hole fill closed from the covered pixels of its 9 × 9 window, so the
//! search widens to [`FILL_REACH_PX`] pixels around it, nearest first.

use super::session::{spacing_at, Session};
use crate::camera::Camera;
use crate::dataset::{DatasetError, NodeKey, NodePoints, SurveyPoint};
use crate::render::{FrameParams, RenderContext, RenderError, Renderer};
use glam::DVec3;

/// A picked point and where the frame has it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Picked {
    pub point: SurveyPoint,
    /// View distance from the eye, world units.
    pub distance: f64,
    /// Pixels between the asked pixel and the nearest pixel the point's splat covers (0: it covers it).
    pub pixel_offset: u32,
}

/// The first and last pixel (inclusive) whose centre lies in (c − h, c + h]
/// (splat_compute.wgsl's `span`, unclamped).
fn span(c: f64, h: f64) -> (i64, i64) {
    ((c - h - 0.5).floor() as i64 + 1, (c + h - 0.5).floor() as i64)
}

/// splat_lod.wgsl's `row_half_width`.
fn row_half_width(dy: f64, radius: f64) -> f64 {
    let disc = radius.max(MIN_DISC_PX);
    (disc * disc - dy * dy).max(0.0).sqrt().min(radius)
}

/// How far (pixels) from a filled pixel the covered pixels it was filled
/// from lie: fill.wgsl's `RADIUS`, half its window ([`crate::render::holes::CLOSING_SIDE`]).
pub const FILL_REACH_PX: u32 = (crate::render::holes::CLOSING_SIDE as u32 - 1) / 2;

/// splat_lod.wgsl's `MAX_RADIUS_PX` and `MIN_DISC_PX`.
const MAX_RADIUS_PX: f64 = 64.0;
const MIN_DISC_PX: f64 = 0.7072;

/// Chebyshev distance (pixels) from pixel `(x, y)` to the nearest pixel a
/// splat at `centre` of `radius` covers, or `None` beyond `window`.
fn offset_to_footprint(centre: [f64; 2], radius: f64, (x, y): (i64, i64), window: i64) -> Option<u32> {
    let (y0, y1) = span(centre[1], radius);
    let mut best: Option<i64> = None;
    for row in (y - window).max(y0)..=(y + window).min(y1) {
        let hw = row_half_width(row as f64 + 0.5 - centre[1], radius);
        let (x0, x1) = span(centre[0], hw);
        if x0 > x1 {
            continue;
        }
        let dx = if x < x0 {
            x0 - x
        } else if x > x1 {
            x - x1
        } else {
            0
        };
        let d = dx.max((row - y).abs());
        if d <= window && best.is_none_or(|b| d < b) {
            best = Some(d);
        }
    }
    best.map(|d| d as u32)
}

/// The point `session` draws at pixel `(x, y)` of a converged `width × height`
/// frame of `camera` with `frame`'s splat settings: of the points whose splats
/// come within `window` pixels of it, the one nearest the pixel, then nearest
/// the eye (0: only splats that cover it); `None` where there is none. Give a
/// pixel the frame drew at least [`FILL_REACH_PX`], so that a filled gap finds the points around it.
pub fn pick(
    session: &Session,
    camera: &Camera,
    frame: &FrameParams,
    (width, height): (u32, u32),
    (x, y): (u32, u32),
    window: u32,
) -> Result<Option<Picked>, DatasetError> {
    let ds = &session.dataset;
    let m = &ds.metadata;
    let keys = session.selected_keys(camera, width, height);
    let filter = session.options.filter;
    let proj_scale = f64::from(height) / (2.0 * (camera.fov_y * 0.5).tan());
    let (min_px, max_px) = (f64::from(frame.min_point_px), f64::from(frame.max_point_px.max(frame.min_point_px)));
    let radius_of = |spacing: f64, distance: f64| {
        let size = (f64::from(frame.point_size) * spacing * proj_scale / distance).clamp(min_px, max_px);
        (0.5 * size).clamp(0.5, MAX_RADIUS_PX)
    };
    let target = (i64::from(x), i64::from(y));
    let reach = max_px * 0.5 + f64::from(window) + 1.0;
    let all: Vec<usize> = (0..m.attributes.len()).collect();
    let mut data = crate::dataset::NodeData::default();
    // (offset, distance, node, index): the least offset, then the nearest.
    let mut best: Option<(u32, f64, NodeKey, usize)> = None;
    let mut sorted: Vec<NodeKey> = keys.iter().copied().collect();
    sorted.sort();
    for key in sorted {
        let (lo, hi) = m.grid.node_bounds(key);
        if !node_may_cover(camera, (width, height), (lo, hi), (x, y), reach) {
            continue;
        }
        let Some(node) = ds.lookup(key) else { continue };
        ds.read_node(&node, &all, &mut data)?;
        let points = NodePoints::new(m, key, &data);
        for i in 0..points.len() {
            let world = points.world(i);
            let Some((px, _, distance)) = camera.project(DVec3::from(world), width, height) else { continue };
            if (px[0] - f64::from(x) - 0.5).abs() > reach || (px[1] - f64::from(y) - 0.5).abs() > reach {
                continue;
            }
            if !points.keeps(&filter, i) {
                continue;
            }
            let radius = radius_of(spacing_at(m, &keys, key, DVec3::from(world)), distance);
            let Some(offset) = offset_to_footprint(px, radius, target, i64::from(window)) else { continue };
            if best.is_none_or(|(o, d, _, _)| (offset, distance) < (o, d)) {
                best = Some((offset, distance, key, i));
            }
        }
    }
    let Some((pixel_offset, distance, key, index)) = best else { return Ok(None) };
    let point =
        crate::dataset::read_point(ds, key, index)?.ok_or(DatasetError::UnknownNode { path: ds.path.clone(), key })?;
    Ok(Some(Picked { point, distance, pixel_offset }))
}

/// [`pick`] at pixel `(x, y)` of the frame `renderer` has just drawn, as
/// the frame has it: nothing where it drew nothing there (unless `window`
/// asks to search around the pixel anyway), and at a drawn pixel a search of
/// at least [`FILL_REACH_PX`], so that a filled gap finds its points. What a
/// click in the viewer and `pointao pick` both do.
pub fn pick_in_frame<E: From<RenderError> + From<DatasetError>>(
    session: &Session,
    ctx: &RenderContext,
    renderer: &Renderer,
    camera: &Camera,
    frame: &FrameParams,
    (x, y): (u32, u32),
    window: u32,
) -> Result<Option<Picked>, E> {
    let (w, h) = (renderer.width(), renderer.height());
    if x >= w || y >= h {
        return Ok(None);
    }
    let drawn = renderer.read_linear_depth(ctx)?[(y * w + x) as usize] > 0.0;
    if !drawn && window == 0 {
        return Ok(None);
    }
    let window = if drawn { window.max(FILL_REACH_PX) } else { window };
    Ok(pick(session, camera, frame, (w, h), (x, y), window)?)
}

/// Whether a node's box may hold a point whose splat reaches pixel `(x, y)`:
/// its corners' projections, widened by `reach` pixels, hold the pixel (or a
/// corner lies behind the near plane, where projections say nothing).
fn node_may_cover(
    camera: &Camera,
    (width, height): (u32, u32),
    (lo, hi): ([f64; 3], [f64; 3]),
    (x, y): (u32, u32),
    reach: f64,
) -> bool {
    let (mut min, mut max) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for c in 0..8 {
        let corner = DVec3::new(
            if c & 4 != 0 { hi[0] } else { lo[0] },
            if c & 2 != 0 { hi[1] } else { lo[1] },
            if c & 1 != 0 { hi[2] } else { lo[2] },
        );
        let Some((px, _, _)) = camera.project(corner, width, height) else { return true };
        for a in 0..2 {
            min[a] = min[a].min(px[a]);
            max[a] = max[a].max(px[a]);
        }
    }
    let p = [f64::from(x) + 0.5, f64::from(y) + 0.5];
    (0..2).all(|a| p[a] >= min[a] - reach && p[a] <= max[a] + reach)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprints_match_the_compute_paths_spans() {
        // A 1 px splat covers exactly the pixel under its centre.
        assert_eq!(offset_to_footprint([10.3, 20.7], 0.5, (10, 20), 0), Some(0));
        assert_eq!(offset_to_footprint([10.3, 20.7], 0.5, (11, 20), 0), None);
        assert_eq!(offset_to_footprint([10.3, 20.7], 0.5, (12, 20), 3), Some(2));
        // A radius-3 disc at a pixel centre covers (±3, 0) and (±2, ±2) but not (±3, ±2).
        let c = [50.5, 50.5];
        assert_eq!(offset_to_footprint(c, 3.0, (53, 50), 0), Some(0));
        assert_eq!(offset_to_footprint(c, 3.0, (52, 52), 0), Some(0));
        assert_eq!(offset_to_footprint(c, 3.0, (53, 52), 0), None);
        assert_eq!(offset_to_footprint(c, 3.0, (54, 50), 0), None);
    }
}
