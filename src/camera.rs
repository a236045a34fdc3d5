//! The camera: f64 on the CPU, camera-relative f32 on the GPU.
//!
//! World coordinates of a LiDAR scan are UTM-sized (x ≈ 5e5, y ≈ 4e6, or
//! more), where an f32 has a step of 0.25–1 m. So the camera never builds a
//! view matrix with its translation in f32: [`Camera::view_from_world_rotation`]
//! is the rotation only, and each node is drawn with the translation
//! `node_origin − eye` computed in f64 and cast afterwards, a small number
//! near the camera where precision matters.
//!
//! Projection is reverse-Z with an infinite far plane (depth 1 at the near
//! plane, → 0 at infinity), which with a Depth32Float buffer spreads float
//! precision evenly over distance: no z-fighting from 1 cm to 100 km.
//! World is Z-up, right-handed; the view looks down −Z with Y up.

use glam::{DMat3, DVec3, Mat4, Vec4};
use std::path::{Path, PathBuf};

/// A perspective camera in world coordinates (f64).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    pub target: DVec3,
    /// Vertical field of view, radians.
    pub fov_y: f64,
    /// Near plane distance, metres (there is no far plane).
    pub near: f64,
}

/// World up: LiDAR scans are Z-up.
pub const WORLD_UP: DVec3 = DVec3::Z;

/// How far below the horizon [`Camera::framing`] looks, degrees (as
/// Potree's default view): oblique enough to show relief.
pub const FRAMING_PITCH_DEGREES: f64 = 45.0;

/// The pitches [`Camera::framing_points`] tries, obliquest first: steeper
/// ones make a flat scan's far side less narrow than its near side.
pub const FRAMING_PITCHES_DEGREES: [f64; 6] = [45.0, 50.0, 55.0, 60.0, 65.0, 70.0];

/// The part of the frame [`Camera::framing`] leaves free on the tighter
/// axis, as a fraction of the half-width (a few pixels of border).
pub const FRAMING_MARGIN: f64 = 0.03;

impl Camera {
    pub fn new(eye: DVec3, target: DVec3, fov_y_degrees: f64) -> Camera {
        Camera { eye, target, fov_y: fov_y_degrees.to_radians(), near: 0.05 }
    }

    /// A first view of a box: [`Camera::fit`] of its eight corners at
    /// [`FRAMING_PITCH_DEGREES`].
    pub fn framing(min: DVec3, max: DVec3, fov_y_degrees: f64, aspect: f64) -> Camera {
        let (min, max) = (min.min(max), min.max(max));
        let corners: [DVec3; 8] = std::array::from_fn(|i| {
            DVec3::new(
                if i & 1 == 0 { min.x } else { max.x },
                if i & 2 == 0 { min.y } else { max.y },
                if i & 4 == 0 { min.z } else { max.z },
            )
        });
        Camera::fit(&corners, FRAMING_PITCH_DEGREES, fov_y_degrees, aspect)
            .unwrap_or_else(|| Camera::new((min + max) * 0.5 - DVec3::Y, (min + max) * 0.5, fov_y_degrees))
    }

    /// A first view of a scan from a sample of its points (a few coarse
    /// levels, which spread over the whole scan): [`Camera::fit`] at each of
    /// [`FRAMING_PITCHES_DEGREES`], keeping the obliquest whose sample covers
    /// within 3 % of the frame the best one covers (coverage estimated on a
    /// coarse grid of cells). A flat, wide tile seen at 45° is a thin band
    /// across the frame; a steeper look fills it. `None` without finite points.
    pub fn framing_points(points: &[DVec3], fov_y_degrees: f64, aspect: f64) -> Option<Camera> {
        let fits: Vec<(Camera, f64)> = FRAMING_PITCHES_DEGREES
            .iter()
            .filter_map(|&pitch| Camera::fit(points, pitch, fov_y_degrees, aspect))
            .map(|cam| {
                let covered = cam.sample_coverage(points, aspect);
                (cam, covered)
            })
            .collect();
        let best = fits.iter().map(|(_, c)| *c).fold(0.0, f64::max);
        fits.into_iter().find(|(_, c)| *c >= best - 0.03).map(|(cam, _)| cam)
    }

