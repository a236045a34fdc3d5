//! `bench ao`: the speed/accuracy trade of every shading setting on one frame.
//!
//! For each setting of a grid (PointAO S_r × S_h × blur, SSAO at its sample
//! counts × blur, EDL) the frame is shaded `repeats` times after one warm-up
//! and the median time kept: GPU ms from timestamp queries when the device
//! has them, else (and always on CPU adapters such as lavapipe, whose
//! timestamps do not follow the work) the wall-clock ms of a
//! submitted-and-waited run ("adapter ms"; the row says which). The term is then compared, on foreground pixels
//! only, with the ground truth ([`super::truth`]) and with a converged
//! PointAO (the default S_r, S_h = 1024, no blur), each after a least-squares
//! fit a·term + b (none of these is calibrated to physical AO): RMSE and a
//! mean SSIM over 7×7 windows of foreground pixels. [`plot`] draws error
//! against ms, one curve per method through its Pareto front (the cheapest
//! settings that no cheaper one beats), every setting as a marker.

use super::font;
use super::{AoParams, ShadeParams, Shading, ShadingInputs, ShadingPass, SsaoParams};
use crate::render::{RenderContext, RenderError, Renderer};
use crate::stats::median;

/// What a bench shades: the renderer's G-buffer, or inputs uploaded from the CPU.
#[derive(Clone, Copy)]
pub enum Source<'a> {
    Renderer(&'a Renderer),
    Inputs(&'a ShadingInputs),
}

impl Source<'_> {
    fn run(
        &self,
        ctx: &RenderContext,
        pass: &mut ShadingPass,
        params: &ShadeParams,
    ) -> Result<Option<f64>, RenderError> {
        match self {
            Source::Renderer(r) => pass.run(ctx, r, params),
            Source::Inputs(i) => pass.run_inputs(ctx, i, params),
        }
    }
}

/// One setting of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct AoSetting {
    /// The curve it belongs to ("pointao", "pointao+blur", "ssao", …).
    pub method: String,
    pub settings: String,
    pub params: ShadeParams,
}

/// The grid: PointAO S_r ∈ {1, 2, 3, 4} × S_h ∈ {4, 8, 16, 32, 64} ×
/// blur off/on, the same without blur with the tangent-plane reference
/// ("pointao-plane", `AoParams::plane_reference`), SSAO at 8 … 128 samples ×
/// blur, and EDL.
pub fn default_grid(fov_y: f32) -> Vec<AoSetting> {
    let mut grid = Vec::new();
    for blur in [false, true] {
        let suffix = if blur { "+blur" } else { "" };
        for s_r in [1, 2, 3, 4] {
            for s_h in [4, 8, 16, 32, 64] {
                let mut p = ShadeParams::new(Shading::PointAo, fov_y);
                p.ao = AoParams { hemispheres: s_r, samples: s_h, blur, ..p.ao };
                grid.push(AoSetting {
                    method: format!("pointao{suffix}"),
                    settings: format!("S_r={s_r} S_h={s_h}"),
                    params: p,
                });
            }
        }
        if !blur {
            for s_r in [1, 2, 3, 4] {
                for s_h in [4, 8, 16, 32, 64] {
                    let mut p = ShadeParams::new(Shading::PointAo, fov_y);
                    p.ao = AoParams { hemispheres: s_r, samples: s_h, plane_reference: true, ..p.ao };
                    grid.push(AoSetting {
                        method: "pointao-plane".into(),
                        settings: format!("S_r={s_r} S_h={s_h}"),
                        params: p,
                    });
                }
            }
        }
        for samples in [8, 16, 32, 64, 96, 128] {
            let mut p = ShadeParams::new(Shading::Ssao, fov_y);
            p.ssao = SsaoParams { samples, blur, ..p.ssao };
            grid.push(AoSetting { method: format!("ssao{suffix}"), settings: format!("samples={samples}"), params: p });
        }
    }
    grid.push(AoSetting {
        method: "edl".into(),
        settings: "8 neighbours".into(),
        params: ShadeParams::new(Shading::Edl, fov_y),
    });
    let cost = crate::bench::ao_cost::cost_grid(fov_y);
    grid.extend(cost.into_iter().map(|(method, settings, params)| AoSetting { method, settings, params }));
    grid
}

