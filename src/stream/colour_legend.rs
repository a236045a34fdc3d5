//! A [`Legend`] drawn into a rendered frame's bottom-left corner
//! (`render --legend`): a ramp bar with its range and unit, or a swatch, the
//! ASPRS name and the count per class. It draws over a dark translucent box
//! only, so every pixel outside [`legend_rect`] stays the frame's.
//!
//! Text is DejaVu Sans, built into the binary (the figures' font,
//! [`crate::bench::plot::FONT_BYTES`]), laid out and rasterised with
//! `ab_glyph`: this needs the `figures` feature, as the figures do.

use super::colour::Legend;
use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use image::RgbaImage;

/// The box's colour, dark grey: it shows over a black background too.
const BOX: [u8; 3] = [32, 32, 32];

/// Margin from the frame's edge and padding inside the box, pixels.
const MARGIN: u32 = 8;

/// The font could not be parsed (a broken build, never a user's input).
#[derive(Debug, thiserror::Error)]
#[error("the built-in font assets/fonts/DejaVuSans.ttf is not a font ab_glyph can read")]
pub struct FontError;

/// Text size for a frame `height` pixels high.
fn text_px(height: u32) -> f32 {
    (height as f32 / 45.0).clamp(11.0, 22.0)
}

/// The lines of text and the rows a legend shows: (swatch colour or none, text).
fn lines(legend: &Legend) -> (String, Vec<(Option<u32>, String)>) {
    match legend {
        Legend::Ramp { title, unit, range, sqrt, .. } => {
            let unit = if unit.is_empty() { String::new() } else { format!(" {unit}") };
            let stretch = if *sqrt { " (√)" } else { "" };
            let ends = format!("{} – {}{unit}", Legend::label(range, range.lo), Legend::label(range, range.hi));
            (format!("{title}{stretch}"), vec![(None, ends)])
        }
        Legend::Classes { rows, counted } => (
            format!("Classification ({counted})"),
            rows.iter().map(|r| (Some(r.color), format!("{} {}: {}", r.class, r.name, r.count))).collect(),
        ),
    }
}

/// Where the legend goes in a `width`×`height` frame: (x, y, w, h).
pub fn legend_rect(legend: &Legend, width: u32, height: u32) -> Result<(u32, u32, u32, u32), FontError> {
    let px = text_px(height);
    let (title, rows) = lines(legend);
    let line = (px * 1.3).ceil() as u32;
    let swatch = if matches!(legend, Legend::Classes { .. }) { line } else { 0 };
    let text_w = rows
        .iter()
        .map(|r| text_width(&r.1, px))
        .chain([text_width(&title, px)])
        .try_fold(0f32, |a, w| w.map(|w| a.max(w)))?;
    let bar = if matches!(legend, Legend::Ramp { .. }) { line } else { 0 };
    let w = (text_w.ceil() as u32 + swatch).max(if bar > 0 { 10 * line } else { 0 }) + 2 * MARGIN;
    let h = line * (1 + rows.len() as u32) + bar + 2 * MARGIN;
    let (w, h) = (w.min(width.saturating_sub(2 * MARGIN)), h.min(height.saturating_sub(2 * MARGIN)));
    Ok((MARGIN, height.saturating_sub(h + MARGIN), w, h))
}

/// Draws `legend` into `img`'s bottom-left corner.
pub fn draw_legend(img: &mut RgbaImage, legend: &Legend) -> Result<(), FontError> {
    let (width, height) = img.dimensions();
    let (x0, y0, w, h) = legend_rect(legend, width, height)?;
    let px = text_px(height);
    let line = (px * 1.3).ceil() as u32;
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            blend(img, x as i32, y as i32, BOX, 0.7);
        }
    }
    let (title, rows) = lines(legend);
    let (left, mut top) = (x0 + MARGIN, y0 + MARGIN);
    let white = [255, 255, 255];
    draw_text(img, &title, (left as i32, top as i32), px, white)?;
    top += line;
    if let Legend::Ramp { ramp, .. } = legend {
        let bar_w = w.saturating_sub(2 * MARGIN).max(1);
        for x in 0..bar_w {
            let c = ramp.rgba((x as f32 + 0.5) / bar_w as f32);
            for y in top..top + line * 3 / 4 {
                blend(img, (left + x) as i32, y as i32, rgb(c), 1.0);
            }
        }
        top += line;
    }
    for (swatch, text) in rows {
        let mut tx = left;
        if let Some(c) = swatch {
            for y in top + 2..top + line - 2 {
                for x in left..left + line - 4 {
                    blend(img, x as i32, y as i32, rgb(c), 1.0);
                }
            }
            tx += line;
        }
        draw_text(img, &text, (tx as i32, top as i32), px, white)?;
        top += line;
    }
    Ok(())
}