    /// The fraction of a coarse grid of cells (54 rows) over the frame that
    /// at least one of `points` falls in.
    fn sample_coverage(&self, points: &[DVec3], aspect: f64) -> f64 {
        let rows = 54u32;
        let cols = ((f64::from(rows) * aspect).round() as u32).clamp(1, 54 * 8);
        let mut cells = vec![false; (rows * cols) as usize];
        for p in points {
            if let Some((px, _, _)) = self.project(*p, cols, rows) {
                let (x, y) = (px[0].floor(), px[1].floor());
                if x >= 0.0 && y >= 0.0 && x < f64::from(cols) && y < f64::from(rows) {
                    cells[y as usize * cols as usize + x as usize] = true;
                }
            }
        }
        cells.iter().filter(|c| **c).count() as f64 / cells.len() as f64
    }

    /// A camera `pitch_degrees` below the horizon, looking along the
    /// points' shorter horizontal extent (so that the longer one spans the
    /// frame's longer side: from the south when they spread wider in x, from
    /// the west when in y), placed so that the points' projected extent
    /// fills the frame (`aspect` = width / height) up to [`FRAMING_MARGIN`]
    /// on its tighter axis and is centred on the other. The bounding sphere
    /// would leave a flat airborne tile a band across the middle of the
    /// frame. `None` without finite points.
    pub fn fit(points: &[DVec3], pitch_degrees: f64, fov_y_degrees: f64, aspect: f64) -> Option<Camera> {
        let finite: Vec<DVec3> = points.iter().copied().filter(|p| p.is_finite()).collect();
        let min = finite.iter().copied().reduce(DVec3::min)?;
        let max = finite.iter().copied().reduce(DVec3::max)?;
        let center = (min + max) * 0.5;
        let size = max - min;
        let radius = (size * 0.5).length().max(1e-3);
        let aspect = if aspect.is_finite() && aspect > 0.0 { aspect } else { 1.0 };
        let th = (fov_y_degrees.to_radians() * 0.5).tan();
        let tw = th * aspect;
        let horizontal = if (size.x >= size.y) == (aspect >= 1.0) { DVec3::Y } else { DVec3::X };
        let pitch = pitch_degrees.to_radians();
        let forward = horizontal * pitch.cos() - WORLD_UP * pitch.sin();
        let rotation = Camera::new(center - forward, center, fov_y_degrees).view_from_world_rotation();
        let (right, up) = (rotation.row(0), rotation.row(1));
        // The points' extent in normalised device coordinates (±1 at the
        // frame's edges) and their smallest view depth, seen from `distance`
        // before `target`; `None` when one is not in front of the eye.
        let extent = |target: DVec3, distance: f64| {
            let eye = target - forward * distance;
            let (mut lo, mut hi, mut nearest) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2], f64::INFINITY);
            for c in &finite {
                let v = rotation * (*c - eye);
                let z = -v.z;
                if z <= 1e-6 * distance {
                    return None;
                }
                let ndc = [v.x / (z * tw), v.y / (z * th)];
                lo = [lo[0].min(ndc[0]), lo[1].min(ndc[1])];
                hi = [hi[0].max(ndc[0]), hi[1].max(ndc[1])];
                nearest = nearest.min(z);
            }
            Some((lo, hi, nearest))
        };
        let (mut target, mut distance) = (center, radius / th.min(tw).atan().sin() * 1.05);
        // Fixed-point iteration: centre the extent (a pan at the target's
        // depth), then scale the distance by how much too big or small it is.
        for _ in 0..48 {
            let Some((lo, hi, _)) = extent(target, distance) else {
                distance *= 2.0;
                continue;
            };
            let (cx, cy) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
            let half = (0.5 * (hi[0] - lo[0])).max(0.5 * (hi[1] - lo[1]));
            target += right * (cx * distance * tw) + up * (cy * distance * th);
            distance *= (half / (1.0 - FRAMING_MARGIN)).clamp(0.5, 2.0);
        }
        // It converges from either side; step back until every point is inside.
        let inside = |(lo, hi, _): ([f64; 2], [f64; 2], f64)| {
            let edge = 1.0 - 0.5 * FRAMING_MARGIN;
            lo.iter().chain(&hi).all(|v| v.abs() <= edge)
        };
        for _ in 0..400 {
            if extent(target, distance).is_some_and(inside) {
                break;
            }
            distance *= 1.01;
        }
        let nearest = extent(target, distance).map_or(distance, |(_, _, n)| n);
        let mut cam = Camera::new(target - forward * distance, target, fov_y_degrees);
        cam.near = nearest.max(distance * 1e-4).max(1e-3) * 0.5;
        Some(cam)
    }

    /// Unit viewing direction.
    pub fn forward(&self) -> DVec3 {
        (self.target - self.eye).try_normalize().unwrap_or(DVec3::Y)
    }

    /// Rotation from world axes to view axes (view looks down −Z, Y up).
    pub fn view_from_world_rotation(&self) -> DMat3 {
        let f = self.forward();
        let up = if f.cross(WORLD_UP).length_squared() < 1e-12 { DVec3::Y } else { WORLD_UP };
        let s = f.cross(up).normalize();
        let u = s.cross(f);
        // Rows are the view axes in world coordinates.
        DMat3::from_cols(s, u, -f).transpose()
    }

    /// Reverse-Z infinite perspective, column-major for WGSL (depth 1 at `near`).
    pub fn clip_from_view(&self, aspect: f64) -> Mat4 {
        let f = 1.0 / (self.fov_y * 0.5).tan();
        Mat4::from_cols(
            Vec4::new((f / aspect) as f32, 0.0, 0.0, 0.0),
            Vec4::new(0.0, f as f32, 0.0, 0.0),
            Vec4::new(0.0, 0.0, 0.0, -1.0),
            Vec4::new(0.0, 0.0, self.near as f32, 0.0),
        )
    }

    /// `clip_from_view × view_from_world_rotation`: applied to `p − eye`.
    pub fn clip_from_eye_relative(&self, aspect: f64) -> Mat4 {
        let r = self.view_from_world_rotation().as_mat3();
        self.clip_from_view(aspect) * Mat4::from_mat3(r)
    }

    /// Projects a world point (f64) to pixel coordinates (x right, y down),
    /// depth (reverse-Z) and linear view distance; `None` behind the near plane.
    pub fn project(&self, p: DVec3, width: u32, height: u32) -> Option<([f64; 2], f64, f64)> {
        let v = self.view_from_world_rotation() * (p - self.eye);
        let z = -v.z;
        if z < self.near {
            return None;
        }
        let f = 1.0 / (self.fov_y * 0.5).tan();
        let aspect = f64::from(width) / f64::from(height);
        let ndc = [v.x * f / aspect / z, v.y * f / z];
        let px = [(ndc[0] + 1.0) * 0.5 * f64::from(width), (1.0 - ndc[1]) * 0.5 * f64::from(height)];
        Some((px, self.near / z, z))
    }

    /// The six frustum planes (near, left, right, bottom, top; no far plane: five)
    /// as (normal, d) with `normal · p + d ≥ 0` inside, in world coordinates.
    pub fn frustum(&self, aspect: f64) -> Frustum {
        let r = self.view_from_world_rotation().transpose(); // world_from_view
        let (s, u, b) = (r.x_axis, r.y_axis, r.z_axis); // right, up, backward
        let f = -b;
        let th = (self.fov_y * 0.5).tan();
        let tw = th * aspect;
        let planes_view = [
            f,                        // near: distance along forward
            (f * tw + s).normalize(), // left: points right of the left plane
            (f * tw - s).normalize(), // right
            (f * th + u).normalize(), // bottom
            (f * th - u).normalize(), // top
        ];
        let mut planes = [(DVec3::ZERO, 0.0); 5];
        for (i, n) in planes_view.into_iter().enumerate() {
            let d = if i == 0 { -(n.dot(self.eye) + self.near) } else { -n.dot(self.eye) };
            planes[i] = (n, d);
        }
        Frustum { planes }
    }
}

