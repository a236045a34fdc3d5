//! Saved measurements drawn into a headless frame (`render --measurements`):
//! the same geometry and labels the viewer draws over its window, so a view
//! with its measurements can be rendered from a script.
//!
//! Vertices are projected in f64 by the frame's camera ([`Camera::project`]);
//! lines are drawn 2 px wide, each vertex as a dot, and each measurement's
//! label (its values in the dataset's unit) beside its last vertex over a dark
//! box, with the legend's text (`figures` feature).

use super::measure::{Kind, LinearUnit, Measurement};
use crate::camera::Camera;
use crate::stream::colour_legend::{blend, draw_text, text_width, FontError};
use glam::DVec3;
use image::RgbaImage;

/// The measurements' colour, as in the viewer.
const YELLOW: [u8; 3] = [255, 220, 40];

/// Draws `measurements` over `img`, a frame of `camera`.
pub fn draw_measurements(
    img: &mut RgbaImage,
    camera: &Camera,
    measurements: &[Measurement],
    unit: &LinearUnit,
) -> Result<(), FontError> {
    let (w, h) = img.dimensions();
    let project = |v: [f64; 3]| camera.project(DVec3::from(v), w, h).map(|(px, _, _)| px);
    let px = (h as f32 / 45.0).clamp(11.0, 22.0);
    for m in measurements {
        let v = &m.vertices;
        let mut edges: Vec<([f64; 3], [f64; 3])> = v.windows(2).map(|p| (p[0], p[1])).collect();
        match m.kind {
            Kind::Area if v.len() >= 3 => edges.push((v[v.len() - 1], v[0])),
            Kind::Volume => edges = box_edges(v[0], v[1]),
            _ => {}
        }
        for (a, b) in edges {
            if let (Some(a), Some(b)) = (project(a), project(b)) {
                line(img, a, b);
            }
        }
        for p in v.iter().filter_map(|p| project(*p)) {
            disc(img, p, 3.5);
        }
        let Some(at) = v.last().and_then(|p| project(*p)) else { continue };
        let text = m.label(&m.values(), unit);
        let tw = text_width(&text, px)?.ceil() as i32;
        // Beside the vertex, or on its left where the frame would cut the label.
        let right = at[0] as i32 + 8;
        let x = if right + tw + 4 > w as i32 { (at[0] as i32 - 8 - tw).max(4) } else { right };
        let y = at[1] as i32 + 6;
        for yy in y - 3..y + px as i32 + 5 {
            for xx in x - 4..x + tw + 4 {
                blend(img, xx, yy, [24, 24, 24], 0.75);
            }
        }
        draw_text(img, &text, (x, y), px, [255, 255, 255])?;
    }
    Ok(())
}

/// The 12 edges of the box with opposite corners `a` and `b`.
fn box_edges(a: [f64; 3], b: [f64; 3]) -> Vec<([f64; 3], [f64; 3])> {
    let corner = |i: usize| -> [f64; 3] { std::array::from_fn(|k| if i >> k & 1 == 1 { b[k] } else { a[k] }) };
    let mut edges = Vec::new();
    for i in 0..8 {
        for k in 0..3 {
            if i >> k & 1 == 0 {
                edges.push((corner(i), corner(i | 1 << k)));
            }
        }
    }
    edges
}

/// A 2 px wide line from `a` to `b` (pixel coordinates), clipped to the image.
fn line(img: &mut RgbaImage, a: [f64; 2], b: [f64; 2]) {
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let steps = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().min(4.0 * (w + h)) as usize;
    for i in 0..=steps {
        let t = if steps == 0 { 0.0 } else { i as f64 / steps as f64 };
        let p = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
        disc(img, p, 1.0);
    }
}

/// A filled disc of `radius` pixels at `c`, its edge antialiased.
fn disc(img: &mut RgbaImage, c: [f64; 2], radius: f64) {
    let r = radius.ceil() as i32 + 1;
    let (cx, cy) = (c[0].floor() as i32, c[1].floor() as i32);
    for y in cy - r..=cy + r {
        for x in cx - r..=cx + r {
            let d = ((f64::from(x) + 0.5 - c[0]).powi(2) + (f64::from(y) + 0.5 - c[1]).powi(2)).sqrt();
            let a = (radius + 0.5 - d).clamp(0.0, 1.0) as f32;
            if a > 0.0 {
                blend(img, x, y, YELLOW, a);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_distance_is_drawn_along_its_projection_and_nowhere_else() {
        let o = [5e6, 5e6, 100.0];
        let camera = Camera::new(DVec3::new(5e6, 5e6 - 50.0, 150.0), DVec3::from(o), 60.0);
        let mut img = RgbaImage::from_pixel(200, 150, image::Rgba([0, 0, 0, 255]));
        let m = Measurement::new(Kind::Distance, "", vec![o, [o[0] + 10.0, o[1], o[2]]]).unwrap();
        draw_measurements(&mut img, &camera, &[m], &LinearUnit::metre()).unwrap();
        let a = camera.project(DVec3::from(o), 200, 150).unwrap().0;
        let yellow = |x: u32, y: u32| img.get_pixel(x, y).0[..3] == YELLOW;
        assert!(yellow(a[0] as u32, a[1] as u32), "the first vertex is drawn");
        assert!(!yellow(5, 5), "far from the measurement nothing is");
        assert_eq!(box_edges([0.0; 3], [1.0; 3]).len(), 12);
    }
}