/// One row of `bench ao`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AoRow {
    pub method: String,
    pub settings: String,
    /// Median ms a frame of shading.
    pub ms: f64,
    /// "gpu" (timestamp queries) or "wall" (submit and wait).
    pub timing: &'static str,
    pub rmse_truth: Option<f64>,
    pub ssim_truth: Option<f64>,
    pub rmse_converged: f64,
    pub ssim_converged: f64,
}

/// Runs the grid. `truth` is the ground-truth AO of the same view and size
/// (or `None`); the foreground is where the G-buffer has depth (and the truth a hit).
#[allow(clippy::too_many_arguments)]
pub fn bench_ao(
    ctx: &RenderContext,
    pass: &mut ShadingPass,
    source: Source<'_>,
    depth: &[f32],
    truth: Option<(&[f32], &[f32])>,
    grid: &[AoSetting],
    repeats: u32,
    fov_y: f32,
) -> Result<Vec<AoRow>, RenderError> {
    let mask = foreground(depth, truth.map(|t| t.1));
    let (w, h) = source_size(source);
    let mut converged = ShadeParams::new(Shading::PointAo, fov_y);
    converged.ao.samples = 1024;
    source.run(ctx, pass, &converged)?;
    let reference = pass.read_ao(ctx)?;
    grid.iter()
        .map(|setting| {
            let (ms, timing) = time(ctx, pass, source, &setting.params, repeats)?;
            let term = pass.read_ao(ctx)?;
            let (rmse_converged, ssim_converged) = compare(&term, &reference, &mask, w, h);
            let (rmse_truth, ssim_truth) = match truth {
                Some((t, _)) => {
                    let (r, s) = compare(&term, t, &mask, w, h);
                    (Some(r), Some(s))
                }
                None => (None, None),
            };
            Ok(AoRow {
                method: setting.method.clone(),
                settings: setting.settings.clone(),
                ms,
                timing,
                rmse_truth,
                ssim_truth,
                rmse_converged,
                ssim_converged,
            })
        })
        .collect()
}

/// Pixels compared: where the G-buffer has depth (and the truth, if any, a hit).
fn foreground(depth: &[f32], truth_depth: Option<&[f32]>) -> Vec<bool> {
    depth
        .iter()
        .enumerate()
        .map(|(i, &d)| d > 0.0 && truth_depth.is_none_or(|td| td.get(i).is_some_and(|&t| t > 0.0)))
        .collect()
}

/// What the RMSE against the truth can be read against, on the pixels compared.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TruthBaseline {
    /// RMSE of the best constant (the truth's standard deviation): what an
    /// image with no occlusion term at all scores after the a·AO + b fit.
    pub constant_rmse: f64,
    /// The truth's own sampling noise, √(mean v(1 − v)/(rays − 1)) over the
    /// pixels (each pixel is a mean of `rays` hit-or-miss rays): no method
    /// can score far below it.
    pub noise_rmse: f64,
    pub pixels: usize,
}

/// The baseline of a truth image (`truth`, `truth_depth`) on `depth`'s foreground.
pub fn truth_baseline(truth: &[f32], truth_depth: &[f32], depth: &[f32], rays: u32) -> TruthBaseline {
    let mask = foreground(depth, Some(truth_depth));
    let values: Vec<f64> = truth.iter().zip(&mask).filter(|(_, &m)| m).map(|(&v, _)| f64::from(v)).collect();
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let variance = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    let per_ray = f64::from(rays.max(2) - 1);
    let noise = values.iter().map(|v| v * (1.0 - v) / per_ray).sum::<f64>() / n;
    TruthBaseline { constant_rmse: variance.sqrt(), noise_rmse: noise.sqrt(), pixels: values.len() }
}