/// Frustum planes in world space; inside where every `n · p + d ≥ 0`.
#[derive(Debug, Clone, Copy)]
pub struct Frustum {
    pub planes: [(DVec3, f64); 5],
}

impl Frustum {
    /// Whether an axis-aligned box may intersect the frustum (conservative).
    pub fn intersects_box(&self, min: DVec3, max: DVec3) -> bool {
        self.planes.iter().all(|(n, d)| {
            let p = DVec3::new(
                if n.x >= 0.0 { max.x } else { min.x },
                if n.y >= 0.0 { max.y } else { min.y },
                if n.z >= 0.0 { max.z } else { min.z },
            );
            n.dot(p) + d >= 0.0
        })
    }
}

/// One keyframe of a camera path, in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Keyframe {
    pub eye: [f64; 3],
    pub target: [f64; 3],
}

/// A camera path: keyframes passed through smoothly (Catmull-Rom, uniform in time).
///
/// JSON: `{"fov": 60, "keyframes": [{"eye": [x, y, z], "target": [x, y, z]}, …]}`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraPath {
    /// Vertical field of view, degrees.
    #[serde(default = "default_fov")]
    pub fov: f64,
    pub keyframes: Vec<Keyframe>,
}

/// Vertical field of view of a view or path that names none, degrees.
pub const DEFAULT_FOV_DEGREES: f64 = 60.0;

