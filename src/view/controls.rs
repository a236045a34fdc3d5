//! Fly controls: a free camera moved in f64 world coordinates.
//!
//! WASD move along the view direction and sideways, Q/E down and up along
//! world Z; a mouse button held turns the view (yaw around world Z, pitch
//! clamped short of straight up or down, so "up" never flips); the wheel
//! scales the speed geometrically; Shift moves four times faster.
//!
//! Orientation is kept as yaw/pitch rather than read back from the camera
//! each frame, so small rounding never accumulates into roll. Speed starts at
//! a tenth of the scene's diagonal per second (crossing a city scan or a
//! single building in about ten seconds alike).

use crate::camera::Camera;
use glam::DVec3;
use winit::keyboard::KeyCode;

/// Mouse look, radians per pixel of cursor motion.
const LOOK_RADIANS_PER_PX: f64 = 0.004;
/// Pitch limit short of ±90°, radians.
const MAX_PITCH: f64 = 1.55;
/// Speed factor per wheel line.
const WHEEL_STEP: f64 = 1.25;
/// Shift's speed factor.
const FAST: f64 = 4.0;

/// Movement keys currently held.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Held {
    forward: bool,
    back: bool,
    left: bool,
    right: bool,
    down: bool,
    up: bool,
    fast: bool,
}

/// The state of the fly controls between frames.
#[derive(Debug, Clone)]
pub struct FlyControls {
    /// Metres per second (before Shift).
    pub speed: f64,
    min_speed: f64,
    max_speed: f64,
    yaw: f64,
    pitch: f64,
    held: Held,
    looking: bool,
    cursor: Option<(f64, f64)>,
    /// Cursor motion (pixels) while looking, not applied yet.
    look: (f64, f64),
}

impl FlyControls {
    /// Controls starting from `camera`'s orientation, for a scene whose
    /// bounding box has diagonal `scene_size` (metres).
    pub fn new(camera: &Camera, scene_size: f64) -> FlyControls {
        let size = if scene_size.is_finite() && scene_size > 0.0 { scene_size } else { 1.0 };
        let f = camera.forward();
        FlyControls {
            speed: size * 0.1,
            min_speed: size * 1e-5,
            max_speed: size * 10.0,
            yaw: f.y.atan2(f.x),
            pitch: f.z.clamp(-1.0, 1.0).asin().clamp(-MAX_PITCH, MAX_PITCH),
            held: Held::default(),
            looking: false,
            cursor: None,
            look: (0.0, 0.0),
        }
    }

    /// A movement key went down or up; returns whether it is one of ours.
    pub fn key(&mut self, code: KeyCode, pressed: bool) -> bool {
        let h = &mut self.held;
        let slot = match code {
            KeyCode::KeyW | KeyCode::ArrowUp => &mut h.forward,
            KeyCode::KeyS | KeyCode::ArrowDown => &mut h.back,
            KeyCode::KeyA | KeyCode::ArrowLeft => &mut h.left,
            KeyCode::KeyD | KeyCode::ArrowRight => &mut h.right,
            KeyCode::KeyQ | KeyCode::PageDown => &mut h.down,
            KeyCode::KeyE | KeyCode::PageUp => &mut h.up,
            KeyCode::ShiftLeft | KeyCode::ShiftRight => &mut h.fast,
            _ => return false,
        };
        *slot = pressed;
        true
    }

    /// Releases every key and the mouse (on focus loss: releases never arrive).
    pub fn release_all(&mut self) {
        self.held = Held::default();
        self.looking = false;
    }

    /// A mouse button went down (start looking) or up (stop).
    pub fn mouse_button(&mut self, pressed: bool) {
        self.looking = pressed;
    }

    /// Whether a mouse button is held for looking.
    pub fn is_looking(&self) -> bool {
        self.looking
    }

    /// The cursor moved to (x, y), physical pixels.
    pub fn cursor_moved(&mut self, x: f64, y: f64) {
        if let (true, Some((px, py))) = (self.looking, self.cursor) {
            self.look.0 += x - px;
            self.look.1 += y - py;
        }
        self.cursor = Some((x, y));
    }

    /// The wheel turned by `lines` (positive: away from the user, faster).
    pub fn wheel(&mut self, lines: f64) {
        if lines.is_finite() {
            self.speed = (self.speed * WHEEL_STEP.powf(lines)).clamp(self.min_speed, self.max_speed);
        }
    }

