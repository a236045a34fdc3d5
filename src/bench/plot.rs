//! What every bench figure shares: the font, the colours, an RGB canvas
//! drawn with `plotters` and saved with `image`.
//!
//! Text is DejaVu Sans (`assets/fonts/DejaVuSans.ttf`, its licence beside
//! it), built into the binary, so figures need no system font. Every label
//! of a chart, a legend or a contact sheet is drawn by [`draw_text`]: laid
//! out and rasterised with `ab_glyph` (the crate plotters' own `ab_glyph`
//! feature uses) and blended onto the plotters canvas. plotters 0.3.7's own
//! text path places each glyph at its raster box instead of its bearing, so
//! letters jitter by a pixel ("phon g"); plotters draws everything else (the
//! coordinate mapping, log axes, shapes, dashed lines). The font is also
//! registered with plotters as `sans-serif`, so any plotters text is the same font.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use plotters::backend::BitMapBackend;
use plotters::coord::Shift;
use plotters::drawing::{DrawingArea, IntoDrawingArea};
use plotters::element::PathElement;
use plotters::style::text_anchor::HPos;
use plotters::style::{Color, FontStyle, RGBColor};
use std::sync::OnceLock;

/// DejaVu Sans, Bitstream Vera licence (`assets/fonts/LICENSE-DejaVu.txt`):
/// the figures' font, for anything else that needs one without a system font.
pub const FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The family every text style names; registered by [`Canvas::new`].
pub const FONT: &str = "sans-serif";

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    #[error("the built-in font assets/fonts/DejaVuSans.ttf ({bytes} bytes) is not a font plotters can read")]
    Font { bytes: usize },
    #[error("a figure of {width}x{height} pixels is too small: it needs at least {min_width}x{min_height}")]
    TooSmall { width: u32, height: u32, min_width: u32, min_height: u32 },
    #[error("cannot draw {figure}: {message}")]
    Draw { figure: String, message: String },
}

impl PlotError {
    /// A drawing error of `figure` (plotters' errors borrow the backend, so they are kept as text).
    pub fn draw(figure: &str, e: impl std::fmt::Display) -> PlotError {
        PlotError::Draw { figure: figure.to_string(), message: e.to_string() }
    }

    /// [`PlotError::draw`] of `figure`, for `map_err`.
    pub fn of<E: std::fmt::Display>(figure: &str) -> impl Fn(E) -> PlotError + '_ {
        move |e| PlotError::draw(figure, e)
    }
}

/// The font, parsed once.
fn face() -> Result<&'static FontRef<'static>, PlotError> {
    static FACE: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FACE.get_or_init(|| FontRef::try_from_slice(FONT_BYTES).ok())
        .as_ref()
        .ok_or(PlotError::Font { bytes: FONT_BYTES.len() })
}

/// Registers the font with plotters once; later calls return the first outcome.
fn register_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        face().map(|_| ())
    } else {
        Err(PlotError::Font { bytes: FONT_BYTES.len() })
    }
}

/// An RGB pixel buffer that plotters draws into, then handed to `image`.
pub struct Canvas {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Canvas {
    /// A `width`×`height` canvas filled with `background`, the font registered.
    pub fn new(width: u32, height: u32, background: RGBColor) -> Result<Canvas, PlotError> {
        register_font()?;
        let rgb = [background.0, background.1, background.2].repeat(width as usize * height as usize);
        Ok(Canvas { width, height, rgb })
    }

    /// Refuses a canvas smaller than a figure's layout needs.
    pub fn check_size((width, height): (u32, u32), (min_width, min_height): (u32, u32)) -> Result<(), PlotError> {
        if width < min_width || height < min_height {
            return Err(PlotError::TooSmall { width, height, min_width, min_height });
        }
        Ok(())
    }