fn source_size(source: Source<'_>) -> (u32, u32) {
    match source {
        Source::Renderer(r) => (r.width(), r.height()),
        Source::Inputs(i) => (i.width, i.height),
    }
}

/// Median ms of `repeats` runs after a warm-up, and where it came from.
pub fn time(
    ctx: &RenderContext,
    pass: &mut ShadingPass,
    source: Source<'_>,
    params: &ShadeParams,
    repeats: u32,
) -> Result<(f64, &'static str), RenderError> {
    source.run(ctx, pass, params)?;
    let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
    let mut gpu = Vec::new();
    let mut wall = Vec::new();
    for _ in 0..repeats.max(1) {
        let start = std::time::Instant::now();
        let ms = source.run(ctx, pass, params)?;
        let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
        wall.push(start.elapsed().as_secs_f64() * 1e3);
        if let Some(ms) = ms {
            gpu.push(ms);
        }
    }
    // CPU adapters (lavapipe, llvmpipe) report timestamps that do not follow
    // the work done; their rows use the wall clock of a submitted-and-waited run.
    let cpu_adapter = ctx.info.device_type == wgpu::DeviceType::Cpu;
    // At least one repeat, so the wall clock has a median.
    Ok(match median(&gpu) {
        Some(ms) if gpu.len() == wall.len() && !cpu_adapter => (ms, "gpu"),
        _ => (median(&wall).unwrap_or_default(), "wall"),
    })
}

/// Least-squares a, b with a·x + b ≈ y over the masked pixels.
pub fn fit(x: &[f32], y: &[f32], mask: &[bool]) -> (f64, f64) {
    let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for ((&a, &b), _) in x.iter().zip(y).zip(mask).filter(|(_, &m)| m) {
        let (a, b) = (f64::from(a), f64::from(b));
        n += 1.0;
        sx += a;
        sy += b;
        sxx += a * a;
        sxy += a * b;
    }
    if n == 0.0 {
        return (0.0, 0.0);
    }
    let var = sxx / n - (sx / n).powi(2);
    if var < 1e-12 {
        return (0.0, sy / n);
    }
    let a = (sxy / n - sx / n * sy / n) / var;
    (a, sy / n - a * sx / n)
}

/// (RMSE, mean SSIM) of `x` against `y` on the masked pixels, after [`fit`].
pub fn compare(x: &[f32], y: &[f32], mask: &[bool], width: u32, height: u32) -> (f64, f64) {
    let (a, b) = fit(x, y, mask);
    let fitted: Vec<f64> = x.iter().map(|&v| a * f64::from(v) + b).collect();
    let (mut sum, mut n) = (0.0, 0usize);
    for i in (0..x.len()).filter(|&i| mask[i]) {
        sum += (fitted[i] - f64::from(y[i])).powi(2);
        n += 1;
    }
    let rmse = (sum / n.max(1) as f64).sqrt();
    (rmse, ssim(&fitted, y, mask, width, height))
}

/// Mean SSIM over 7×7 windows centred on masked pixels, using masked pixels only
/// (dynamic range 1: C1 = 0.01², C2 = 0.03²).
pub fn ssim(x: &[f64], y: &[f32], mask: &[bool], width: u32, height: u32) -> f64 {
    let (c1, c2) = (1e-4, 9e-4);
    let (w, h) = (width as i64, height as i64);
    let (mut total, mut count) = (0.0, 0usize);
    for cy in 0..h {
        for cx in 0..w {
            if !mask[(cy * w + cx) as usize] {
                continue;
            }
            let (mut n, mut mx, mut my, mut mxx, mut myy, mut mxy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            for yy in (cy - 3).max(0)..(cy + 4).min(h) {
                for xx in (cx - 3).max(0)..(cx + 4).min(w) {
                    let i = (yy * w + xx) as usize;
                    if mask[i] {
                        let (a, b) = (x[i], f64::from(y[i]));
                        n += 1.0;
                        mx += a;
                        my += b;
                        mxx += a * a;
                        myy += b * b;
                        mxy += a * b;
                    }
                }
            }
            let (mx, my) = (mx / n, my / n);
            let vx = (mxx / n - mx * mx).max(0.0);
            let vy = (myy / n - my * my).max(0.0);
            let cov = mxy / n - mx * my;
            total += ((2.0 * mx * my + c1) * (2.0 * cov + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2));
            count += 1;
        }
    }
    if count == 0 {
        1.0
    } else {
        total / count as f64
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_string(), |v| format!("{v:.digits$}"))
}

/// The rows as a Markdown table.
pub fn markdown_table(rows: &[AoRow], adapter: &str) -> String {
    let mut s = format!(
        "Adapter: {adapter}\n\n| method | settings | ms | timing | RMSE truth | SSIM truth | RMSE converged | SSIM converged |\n\
         | --- | --- | ---: | --- | ---: | ---: | ---: | ---: |\n"
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {:.3} | {} | {} | {} | {:.4} | {:.4} |\n",
            r.method,
            r.settings,
            r.ms,
            r.timing,
            opt(r.rmse_truth, 4),
            opt(r.ssim_truth, 4),
            r.rmse_converged,
            r.ssim_converged
        );
    }
    s
}

