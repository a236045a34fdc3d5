//! The view settings the panel and the keys change, and how they reach the
//! session and the frame parameters.
//!
//! One struct is the single source of truth: the egui panel edits it, the
//! keys edit it, and each frame [`Settings::apply`] copies it into
//! [`SessionOptions`] (colour mode, point budget: the session allows changing
//! both between frames) and [`FrameParams`] (splat path, point size, blend,
//! fill, and whether the shading reads normals).

use crate::render::{FrameParams, SplatMode, DEFAULT_BLEND, DEFAULT_FILL};
use crate::stream::SessionOptions;
use crate::stream::{ColorMode, ColorRange, ColorSpec, Ramp};
use winit::keyboard::KeyCode;

/// Range of the point budget slider and keys.
pub const POINT_BUDGET_RANGE: (u64, u64) = (10_000, 100_000_000);
/// Range of the point size slider and keys (multiple of the node spacing).
pub const POINT_SIZE_RANGE: (f32, f32) = (0.1, 8.0);

/// Every colour mode, in the order of the keys 1–8.
pub const COLOR_MODES: [ColorMode; 8] = ColorMode::ALL;

/// The keys that pick a colour mode, in the order of [`COLOR_MODES`].
const COLOR_KEYS: [KeyCode; 8] = [
    KeyCode::Digit1,
    KeyCode::Digit2,
    KeyCode::Digit3,
    KeyCode::Digit4,
    KeyCode::Digit5,
    KeyCode::Digit6,
    KeyCode::Digit7,
    KeyCode::Digit8,
];

use crate::shading::{ShadeParams, Shading};

/// What the user can change while viewing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    pub point_budget: u64,
    pub splat: SplatMode,
    pub color: ColorMode,
    /// The ramp of scalar modes; `None`: each mode's default.
    pub ramp: Option<Ramp>,
    /// A range given on the command line, and the mode it is for (other modes take the dataset's).
    pub range: Option<(ColorMode, ColorRange)>,
    pub point_size: f32,
    /// Compute path: blend the colours of the nearest surface.
    pub blend: bool,
    /// Fill the holes that surface encloses (both paths).
    pub fill: bool,
    /// Shading of the G-buffer, with every method's parameters (its `fov_y`
    /// is set from the frame).
    pub shade: ShadeParams,
    /// Whether the settings panel is shown.
    pub show_panel: bool,
    /// Whether the HUD is shown.
    pub show_hud: bool,
}

impl Settings {
    pub fn new(session: &SessionOptions, splat: SplatMode, point_size: f32) -> Settings {
        Settings {
            point_budget: session.point_budget.clamp(POINT_BUDGET_RANGE.0, POINT_BUDGET_RANGE.1),
            splat,
            color: session.color.mode,
            ramp: session.color.ramp,
            range: session.color.range.map(|r| (session.color.mode, r)),
            point_size: point_size.clamp(POINT_SIZE_RANGE.0, POINT_SIZE_RANGE.1),
            blend: DEFAULT_BLEND,
            fill: DEFAULT_FILL,
            shade: ShadeParams::new(Shading::PointAo, 1.0),
            show_panel: true,
            show_hud: true,
        }
    }

    /// A key press; returns whether it changed a setting.
    ///
    /// `1`–`8` colour by RGB / intensity / elevation / classification /
    /// return number / source ID / GPS time / density, `C` cycles the colour
    /// mode, `R` the ramp, `P` switches the splat path (quad ↔ compute),
    /// `B` blends colours on/off (compute path),
    /// `+`/`-` scale the point size, `]`/`[` double/halve the point budget,
    /// `F1` shows/hides the panel, `H` the HUD.
    pub fn apply_key(&mut self, code: KeyCode) -> bool {
        let before = *self;
        match code {
            code if COLOR_KEYS.contains(&code) => {
                self.color = COLOR_MODES[COLOR_KEYS.iter().position(|k| *k == code).unwrap_or(0)];
            }
            KeyCode::KeyR => {
                let now = self.ramp.unwrap_or(self.color.default_ramp());
                let i = Ramp::ALL.iter().position(|r| *r == now).unwrap_or(0);
                self.ramp = Some(Ramp::ALL[(i + 1) % Ramp::ALL.len()]);
            }
            KeyCode::KeyC => {
                let i = COLOR_MODES.iter().position(|m| *m == self.color).unwrap_or(0);
                self.color = COLOR_MODES[(i + 1) % COLOR_MODES.len()];
            }
            KeyCode::KeyP => {
                self.splat = match self.splat {
                    SplatMode::Quad => SplatMode::Compute,
                    SplatMode::Compute => SplatMode::Quad,
                }
            }
            KeyCode::KeyB => self.blend = !self.blend,
            KeyCode::Equal | KeyCode::NumpadAdd => self.scale_point_size(1.25),
            KeyCode::Minus | KeyCode::NumpadSubtract => self.scale_point_size(0.8),
            KeyCode::BracketRight => self.scale_point_budget(2.0),
            KeyCode::BracketLeft => self.scale_point_budget(0.5),
            KeyCode::F1 => self.show_panel = !self.show_panel,
            KeyCode::KeyH => self.show_hud = !self.show_hud,
            _ => {}
        }
        *self != before
    }