    /// Draws with plotters on the whole canvas; `figure` names it in errors.
    pub fn draw<F>(&mut self, figure: &str, f: F) -> Result<(), PlotError>
    where
        F: FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), PlotError>,
    {
        let backend: BitMapBackend<'_> =
            BitMapBackend::with_buffer_and_format(&mut self.rgb, (self.width, self.height))
                .map_err(|e| PlotError::draw(figure, e))?;
        let root = backend.into_drawing_area();
        f(&root)?;
        root.present().map_err(|e| PlotError::draw(figure, e))
    }

    /// The canvas as an opaque RGBA image.
    pub fn into_image(self) -> Result<image::RgbaImage, PlotError> {
        let (w, h) = (self.width, self.height);
        let rgb = image::RgbImage::from_raw(w, h, self.rgb)
            .ok_or_else(|| PlotError::Draw { figure: "canvas".into(), message: format!("no {w}x{h} RGB buffer") })?;
        Ok(image::DynamicImage::ImageRgb8(rgb).to_rgba8())
    }
}

/// The area every figure draws on.
pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// A line of text's glyph coverage: (x, y, coverage) from its top-left corner.
type Coverage = Vec<(i32, i32, f32)>;

/// One line of text `size` pixels high (ascender to descender): its glyphs'
/// coverage, and its width.
fn rasterize(text: &str, size: f64) -> Result<(Coverage, f64), PlotError> {
    let font = face()?.as_scaled(PxScale::from(size as f32));
    let ascent = font.ascent();
    let (mut pen, mut prev, mut pixels) = (0.0_f32, None, Vec::new());
    for c in text.chars() {
        let id = font.glyph_id(c);
        if let Some(p) = prev {
            pen += font.kern(p, id);
        }
        let glyph = id.with_scale_and_position(font.scale(), ab_glyph::point(pen, ascent));
        if let Some(outline) = font.outline_glyph(glyph) {
            let b = outline.px_bounds();
            let (x0, y0) = (b.min.x as i32, b.min.y as i32);
            outline.draw(|x, y, c| pixels.push((x0 + x as i32, y0 + y as i32, c)));
        }
        pen += font.h_advance(id);
        prev = Some(id);
    }
    Ok((pixels, f64::from(pen)))
}

/// Width in pixels of `text` at `size`.
pub fn text_width(text: &str, size: f64) -> Result<f64, PlotError> {
    rasterize(text, size).map(|r| r.1)
}

/// Draws one line of text `size` pixels high with its ascender at `top`,
/// aligned on `x` as `align` says.
pub fn draw_text(
    area: &Area<'_>,
    text: &str,
    (x, top): (i32, i32),
    size: f64,
    colour: &RGBColor,
    align: HPos,
) -> Result<(), PlotError> {
    let (pixels, width) = rasterize(text, size)?;
    let left = x - match align {
        HPos::Left => 0,
        HPos::Center => (width / 2.0).round() as i32,
        HPos::Right => width.round() as i32,
    };
    for (px, py, c) in pixels.into_iter().filter(|p| p.2 > 0.0) {
        area.draw_pixel((left + px, top + py), &colour.mix(f64::from(c.min(1.0)))).map_err(PlotError::of(text))?;
    }
    Ok(())
}

/// Draws `text` turned a quarter left (reading upwards), its ascender at
/// `left` and its middle at height `centre`: a y axis's title.
pub fn draw_text_up(
    area: &Area<'_>,
    text: &str,
    (left, centre): (i32, i32),
    size: f64,
    colour: &RGBColor,
) -> Result<(), PlotError> {
    let (pixels, width) = rasterize(text, size)?;
    let bottom = centre + (width / 2.0).round() as i32;
    for (px, py, c) in pixels.into_iter().filter(|p| p.2 > 0.0) {
        area.draw_pixel((left + py, bottom - px), &colour.mix(f64::from(c.min(1.0)))).map_err(PlotError::of(text))?;
    }
    Ok(())
}