    /// Whether the next [`FlyControls::update`] would move the camera.
    pub fn is_active(&self) -> bool {
        let h = self.held;
        h.forward != h.back || h.left != h.right || h.up != h.down || self.look != (0.0, 0.0)
    }

    /// Applies the pending look and `dt` seconds of movement to `camera`.
    /// Takes the camera's direction as the controls' own, after something
    /// else (an orbit, a preset view, a focus) moved the camera.
    pub fn sync(&mut self, camera: &Camera) {
        let f = camera.forward();
        self.yaw = f.y.atan2(f.x);
        self.pitch = f.z.clamp(-1.0, 1.0).asin().clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Orbits the camera around `centre` by a drag of `(dx, dy)` pixels: the
    /// eye turns about the vertical through it and tilts over it, at the same
    /// distance, looking at it (f64 throughout).
    pub fn orbit(&mut self, camera: &mut Camera, centre: DVec3, (dx, dy): (f64, f64)) {
        let offset = camera.eye - centre;
        let distance = offset.length().max(1e-6);
        let yaw = offset.y.atan2(offset.x) - dx * LOOK_RADIANS_PER_PX;
        let pitch =
            ((offset.z / distance).clamp(-1.0, 1.0).asin() + dy * LOOK_RADIANS_PER_PX).clamp(-MAX_PITCH, MAX_PITCH);
        camera.eye = centre + DVec3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin()) * distance;
        camera.target = centre;
        self.sync(camera);
    }

    /// Moves the eye towards `point` by `lines` wheel notches (a fifth of the
    /// way a notch; back for negative), looking at it: zoom to the cursor.
    pub fn zoom_to(&mut self, camera: &mut Camera, point: DVec3, lines: f64) {
        let keep = 0.8f64.powf(lines.clamp(-10.0, 10.0));
        camera.eye = point + (camera.eye - point) * keep;
        camera.target = point;
        self.sync(camera);
    }

    /// Slides the eye and target across the view by a drag of `(dx, dy)`
    /// pixels, so the point at the target's distance follows the cursor: pan.
    pub fn pan(&mut self, camera: &mut Camera, (dx, dy): (f64, f64), height: u32) {
        let distance = (camera.target - camera.eye).length();
        let per_px = 2.0 * distance * (camera.fov_y * 0.5).tan() / f64::from(height.max(1));
        let f = camera.forward();
        let right = f.cross(DVec3::Z).try_normalize().unwrap_or(DVec3::X);
        let up = right.cross(f);
        let shift = (-right * dx + up * dy) * per_px;
        camera.eye += shift;
        camera.target += shift;
    }

    pub fn update(&mut self, camera: &mut Camera, dt: f64) {
        let (dx, dy) = std::mem::take(&mut self.look);
        self.yaw -= dx * LOOK_RADIANS_PER_PX;
        self.pitch = (self.pitch - dy * LOOK_RADIANS_PER_PX).clamp(-MAX_PITCH, MAX_PITCH);
        let forward =
            DVec3::new(self.pitch.cos() * self.yaw.cos(), self.pitch.cos() * self.yaw.sin(), self.pitch.sin());
        let right = DVec3::new(self.yaw.sin(), -self.yaw.cos(), 0.0);

        let h = self.held;
        let axis = |plus: bool, minus: bool| f64::from(u8::from(plus)) - f64::from(u8::from(minus));
        let dir = forward * axis(h.forward, h.back) + right * axis(h.right, h.left) + DVec3::Z * axis(h.up, h.down);
        let speed = self.speed * if h.fast { FAST } else { 1.0 };
        let step = dir.normalize_or_zero() * speed * dt.clamp(0.0, 0.25);

        let distance = (camera.target - camera.eye).length().max(1e-3);
        camera.eye += step;
        camera.target = camera.eye + forward * distance;
    }
}

#[cfg(test)]
mod orbit_tests {
    use super::*;