/// Whether a vertical field of view can be projected: finite, within (0, 180) degrees.
pub fn check_fov(fov_y_degrees: f64) -> Result<(), String> {
    if fov_y_degrees > 0.0 && fov_y_degrees < 180.0 {
        Ok(())
    } else {
        Err(format!("field of view {fov_y_degrees} must be within (0, 180) degrees"))
    }
}

fn default_fov() -> f64 {
    DEFAULT_FOV_DEGREES
}

fn catmull_rom(p0: DVec3, p1: DVec3, p2: DVec3, p3: DVec3, t: f64) -> DVec3 {
    let (t2, t3) = (t * t, t * t * t);
    0.5 * (2.0 * p1 + (p2 - p0) * t + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2 + (3.0 * p1 - p0 - 3.0 * p2 + p3) * t3)
}

/// Why a camera path file cannot be used; each message is one line naming the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraPathError {
    #[error("cannot read camera path {}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{}: invalid camera path JSON: {source}", path.display())]
    Json { path: PathBuf, source: serde_json::Error },
    #[error("{}: a camera path needs at least one keyframe, this one has none", path.display())]
    NoKeyframes { path: PathBuf },
    #[error("{}: keyframe {index} has a {what} of {value:?}, which is not a finite point", path.display())]
    NotFinite { path: PathBuf, index: usize, what: &'static str, value: [f64; 3] },
    #[error("{}: field of view {fov} must be within (0, 180) degrees", path.display())]
    Fov { path: PathBuf, fov: f64 },
}