/// Ticks at 1, 2 or 5 × 10^k steps between `lo` and `hi`, about `count` of them.
pub fn linear_ticks(lo: f64, hi: f64, count: usize) -> Vec<f64> {
    let span = hi - lo;
    if !span.is_finite() || span <= 0.0 {
        return vec![lo];
    }
    let raw = span / count.max(1) as f64;
    let e = raw.log10().floor() as i32;
    // n × 10^e, divided where e < 0 so that 15 × 10^-2 is exactly 0.15.
    let value = |n: i64| if e < 0 { n as f64 / 10f64.powi(-e) } else { n as f64 * 10f64.powi(e) };
    // The step (m × 10^e) whose tick count is nearest `count`.
    let off = |m: i64| (span / value(m) - count as f64).abs();
    let m = [1, 2, 5, 10].into_iter().fold(1, |a, b| if off(b) < off(a) { b } else { a });
    let step = value(m);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|i| value(i * m)).collect()
}

/// Ticks of a log axis: 1, 2, 5 × 10^k between `lo` and `hi` (every integer
/// multiple where that gives fewer than three).
pub fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let ticks = |multiples: &[f64]| -> Vec<f64> {
        let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (a..=b)
            .flat_map(|k| multiples.iter().map(move |m| m * 10f64.powi(k)))
            .filter(|&v| v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9))
            .collect()
    };
    let ticks_125 = ticks(&[1.0, 2.0, 5.0]);
    if ticks_125.len() >= 3 {
        ticks_125
    } else {
        ticks(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    }
}

/// What [`draw_axes`] draws around a chart's plotting area.
#[derive(Clone, Copy)]
pub struct Axes<'a> {
    /// Data ranges of x and y.
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub x_ticks: &'a [f64],
    pub y_ticks: &'a [f64],
    /// Axis titles; an empty one is not drawn.
    pub x_title: &'a str,
    pub y_title: &'a str,
    pub label_size: f64,
    pub title_size: f64,
}

/// Colours of axis text, axes and grid lines.
pub const INK: RGBColor = RGBColor(30, 30, 30);
const TICK_INK: RGBColor = RGBColor(70, 70, 70);
const AXIS: RGBColor = RGBColor(90, 90, 90);
const GRID: RGBColor = RGBColor(228, 228, 228);

/// Pixels left of the plotting area that y tick labels and the y title take.
pub fn y_label_area(axes: &Axes<'_>) -> Result<u32, PlotError> {
    let widest = axes
        .y_ticks
        .iter()
        .map(|&v| text_width(&tick(v), axes.label_size))
        .try_fold(0.0_f64, |a, b| b.map(|b| a.max(b)))?;
    let title = if axes.y_title.is_empty() { 0.0 } else { axes.title_size * 1.6 };
    Ok((widest + axes.label_size * 0.8 + title + 6.0).ceil() as u32)
}

/// Pixels below the plotting area that x tick labels and the x title take.
pub fn x_label_area(axes: &Axes<'_>) -> u32 {
    let title = if axes.x_title.is_empty() { 0.0 } else { axes.title_size * 1.5 };
    (axes.label_size * 1.9 + title + 4.0).ceil() as u32
}