fn rgb(c: u32) -> [u8; 3] {
    [c as u8, (c >> 8) as u8, (c >> 16) as u8]
}

/// Mixes `c` into the pixel at (x, y) with weight `a`; outside the image, nothing.
pub(crate) fn blend(img: &mut RgbaImage, x: i32, y: i32, c: [u8; 3], a: f32) {
    let (w, h) = img.dimensions();
    if x < 0 || y < 0 || x as u32 >= w || y as u32 >= h {
        return;
    }
    let p = img.get_pixel_mut(x as u32, y as u32);
    for (v, c) in p.0.iter_mut().zip(c) {
        *v = (f32::from(*v) * (1.0 - a) + f32::from(c) * a).round() as u8;
    }
}

fn face() -> Result<FontRef<'static>, FontError> {
    FontRef::try_from_slice(crate::bench::plot::FONT_BYTES).map_err(|_| FontError)
}

pub(crate) fn text_width(text: &str, px: f32) -> Result<f32, FontError> {
    let face = face()?;
    let font = face.as_scaled(PxScale::from(px));
    Ok(text.chars().map(|c| font.h_advance(font.glyph_id(c))).sum())
}

/// One line of `text`, `px` high, its top-left corner at `at`.
pub(crate) fn draw_text(img: &mut RgbaImage, text: &str, at: (i32, i32), px: f32, c: [u8; 3]) -> Result<(), FontError> {
    let face = face()?;
    let font = face.as_scaled(PxScale::from(px));
    let mut pen = 0.0;
    for ch in text.chars() {
        let id = font.glyph_id(ch);
        let glyph = id.with_scale_and_position(font.scale(), ab_glyph::point(pen, font.ascent()));
        if let Some(outline) = font.outline_glyph(glyph) {
            let b = outline.px_bounds();
            outline.draw(|x, y, cov| {
                blend(img, at.0 + b.min.x as i32 + x as i32, at.1 + b.min.y as i32 + y as i32, c, cov.min(1.0))
            });
        }
        pen += font.h_advance(id);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stream::colour::{ColorRange, Ramp};

    /// The legend changes pixels inside its rectangle, and none outside it.
    #[test]
    fn a_legend_draws_only_inside_its_corner() {
        let legend = Legend::Ramp {
            title: "Elevation",
            unit: "m",
            ramp: Ramp::Viridis,
            range: ColorRange::new(406.0, 520.0).unwrap(),
            sqrt: false,
        };
        let before = RgbaImage::from_pixel(320, 200, image::Rgba([90, 140, 200, 255]));
        let mut after = before.clone();
        draw_legend(&mut after, &legend).unwrap();
        let (x0, y0, w, h) = legend_rect(&legend, 320, 200).unwrap();
        let mut inside = 0;
        for (x, y, p) in after.enumerate_pixels() {
            let within = x >= x0 && x < x0 + w && y >= y0 && y < y0 + h;
            if p != before.get_pixel(x, y) {
                assert!(within, "({x}, {y}) changed outside the legend");
                inside += 1;
            }
        }
        assert!(inside as u32 > w * h / 2, "{inside} of {} pixels drawn", w * h);
        assert!(
            x0 <= MARGIN && y0 + h + MARGIN >= 200 && w < 320 * 3 / 5 && h < 200 / 2,
            "a corner: {x0},{y0} {w}x{h}"
        );
    }
}