    #[test]
    fn orbits_keep_the_distance_and_look_at_the_centre_at_utm_offsets() {
        let centre = DVec3::new(550_000.25, 4_180_000.5, 120.0);
        let mut camera = Camera::new(centre + DVec3::new(-30.0, -40.0, 20.0), centre, 60.0);
        let mut c = FlyControls::new(&camera, 1000.0);
        let d0 = (camera.eye - centre).length();
        c.orbit(&mut camera, centre, (250.0, 40.0));
        assert!(((camera.eye - centre).length() - d0).abs() < 1e-9 * d0);
        assert_eq!(camera.target, centre);
        c.orbit(&mut camera, centre, (-250.0, -40.0));
        assert!((camera.eye - (centre + DVec3::new(-30.0, -40.0, 20.0))).length() < 1e-6, "{:?}", camera.eye);
    }

    #[test]
    fn zoom_moves_towards_the_point_and_pan_keeps_the_direction() {
        let p = DVec3::new(550_000.0, 4_180_000.0, 100.0);
        let mut camera = Camera::new(p + DVec3::new(0.0, -100.0, 100.0), p, 60.0);
        let mut c = FlyControls::new(&camera, 1000.0);
        c.zoom_to(&mut camera, p, 1.0);
        assert!(((camera.eye - p).length() - 0.8 * 100.0 * 2f64.sqrt()).abs() < 1e-9);
        let f = camera.forward();
        c.pan(&mut camera, (100.0, 0.0), 720);
        assert!((camera.forward() - f).length() < 1e-12, "a pan keeps the view direction");
        assert!(camera.target.x < p.x, "dragging right moves the scene right: the eye left");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        Camera::new(DVec3::new(5e5, 4e6, 100.0), DVec3::new(5e5, 4e6 + 100.0, 100.0), 60.0)
    }

    #[test]
    fn w_moves_forward_at_the_speed_in_f64() {
        let mut cam = camera();
        let mut c = FlyControls::new(&cam, 1000.0);
        assert!(!c.is_active());
        assert!(c.key(KeyCode::KeyW, true));
        assert!(c.is_active());
        c.update(&mut cam, 0.1);
        assert!((cam.eye - DVec3::new(5e5, 4e6 + 10.0, 100.0)).length() < 1e-6, "{:?}", cam.eye);
        assert!((cam.forward() - DVec3::Y).length() < 1e-9);
        c.key(KeyCode::KeyW, false);
        let before = cam.eye;
        c.update(&mut cam, 0.1);
        assert_eq!(cam.eye, before);
    }

    #[test]
    fn strafe_and_vertical_follow_the_view_and_world_z() {
        let mut cam = camera();
        let mut c = FlyControls::new(&cam, 1000.0);
        c.key(KeyCode::KeyD, true);
        c.update(&mut cam, 0.1);
        assert!(cam.eye.x > 5e5 + 9.9, "D moves right (+x when looking along +y)");
        c.key(KeyCode::KeyD, false);
        c.key(KeyCode::KeyE, true);
        c.key(KeyCode::ShiftLeft, true);
        let z = cam.eye.z;
        c.update(&mut cam, 0.1);
        assert!((cam.eye.z - z - 40.0).abs() < 1e-6, "E up, Shift ×4");
    }

    #[test]
    fn mouse_look_turns_only_while_a_button_is_held() {
        let mut cam = camera();
        let mut c = FlyControls::new(&cam, 1000.0);
        c.cursor_moved(10.0, 10.0);
        c.cursor_moved(200.0, 10.0);
        assert!(!c.is_active());
        c.mouse_button(true);
        c.cursor_moved(210.0, 10.0);
        c.cursor_moved(210.0, -1000.0);
        c.update(&mut cam, 0.0);
        let f = cam.forward();
        assert!(f.x > 0.0, "moving the mouse right turns right: {f:?}");
        assert!(f.z > 0.99 && f.z < 1.0, "pitch is clamped short of straight up: {f:?}");
        assert!(cam.view_from_world_rotation().is_finite());
    }

    #[test]
    fn wheel_scales_speed_geometrically_within_bounds() {
        let c0 = FlyControls::new(&camera(), 1000.0);
        let mut c = c0.clone();
        c.wheel(2.0);
        assert!((c.speed / c0.speed - WHEEL_STEP * WHEEL_STEP).abs() < 1e-9);
        c.wheel(-4.0);
        assert!((c.speed * WHEEL_STEP * WHEEL_STEP / c0.speed - 1.0).abs() < 1e-9);
        c.wheel(-1e6);
        assert!(c.speed > 0.0);
        c.wheel(f64::NAN);
        assert!(c.speed.is_finite());
    }
}
