//! A profile drawn as a side view: distance along the line against z, true
//! shapes by default (a metre is as many pixels up as along; the range that
//! has room to spare is widened, centred, so the plot fills its area).
//!
//! Points are coloured by ASPRS class with the viewer's palette, or by an
//! elevation ramp where the dataset stores no classes. The view is from the
//! right of the line's direction: points farther across the strip are drawn
//! first, nearer ones over them. Axes, ticks and text come from
//! [`crate::bench::plot`], as every figure's do.

use super::measure::LinearUnit;
use super::profile::{ProfilePoint, Strip};
use crate::bench::plot::{
    draw_axes, draw_text, linear_ticks, x_label_area, y_label_area, Axes, Canvas, PlotError, INK,
};
use crate::progress::{count, number};
use crate::stream::colour::{class_color, Ramp};
use plotters::element::Rectangle;
use plotters::style::text_anchor::HPos;
use plotters::style::{Color, RGBColor};

/// The smallest canvas the layout fits.
const MIN_SIZE: (u32, u32) = (480, 240);
const LEGEND_WIDTH: u32 = 200;

/// ASPRS class names (LAS 1.4 R15 table 17) for the legend.
fn class_name(class: u8) -> String {
    match class {
        0 => "never classified".into(),
        1 => "unclassified".into(),
        2 => "ground".into(),
        3 => "low vegetation".into(),
        4 => "medium vegetation".into(),
        5 => "high vegetation".into(),
        6 => "building".into(),
        7 => "low point (noise)".into(),
        8 => "model key point".into(),
        9 => "water".into(),
        10 => "rail".into(),
        11 => "road surface".into(),
        12 => "overlap".into(),
        13 => "wire guard".into(),
        14 => "wire conductor".into(),
        15 => "transmission tower".into(),
        16 => "wire connector".into(),
        17 => "bridge deck".into(),
        18 => "high noise".into(),
        c => format!("class {c}"),
    }
}

fn rgb(c: u32) -> RGBColor {
    RGBColor(c as u8, (c >> 8) as u8, (c >> 16) as u8)
}

/// Draws the profile; `z` is the z range to show (the points', or the dataset's when there are none).
pub fn draw(
    points: &[ProfilePoint],
    strip: &Strip,
    z: Option<(f64, f64)>,
    unit: &LinearUnit,
    opts: &super::profile::PlotOptions,
) -> Result<image::RgbaImage, PlotError> {
    let (w, h) = opts.size;
    Canvas::check_size((w, h), MIN_SIZE)?;
    let u = &unit.symbol;
    let (z0, z1) = z.unwrap_or((0.0, 1.0));
    let (label_size, title_size) = (15.0, 16.0);
    let x_title = format!("distance along the line ({u})");
    let z_title = format!("z ({u})");
    // Ticks depend on the ranges and the margins on the tick labels: lay out
    // with the data's range first, then once more with the final one.
    let mut ranges = ((0.0, strip.length()), (z0, z1));
    let (top, right) = (54u32, LEGEND_WIDTH + 16);
    let (mut left, mut bottom) = (70u32, 40u32);
    for _ in 0..2 {
        let probe = axes(ranges, (w, h), &x_title, &z_title, label_size, title_size);
        left = y_label_area(&probe.axes())? + 12;
        bottom = x_label_area(&probe.axes()) + 10;
        let (pw, ph) = (f64::from(w - left - right), f64::from(h - top - bottom));
        ranges = fit(strip.length(), (z0, z1), (pw, ph), opts.exaggeration);
    }
    let (pw, ph) = (w - left - right, h - top - bottom);
    let ((x0, x1), (y0, y1)) = ranges;
    let at = |x: f64, y: f64| -> (i32, i32) {
        let px = f64::from(left) + (x - x0) / (x1 - x0) * f64::from(pw);
        let py = f64::from(top + ph) - (y - y0) / (y1 - y0) * f64::from(ph);
        (px.round() as i32, py.round() as i32)
    };
    let ticks = axes(ranges, (w, h), &x_title, &z_title, label_size, title_size);

    // Far across the strip first; draw order by index, so the sort leaves `points` as it is.
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| points[b].offset.total_cmp(&points[a].offset));
    let per_point = f64::from(pw) * f64::from(ph) / points.len().max(1) as f64;
    let dot: i32 = if per_point >= 60.0 {
        3
    } else if per_point >= 12.0 {
        2
    } else {
        1
    };
    let classified = points.iter().any(|p| p.point.classification.is_some());
    let colour = |p: &ProfilePoint| match p.point.classification {
        Some(c) => rgb(class_color(c)),
        None => rgb(Ramp::Classic.rgba(((p.point.z - z0) / (z1 - z0).max(f64::MIN_POSITIVE)) as f32)),
    };
    let mut classes = [0u64; 256];
    points.iter().filter_map(|p| p.point.classification).for_each(|c| classes[usize::from(c)] += 1);

    let mut canvas = Canvas::new(w, h, RGBColor(255, 255, 255))?;
    canvas.draw("the profile", |root| {
        draw_axes(root, &ticks.axes(), &at)?;
        let (lo, hi) = (left as i32, (left + pw) as i32);
        let (top_px, bottom_px) = (top as i32, (top + ph) as i32);
        for &i in &order {
            let p = &points[i];
            let (px, py) = at(p.distance, p.point.z);
            let c = colour(p);
            for dy in 0..dot {
                for dx in 0..dot {
                    let (x, y) = (px + dx - dot / 2, py + dy - dot / 2);
                    if (lo..=hi).contains(&x) && (top_px..=bottom_px).contains(&y) {
                        root.draw_pixel((x, y), &c).map_err(PlotError::of("a point"))?;
                    }
                }
            }
        }
        let [lx0, ly0, lx1, ly1] = strip.line;
        let title = format!(
            "Profile ({}, {}) → ({}, {}), {} {u} wide: {} points",
            number(lx0),
            number(ly0),
            number(lx1),
            number(ly1),
            number(strip.width),
            count(points.len() as u64)
        );
        draw_text(root, &title, (left as i32, 14), 18.0, &INK, HPos::Left)?;
        let aspect = if opts.exaggeration == 1.0 {
            "true scale".to_string()
        } else {
            format!("vertical exaggeration ×{}", number(opts.exaggeration))
        };
        draw_text(root, &aspect, ((left + pw) as i32, 18), 14.0, &RGBColor(90, 90, 90), HPos::Right)?;
        // Legend, to the right of the plot.
        let lx = (left + pw + 24) as i32;
        let mut ly = top as i32;
        let swatch = |root: &crate::bench::plot::Area<'_>, y: i32, c: RGBColor| {
            root.draw(&Rectangle::new([(lx, y + 2), (lx + 12, y + 14)], c.filled()))
                .map_err(PlotError::of("the legend"))
        };
        if classified {
            draw_text(root, "classification", (lx, ly), 14.0, &INK, HPos::Left)?;
            ly += 24;
            for c in (0..=255u8).filter(|&c| classes[usize::from(c)] > 0) {
                if ly + 18 > bottom_px {
                    break;
                }
                swatch(root, ly, rgb(class_color(c)))?;
                let text = format!("{c} {} ({})", class_name(c), count(classes[usize::from(c)]));
                draw_text(root, &text, (lx + 18, ly), 13.0, &INK, HPos::Left)?;
                ly += 20;
            }
        } else if !points.is_empty() {
            draw_text(root, &format!("elevation ({u})"), (lx, ly), 14.0, &INK, HPos::Left)?;
            ly += 24;
            let steps = 5;
            for s in (0..=steps).rev() {
                let t = f64::from(s) / f64::from(steps);
                swatch(root, ly, rgb(Ramp::Classic.rgba(t as f32)))?;
                let text = format!("{:.2}", z0 + t * (z1 - z0));
                draw_text(root, &text, (lx + 18, ly), 13.0, &INK, HPos::Left)?;
                ly += 20;
            }
        }
        if points.is_empty() {
            let (cx, cy) = ((left + pw / 2) as i32, (top + ph / 2) as i32);
            draw_text(root, "no points in the strip", (cx, cy - 9), 18.0, &RGBColor(120, 120, 120), HPos::Center)?;
        }
        Ok(())
    })?;
    canvas.into_image()
}