const PALETTE: [[u8; 3]; 8] = [
    [220, 50, 47],
    [230, 140, 30],
    [38, 139, 210],
    [42, 161, 152],
    [133, 153, 0],
    [108, 113, 196],
    [211, 54, 130],
    [90, 90, 90],
];

fn line(img: &mut image::RgbaImage, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: image::Rgba<u8>, thick: i64) {
    let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as i64).max(1);
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let (x, y) = ((x0 + (x1 - x0) * t).round() as i64, (y0 + (y1 - y0) * t).round() as i64);
        for dy in -(thick / 2)..=(thick - 1) / 2 {
            for dx in -(thick / 2)..=(thick - 1) / 2 {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

fn put(img: &mut image::RgbaImage, x: i64, y: i64, c: image::Rgba<u8>) {
    if x >= 0 && y >= 0 && x < i64::from(img.width()) && y < i64::from(img.height()) {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// Error (`error(row)`, e.g. RMSE vs truth) against ms, one curve per method,
/// with dashed horizontal `references` (label, error), e.g. what a constant
/// image scores and the truth's noise floor.
pub fn plot(
    rows: &[AoRow],
    title: &str,
    error: impl Fn(&AoRow) -> Option<f64>,
    references: &[(&str, f64)],
) -> image::RgbaImage {
    let (w, h) = (900u32, 560u32);
    let (left, right, top, bottom) = (80.0, 200.0, 40.0, 60.0);
    let mut img = image::RgbaImage::from_pixel(w, h, image::Rgba([255, 255, 255, 255]));
    let black = image::Rgba([0, 0, 0, 255]);
    let grey = image::Rgba([220, 220, 220, 255]);
    let points: Vec<(&AoRow, f64)> = rows.iter().filter_map(|r| error(r).map(|e| (r, e))).collect();
    let max_ms = points.iter().map(|(r, _)| r.ms).fold(0.0, f64::max).max(1e-6) * 1.05;
    let max_err = points.iter().map(|p| p.1).chain(references.iter().map(|r| r.1)).fold(0.0, f64::max).max(1e-6) * 1.05;
    let (pw, ph) = (f64::from(w) - left - right, f64::from(h) - top - bottom);
    let to_px = |ms: f64, e: f64| (left + ms / max_ms * pw, top + ph - e / max_err * ph);
    for k in 0..=5 {
        let t = f64::from(k) / 5.0;
        let (x, _) = to_px(t * max_ms, 0.0);
        let (_, y) = to_px(0.0, t * max_err);
        line(&mut img, (x, top), (x, top + ph), grey, 1);
        line(&mut img, (left, y), (left + pw, y), grey, 1);
        let label = format!("{:.2}", t * max_ms);
        font::draw_text(
            &mut img,
            x as i64 - i64::from(font::text_width(&label, 2)) / 2,
            (top + ph + 8.0) as i64,
            &label,
            2,
            black,
        );
        let label = format!("{:.3}", t * max_err);
        font::draw_text(
            &mut img,
            (left - 8.0) as i64 - i64::from(font::text_width(&label, 2)),
            y as i64 - 5,
            &label,
            2,
            black,
        );
    }
    line(&mut img, (left, top), (left, top + ph), black, 2);
    line(&mut img, (left, top + ph), (left + pw, top + ph), black, 2);
    font::draw_text(&mut img, left as i64, 10, title, 3, black);
    let xlabel = "MS A FRAME";
    font::draw_text(
        &mut img,
        (left + pw / 2.0) as i64 - i64::from(font::text_width(xlabel, 2)) / 2,
        i64::from(h) - 24,
        xlabel,
        2,
        black,
    );
    for &(label, e) in references.iter().filter(|r| r.1.is_finite()) {
        let (x0, y) = to_px(0.0, e);
        let mut x = x0;
        while x < left + pw {
            line(&mut img, (x, y), ((x + 8.0).min(left + pw), y), image::Rgba([120, 120, 120, 255]), 1);
            x += 14.0;
        }
        let tx = (left + pw) as i64 - 8 - i64::from(font::text_width(label, 2));
        font::draw_text(&mut img, tx, y as i64 - 14, label, 2, image::Rgba([90, 90, 90, 255]));
    }
    let mut methods: Vec<&str> = Vec::new();
    for (r, _) in &points {
        if !methods.contains(&r.method.as_str()) {
            methods.push(&r.method);
        }
    }
    for (m, method) in methods.iter().enumerate() {
        let [r, g, b] = PALETTE[m % PALETTE.len()];
        let c = image::Rgba([r, g, b, 255]);
        let mut series: Vec<(f64, f64)> =
            points.iter().filter(|(r, _)| r.method == *method).map(|(r, e)| (r.ms, *e)).collect();
        series.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut front: Vec<(f64, f64)> = Vec::new();
        for &(ms, e) in &series {
            if front.last().is_none_or(|&(_, best)| e < best) {
                front.push((ms, e));
            }
        }
        for pair in front.windows(2) {
            line(&mut img, to_px(pair[0].0, pair[0].1), to_px(pair[1].0, pair[1].1), c, 2);
        }
        for &(ms, e) in &series {
            let (x, y) = to_px(ms, e);
            for dy in -3..=3 {
                for dx in -3..=3 {
                    put(&mut img, x as i64 + dx, y as i64 + dy, c);
                }
            }
        }
        let ly = top as i64 + 10 + m as i64 * 22;
        let lx = (left + pw + 16.0) as i64;
        for dy in -3..=3 {
            for dx in 0..16 {
                put(&mut img, lx + dx, ly + 5 + dy, c);
            }
        }
        font::draw_text(&mut img, lx + 22, ly, method, 2, black);
    }
    img
}

/// The same view with every shading, in the demo's order (none, phong, ssao, edl, pointao).
pub fn shade_all(
    ctx: &RenderContext,
    pass: &mut ShadingPass,
    source: Source<'_>,
    fov_y: f32,
) -> Result<Vec<(String, image::RgbaImage)>, RenderError> {
    [Shading::None, Shading::Phong, Shading::Ssao, Shading::Edl, Shading::PointAo]
        .into_iter()
        .map(|s| {
            source.run(ctx, pass, &ShadeParams::new(s, fov_y))?;
            Ok((s.name().to_string(), pass.read_shaded(ctx)?))
        })
        .collect()
}

/// The truth beside each setting's term after its a·AO + b fit to the truth,
/// all as grey visibility (white = open) on the same scale, so that what the
/// RMSE column measures can be seen. Pixels outside the compared foreground
/// are black.
pub fn fitted_terms_sheet(
    ctx: &RenderContext,
    pass: &mut ShadingPass,
    source: Source<'_>,
    depth: &[f32],
    truth: (&[f32], &[f32]),
    settings: &[&AoSetting],
) -> Result<image::RgbaImage, RenderError> {
    let mask = foreground(depth, Some(truth.1));
    let (w, h) = source_size(source);
    let grey = |term: &[f32]| {
        let masked: Vec<f32> = term.iter().zip(&mask).map(|(&t, &m)| if m { t } else { 1.0 }).collect();
        image::DynamicImage::ImageLuma8(super::term_to_grey(&masked, w, h, 1.0)).to_rgba8()
    };
    let mut panels = vec![("ray-traced truth".to_string(), grey(truth.0))];
    for setting in settings {
        source.run(ctx, pass, &setting.params)?;
        let term = pass.read_ao(ctx)?;
        let (a, b) = fit(&term, truth.0, &mask);
        let fitted: Vec<f32> = term.iter().map(|&t| (a * f64::from(t) + b) as f32).collect();
        panels.push((format!("{} {}", setting.method, setting.settings), grey(&fitted)));
    }
    Ok(contact_sheet(&panels))
}

/// Panels side by side, each under a label, on a dark background.
pub fn contact_sheet(panels: &[(String, image::RgbaImage)]) -> image::RgbaImage {
    let gap = 6u32;
    let scale = (panels.iter().map(|p| p.1.height()).max().unwrap_or(0) / 120).clamp(2, 6);
    let band = 5 * scale + 2 * gap;
    let width = panels.iter().map(|p| p.1.width() + gap).sum::<u32>() + gap;
    let height = panels.iter().map(|p| p.1.height()).max().unwrap_or(0) + band + gap;
    let mut sheet = image::RgbaImage::from_pixel(width.max(1), height.max(1), image::Rgba([32, 32, 32, 255]));
    let mut x = gap;
    for (label, img) in panels {
        let tx = i64::from(x) + (i64::from(img.width()) - i64::from(font::text_width(label, scale))) / 2;
        font::draw_text(&mut sheet, tx, i64::from(gap), label, scale, image::Rgba([240, 240, 240, 255]));
        image::imageops::overlay(&mut sheet, img, i64::from(x), i64::from(band));
        x += img.width() + gap;
    }
    sheet
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_removes_scale_and_offset_and_ssim_of_equal_images_is_one() {
        let y: Vec<f32> = (0..64).map(|i| (i as f32 * 0.37).sin() * 0.4 + 0.5).collect();
        let x: Vec<f32> = y.iter().map(|v| 3.0 * v - 1.0).collect();
        let mask = vec![true; 64];
        let (a, b) = fit(&x, &y, &mask);
        assert!((a - 1.0 / 3.0).abs() < 1e-5 && (b - 1.0 / 3.0).abs() < 1e-5, "{a} {b}");
        let (rmse, ssim) = compare(&x, &y, &mask, 8, 8);
        assert!(rmse < 1e-5 && (ssim - 1.0).abs() < 1e-6, "{rmse} {ssim}");
        // A constant term fits to the mean: its RMSE is the truth's deviation.
        let (rmse, _) = compare(&[0.5; 64], &y, &mask, 8, 8);
        assert!(rmse > 0.1);
    }

    #[test]
    fn the_plot_and_the_table_have_a_curve_and_a_row_per_setting() {
        let row = |method: &str, ms, e| AoRow {
            method: method.into(),
            settings: format!("{ms}"),
            ms,
            timing: "wall",
            rmse_truth: Some(e),
            ssim_truth: Some(0.5),
            rmse_converged: e,
            ssim_converged: 0.5,
        };
        let rows = [row("pointao", 1.0, 0.2), row("pointao", 2.0, 0.1), row("ssao", 1.5, 0.15)];
        let table = markdown_table(&rows, "test adapter");
        assert_eq!(table.lines().filter(|l| l.starts_with("| pointao") || l.starts_with("| ssao")).count(), 3);
        let img = plot(&rows, "TEST", |r| r.rmse_truth, &[("CONSTANT", 0.3)]);
        assert_eq!(img.dimensions(), (900, 560));
        let red = img.pixels().filter(|p| p.0 == [220, 50, 47, 255]).count();
        assert!(red > 50, "the first curve is drawn ({red} px)");
    }
}