impl CameraPath {
    /// Reads a path file; the error names the file and the problem.
    pub fn load(path: &Path) -> Result<CameraPath, CameraPathError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| CameraPathError::Read { path: path.to_path_buf(), source })?;
        let p: CameraPath =
            serde_json::from_str(&text).map_err(|source| CameraPathError::Json { path: path.to_path_buf(), source })?;
        if p.keyframes.is_empty() {
            return Err(CameraPathError::NoKeyframes { path: path.to_path_buf() });
        }
        for (index, k) in p.keyframes.iter().enumerate() {
            for (what, value) in [("eye", k.eye), ("target", k.target)] {
                if !value.iter().all(|v| v.is_finite()) {
                    return Err(CameraPathError::NotFinite { path: path.to_path_buf(), index, what, value });
                }
            }
        }
        if check_fov(p.fov).is_err() {
            return Err(CameraPathError::Fov { path: path.to_path_buf(), fov: p.fov });
        }
        Ok(p)
    }

    /// The camera at `t` ∈ [0, 1] along the path.
    pub fn sample(&self, t: f64) -> Camera {
        let k = &self.keyframes;
        let n = k.len();
        let at = |i: isize, f: fn(&Keyframe) -> [f64; 3]| DVec3::from(f(&k[i.clamp(0, n as isize - 1) as usize]));
        let s = t.clamp(0.0, 1.0) * (n.saturating_sub(1)) as f64;
        let i = (s.floor() as isize).min(n as isize - 2).max(0);
        let u = if n > 1 { s - i as f64 } else { 0.0 };
        let eye = catmull_rom(at(i - 1, |k| k.eye), at(i, |k| k.eye), at(i + 1, |k| k.eye), at(i + 2, |k| k.eye), u);
        let target = catmull_rom(
            at(i - 1, |k| k.target),
            at(i, |k| k.target),
            at(i + 1, |k| k.target),
            at(i + 2, |k| k.target),
            u,
        );
        Camera::new(eye, target, self.fov)
    }

    /// A default fly-through of a box: a descending pass across it at a low
    /// altitude, looking ahead and down, as a user exploring a scan would fly.
    pub fn flythrough(min: DVec3, max: DVec3) -> CameraPath {
        let size = max - min;
        let c = (min + max) * 0.5;
        let h = size.z.max(size.x.max(size.y) * 0.05);
        let p = |fx: f64, fy: f64, fz: f64| [min.x + size.x * fx, min.y + size.y * fy, min.z + fz];
        let keyframes = vec![
            Keyframe { eye: p(0.05, -0.2, 3.0 * h), target: [c.x, c.y, min.z] },
            Keyframe { eye: p(0.3, 0.2, 1.8 * h), target: p(0.5, 0.5, 0.3 * h) },
            Keyframe { eye: p(0.5, 0.4, 1.0 * h), target: p(0.7, 0.6, 0.2 * h) },
            Keyframe { eye: p(0.75, 0.6, 0.8 * h), target: p(0.9, 0.75, 0.2 * h) },
            Keyframe { eye: p(0.95, 0.9, 1.5 * h), target: [c.x, c.y, min.z] },
        ];
        CameraPath { fov: DEFAULT_FOV_DEGREES, keyframes }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_projects_to_the_middle_and_depth_is_reverse_z() {
        let c = Camera::new(DVec3::new(5e5, 4e6, 100.0), DVec3::new(5e5, 4e6 + 100.0, 100.0), 60.0);
        let (px, depth, dist) = c.project(c.target, 200, 100).unwrap();
        assert!((px[0] - 100.0).abs() < 1e-6 && (px[1] - 50.0).abs() < 1e-6);
        assert!((dist - 100.0).abs() < 1e-9);
        assert!((depth - c.near / 100.0).abs() < 1e-12);
        // The GPU matrix agrees with the f64 projection on the eye-relative point.
        let m = c.clip_from_eye_relative(2.0);
        let rel = (c.target - c.eye).as_vec3();
        let clip = m * rel.extend(1.0);
        assert!((clip.z / clip.w - depth as f32).abs() < 1e-7);
        assert!((clip.x / clip.w).abs() < 1e-6);
    }

    #[test]
    fn up_is_up_and_right_is_right() {
        let c = Camera::new(DVec3::ZERO, DVec3::new(0.0, 10.0, 0.0), 60.0);
        let above = c.project(DVec3::new(0.0, 10.0, 1.0), 100, 100).unwrap().0;
        let right = c.project(DVec3::new(1.0, 10.0, 0.0), 100, 100).unwrap().0;
        assert!(above[1] < 50.0, "z up is up on screen");
        assert!(right[0] > 50.0, "+x is right when looking along +y");
        assert!(c.project(DVec3::new(0.0, -10.0, 0.0), 100, 100).is_none());
    }

    #[test]
    fn frustum_culls_behind_and_beside() {
        let c = Camera::new(DVec3::ZERO, DVec3::new(0.0, 10.0, 0.0), 60.0);
        let f = c.frustum(1.0);
        let b = |x: f64, y: f64| (DVec3::new(x - 0.5, y - 0.5, -0.5), DVec3::new(x + 0.5, y + 0.5, 0.5));
        let (lo, hi) = b(0.0, 10.0);
        assert!(f.intersects_box(lo, hi));
        let (lo, hi) = b(0.0, -10.0);
        assert!(!f.intersects_box(lo, hi));
        let (lo, hi) = b(50.0, 10.0);
        assert!(!f.intersects_box(lo, hi));
    }

    #[test]
    fn paths_pass_through_their_keyframes() {
        let path = CameraPath::flythrough(DVec3::new(5e5, 4e6, 0.0), DVec3::new(5e5 + 2000.0, 4e6 + 1500.0, 200.0));
        for (i, k) in path.keyframes.iter().enumerate() {
            let t = i as f64 / (path.keyframes.len() - 1) as f64;
            let c = path.sample(t);
            assert!((c.eye - DVec3::from(k.eye)).length() < 1e-6, "keyframe {i}");
        }
        let one = CameraPath { fov: 50.0, keyframes: vec![path.keyframes[0]] };
        assert_eq!(one.sample(0.7).eye, DVec3::from(path.keyframes[0].eye));
    }

    #[test]
    fn framing_sees_the_whole_box() {
        let (min, max) = (DVec3::new(5e5, 4e6, 0.0), DVec3::new(5e5 + 2000.0, 4e6 + 1500.0, 200.0));
        let c = Camera::framing(min, max, 60.0, 16.0 / 9.0);
        for corner in 0..8 {
            let p = DVec3::new(
                if corner & 1 == 0 { min.x } else { max.x },
                if corner & 2 == 0 { min.y } else { max.y },
                if corner & 4 == 0 { min.z } else { max.z },
            );
            let (px, _, _) = c.project(p, 1600, 900).unwrap();
            assert!(px[0] >= 0.0 && px[0] <= 1600.0 && px[1] >= 0.0 && px[1] <= 900.0, "{p:?} at {px:?}");
        }
    }

    #[test]
    fn a_bad_path_file_is_named_with_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, text: &str| {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            p
        };
        let missing = dir.path().join("missing.json");
        let e = CameraPath::load(&missing).unwrap_err();
        assert!(matches!(e, CameraPathError::Read { .. }), "{e}");
        let cases = [
            (write("broken.json", "{\"keyframes\": ["), "invalid camera path JSON"),
            (write("empty.json", "{\"keyframes\": []}"), "at least one keyframe"),
            (
                write("fov.json", "{\"fov\": 180, \"keyframes\": [{\"eye\": [0,0,0], \"target\": [1,0,0]}]}"),
                "field of view 180",
            ),
        ];
        for (path, needle) in &cases {
            let e = CameraPath::load(path).unwrap_err().to_string();
            assert!(e.contains(&path.display().to_string()) && e.contains(needle), "{e}");
            assert_eq!(e.lines().count(), 1, "{e}");
        }
        assert!(matches!(CameraPath::load(&cases[1].0), Err(CameraPathError::NoKeyframes { .. })));
        assert!(matches!(CameraPath::load(&cases[2].0), Err(CameraPathError::Fov { fov, .. }) if fov == 180.0));
        let good = write("good.json", "{\"keyframes\": [{\"eye\": [0,0,1], \"target\": [1,0,0]}]}");
        assert_eq!(CameraPath::load(&good).unwrap().fov, DEFAULT_FOV_DEGREES);
    }
}