/// Grid lines at the ticks, the left and bottom axes with tick marks, tick
/// labels and axis titles; `at` maps data coordinates to canvas pixels.
pub fn draw_axes(root: &Area<'_>, axes: &Axes<'_>, at: &dyn Fn(f64, f64) -> (i32, i32)) -> Result<(), PlotError> {
    let fail = PlotError::of("the axes");
    let (x0, x1) = axes.x;
    let (y0, y1) = axes.y;
    let (left, bottom) = at(x0, y0);
    let (right, top) = at(x1, y1);
    let mark = (axes.label_size * 0.35).round() as i32;
    for &v in axes.y_ticks {
        let (_, y) = at(x0, v);
        root.draw(&PathElement::new(vec![(left, y), (right, y)], GRID)).map_err(&fail)?;
        root.draw(&PathElement::new(vec![(left - mark, y), (left, y)], AXIS)).map_err(&fail)?;
        let top = y - (axes.label_size / 2.0).round() as i32;
        draw_text(root, &tick(v), (left - mark - 4, top), axes.label_size, &TICK_INK, HPos::Right)?;
    }
    for &v in axes.x_ticks {
        let (x, _) = at(v, y0);
        root.draw(&PathElement::new(vec![(x, top), (x, bottom)], GRID)).map_err(&fail)?;
        root.draw(&PathElement::new(vec![(x, bottom), (x, bottom + mark)], AXIS)).map_err(&fail)?;
        draw_text(root, &tick(v), (x, bottom + mark + 3), axes.label_size, &TICK_INK, HPos::Center)?;
    }
    let axis = AXIS.stroke_width(1);
    root.draw(&PathElement::new(vec![(left, top), (left, bottom), (right, bottom)], axis)).map_err(&fail)?;
    if !axes.x_title.is_empty() {
        let y = bottom + mark + 3 + (axes.label_size * 1.4) as i32 + 4;
        draw_text(root, axes.x_title, ((left + right) / 2, y), axes.title_size, &INK, HPos::Center)?;
    }
    if !axes.y_title.is_empty() {
        let x = left - y_label_area(axes)? as i32;
        draw_text_up(root, axes.y_title, (x, (top + bottom) / 2), axes.title_size, &INK)?;
    }
    Ok(())
}

/// The fixed colours of the shading methods, the same in every figure.
const METHOD_COLOURS: [(&str, RGBColor); 5] = [
    ("pointao", RGBColor(31, 119, 180)),
    ("ssao", RGBColor(255, 127, 14)),
    ("edl", RGBColor(44, 160, 44)),
    ("phong", RGBColor(127, 127, 127)),
    ("none", RGBColor(23, 23, 23)),
];

/// Colours for other curves (variants such as `pointao+blur`), in turn.
const OTHER_COLOURS: [RGBColor; 10] = [
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(174, 199, 232),
    RGBColor(0, 0, 128),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
];

/// A colour for each of `methods` (in order, distinct): a method's own
/// colour where it has one, else the next of the others.
pub fn method_colours(methods: &[&str]) -> Vec<RGBColor> {
    let mut others = OTHER_COLOURS.iter().cycle();
    methods
        .iter()
        .map(|m| match METHOD_COLOURS.iter().find(|(name, _)| name == m) {
            Some(&(_, c)) => c,
            None => *others.next().unwrap_or(&OTHER_COLOURS[0]),
        })
        .collect()
}

/// A tick label without trailing zeros: 0.05, 0.5, 2, 15.
pub fn tick(v: f64) -> String {
    let digits = if v == 0.0 || !v.is_finite() || v.abs() >= 10.0 {
        0
    } else if v.abs() >= 1.0 {
        1
    } else {
        (2 - v.abs().log10().floor() as i32).clamp(2, 4) as usize
    };
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_numbers_without_trailing_zeros_and_method_colours_are_distinct() {
        assert_eq!(
            [tick(0.05), tick(0.5), tick(2.0), tick(15.0), tick(0.125), tick(0.0)],
            ["0.05", "0.5", "2", "15", "0.125", "0"]
        );
        assert_eq!(log_ticks(1.2, 100.0), [2.0, 5.0, 10.0, 20.0, 50.0, 100.0]);
        assert_eq!(linear_ticks(0.0, 0.2, 5), [0.0, 0.05, 0.1, 0.15, 0.2]);
        assert_eq!(linear_ticks(-0.9, 1.0, 8), [-0.8, -0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        let c = method_colours(&["pointao", "pointao+blur", "ssao", "ssao+blur", "edl", "pointao-slides"]);
        for (i, a) in c.iter().enumerate() {
            assert!(c[i + 1..].iter().all(|b| b != a), "{c:?}");
        }
    }
}