    /// The colours asked for: the mode, the ramp, and the command line's range where it is for this mode.
    pub fn color_spec(&self) -> ColorSpec {
        let range = self.range.filter(|(m, _)| *m == self.color).map(|(_, r)| r);
        ColorSpec { mode: self.color, ramp: self.ramp, range }
    }

    fn scale_point_size(&mut self, f: f32) {
        self.point_size = (self.point_size * f).clamp(POINT_SIZE_RANGE.0, POINT_SIZE_RANGE.1);
    }

    fn scale_point_budget(&mut self, f: f64) {
        let b = (self.point_budget as f64 * f).round() as u64;
        self.point_budget = b.clamp(POINT_BUDGET_RANGE.0, POINT_BUDGET_RANGE.1);
    }

    /// Copies the settings into the session's options and a frame's parameters.
    pub fn apply(&self, session: &mut SessionOptions, params: &mut FrameParams) {
        session.point_budget = self.point_budget;
        session.color = self.color_spec();
        params.splat = self.splat;
        params.point_size = self.point_size;
        params.blend = self.blend;
        params.fill = self.fill;
        params.normals = self.shade.shading.needs_normals();
    }
}

/// A short name for a colour mode, for the panel and the HUD.
pub fn color_name(mode: ColorMode) -> &'static str {
    mode.name()
}

/// A short name for a splat path.
pub fn splat_name(mode: SplatMode) -> &'static str {
    match mode {
        SplatMode::Quad => "Quads (adaptive size)",
        SplatMode::Compute => "Compute (adaptive size)",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use glam::DVec3;

    #[test]
    fn keys_change_settings_within_their_ranges() {
        let mut s = Settings::new(&SessionOptions::default(), SplatMode::Quad, 1.0);
        assert!(s.apply_key(KeyCode::Digit3));
        assert_eq!(s.color, ColorMode::Elevation);
        assert!(s.apply_key(KeyCode::KeyC));
        assert_eq!(s.color, ColorMode::Classification);
        assert!(s.apply_key(KeyCode::KeyC));
        assert_eq!(s.color, ColorMode::ReturnNumber);
        assert!(s.apply_key(KeyCode::Digit8));
        assert_eq!(s.color, ColorMode::Density);
        assert!(s.apply_key(KeyCode::KeyC));
        assert_eq!(s.color, ColorMode::Rgb);
        assert!(s.apply_key(KeyCode::Digit8));
        assert!(s.apply_key(KeyCode::KeyR));
        assert_eq!(s.color_spec().ramp(), Ramp::Turbo, "viridis (density's default) → turbo");
        assert!(s.apply_key(KeyCode::KeyP));
        assert_eq!(s.splat, SplatMode::Compute);
        assert!(s.apply_key(KeyCode::KeyB));
        assert_eq!(s.blend, !DEFAULT_BLEND);
        for _ in 0..100 {
            s.apply_key(KeyCode::BracketRight);
            s.apply_key(KeyCode::Equal);
        }
        assert_eq!(s.point_budget, POINT_BUDGET_RANGE.1);
        assert_eq!(s.point_size, POINT_SIZE_RANGE.1);
        assert!(!s.apply_key(KeyCode::BracketRight), "no change at the limit");
        assert!(!s.apply_key(KeyCode::KeyZ));
    }

    #[test]
    fn a_command_line_range_holds_for_its_mode_only() {
        let range = ColorRange::new(100.0, 200.0).unwrap();
        let opts = SessionOptions {
            color: ColorSpec { mode: ColorMode::Elevation, ramp: Some(Ramp::Turbo), range: Some(range) },
            ..SessionOptions::default()
        };
        let mut s = Settings::new(&opts, SplatMode::Quad, 1.0);
        assert_eq!(s.color_spec(), opts.color);
        s.apply_key(KeyCode::Digit2);
        assert_eq!(s.color_spec(), ColorSpec { mode: ColorMode::Intensity, ramp: Some(Ramp::Turbo), range: None });
        s.apply_key(KeyCode::Digit3);
        assert_eq!(s.color_spec().range, Some(range));
    }

    #[test]
    fn apply_reaches_session_and_frame() {
        let mut s = Settings::new(&SessionOptions::default(), SplatMode::Quad, 1.0);
        s.apply_key(KeyCode::KeyP);
        s.apply_key(KeyCode::Digit2);
        s.apply_key(KeyCode::BracketLeft);
        s.apply_key(KeyCode::KeyB);
        let mut opts = SessionOptions::default();
        let cam = Camera::new(DVec3::ZERO, DVec3::Y, 60.0);
        let mut params = FrameParams::new(&cam, 64, 64);
        s.apply(&mut opts, &mut params);
        assert_eq!(opts.color, ColorMode::Intensity.into());
        assert_eq!(opts.point_budget, SessionOptions::default().point_budget / 2);
        assert_eq!(params.splat, SplatMode::Compute);
        assert_eq!(params.blend, !DEFAULT_BLEND);
    }
}