/// The ranges of distance and z that fill a `pw`×`ph` plot with `exaggeration`
/// times as many pixels per unit up as along: the data's, one of them widened about its middle.
fn fit(length: f64, (z0, z1): (f64, f64), (pw, ph): (f64, f64), exaggeration: f64) -> ((f64, f64), (f64, f64)) {
    let pad = ((z1 - z0) * 0.05).max(length * 1e-3).max(1e-6);
    let (z0, z1) = (z0 - pad, z1 + pad);
    // Pixels per unit along, the smaller of what each axis allows.
    let s = (pw / length).min(ph / ((z1 - z0) * exaggeration));
    let (xs, zs) = (pw / s, ph / (s * exaggeration));
    let (xm, zm) = (length / 2.0, (z0 + z1) / 2.0);
    ((xm - xs / 2.0, xm + xs / 2.0), (zm - zs / 2.0, zm + zs / 2.0))
}

/// The ticks and titles of a layout.
struct Layout<'a> {
    x: (f64, f64),
    y: (f64, f64),
    x_ticks: Vec<f64>,
    y_ticks: Vec<f64>,
    x_title: &'a str,
    y_title: &'a str,
    label_size: f64,
    title_size: f64,
}

impl Layout<'_> {
    fn axes(&self) -> Axes<'_> {
        Axes {
            x: self.x,
            y: self.y,
            x_ticks: &self.x_ticks,
            y_ticks: &self.y_ticks,
            x_title: self.x_title,
            y_title: self.y_title,
            label_size: self.label_size,
            title_size: self.title_size,
        }
    }
}

fn axes<'a>(
    (x, y): ((f64, f64), (f64, f64)),
    (w, h): (u32, u32),
    x_title: &'a str,
    y_title: &'a str,
    label_size: f64,
    title_size: f64,
) -> Layout<'a> {
    let x_ticks = linear_ticks(x.0, x.1, (w / 140).max(3) as usize);
    let y_ticks = linear_ticks(y.0, y.1, (h / 70).max(3) as usize);
    Layout { x, y, x_ticks, y_ticks, x_title, y_title, label_size, title_size }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn survey_profile_ranges_keep_true_shapes_and_fill_the_plot() {
        // 100 along, 10 up, into 1000×500 pixels: 10 px a unit, z widened to 50 units.
        let ((x0, x1), (z0, z1)) = fit(100.0, (0.0, 10.0), (1000.0, 500.0), 1.0);
        assert!((x1 - x0 - 100.0).abs() < 1e-9 && ((z1 - z0) - 50.0).abs() < 1e-9, "{x0} {x1} {z0} {z1}");
        assert!(((z0 + z1) / 2.0 - 5.0).abs() < 1e-9, "z centred on the data");
        // Pixels per unit equal on both axes, times the exaggeration.
        let ((x0, x1), (z0, z1)) = fit(10.0, (0.0, 100.0), (1000.0, 500.0), 2.0);
        let (sx, sz) = (1000.0 / (x1 - x0), 500.0 / (z1 - z0));
        assert!((sz / sx - 2.0).abs() < 1e-9 && x0 < 0.0 && x1 > 10.0, "{sx} {sz}");
    }
}
