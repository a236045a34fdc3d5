//! The bench figures as a user gets them: PNGs of the size asked for, with
//! their curves or bars, and text drawn with the built-in font.

use crate::common;
use common::*;
use pointao::bench::ao::{self, AoRow, ErrorPlot};
use pointao::bench::sheet::contact_sheet;
use std::path::Path;

/// Pixels in the rows `ys` and columns `xs` that are dark (text or axes ink).
fn dark(img: &image::RgbaImage, xs: std::ops::Range<u32>, ys: std::ops::Range<u32>) -> usize {
    ys.flat_map(|y| xs.clone().map(move |x| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0[..3].iter().all(|&c| c < 110))
        .count()
}

fn of_colour(img: &image::RgbaImage, rgb: [u8; 3]) -> usize {
    img.pixels().filter(|p| p.0[..3] == rgb).count()
}

fn reopen(path: &Path) -> image::RgbaImage {
    image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgba8()
}

fn row(method: &str, ms: f64, rmse: f64) -> AoRow {
    AoRow {
        method: method.into(),
        settings: format!("{ms} ms"),
        ms,
        timing: "gpu",
        rmse_truth: Some(rmse),
        ssim_truth: Some(0.5),
        rmse_converged: rmse / 2.0,
        ssim_converged: 0.8,
    }
}

#[test]
fn the_ao_plot_is_a_png_of_the_requested_size_with_curves_and_text() {
    let rows = [
        row("pointao", 0.4, 0.15),
        row("pointao", 1.1, 0.11),
        row("pointao", 3.0, 0.12),
        row("pointao", 6.5, 0.09),
        row("ssao", 0.8, 0.17),
        row("ssao", 2.4, 0.14),
        row("edl", 0.3, 0.19),
    ];
    let spec = ErrorPlot {
        title: "Error against the ray-traced AO",
        error_label: "RMSE after the fit",
        references: &[("a constant", 0.2), ("noise floor", 0.02)],
        size: (640, 400),
    };
    let dir = tmp();
    let path = dir.path().join("ao.png");
    ao::plot(&rows, &spec, |r| r.rmse_truth).unwrap().save(&path).unwrap();
    let img = reopen(&path);
    assert_eq!(img.dimensions(), (640, 400));
    // Each method's curve in its own colour: pointao blue, SSAO orange, EDL green.
    for (method, rgb) in [("pointao", [31, 119, 180]), ("ssao", [255, 127, 14]), ("edl", [44, 160, 44])] {
        assert!(of_colour(&img, rgb) > 40, "{method}: {} px", of_colour(&img, rgb));
    }
    // Text where text belongs: the title band, under the x axis, left of the y axis.
    assert!(dark(&img, 100..540, 0..30) > 150, "title: {}", dark(&img, 100..540, 0..30));
    assert!(dark(&img, 60..480, 370..400) > 150, "x axis title: {}", dark(&img, 60..480, 370..400));
    assert!(dark(&img, 0..24, 80..320) > 80, "y axis title: {}", dark(&img, 0..24, 80..320));
    // A size too small for the labels is refused, not drawn badly.
    let small = ErrorPlot { size: (200, 120), ..spec };
    assert!(matches!(ao::plot(&rows, &small, |r| r.rmse_truth), Err(pointao::bench::plot::PlotError::TooSmall { .. })));
}

#[test]
fn the_contact_sheet_draws_each_label_over_its_panel() {
    let grey = |v: u8| image::RgbaImage::from_pixel(150, 80, image::Rgba([v, v, v, 255]));
    let panels =
        vec![("phong".to_string(), grey(60)), (String::new(), grey(90)), ("pointao S_r=3".to_string(), grey(120))];
    let sheet = contact_sheet(&panels).unwrap();
    // Labels 10 px (80 / 12, at least 10) in a band of 10 + 2 × 6.
    let band = 22;
    assert_eq!(sheet.dimensions(), (3 * (150 + 6) + 6, 80 + band + 6));
    for (k, (label, panel)) in panels.iter().enumerate() {
        let x0 = 6 + k as u32 * 156;
        // The panel itself, pixel for pixel, under the band.
        assert_eq!(sheet.get_pixel(x0 + 75, band + 40), panel.get_pixel(75, 40));
        let light: Vec<u32> = (x0..x0 + 150)
            .flat_map(|x| (0..band).map(move |y| (x, y)))
            .filter(|&(x, y)| sheet.get_pixel(x, y).0[0] > 150)
            .map(|(x, _)| x)
            .collect();
        if label.is_empty() {
            assert!(light.is_empty(), "no label, no text: {} px", light.len());
            continue;
        }
        assert!(light.len() > 4 * label.len(), "{label:?}: {} px", light.len());
        // Centred over its panel.
        let centre = light.iter().map(|&x| f64::from(x)).sum::<f64>() / light.len() as f64;
        assert!((centre - f64::from(x0 + 75)).abs() < 8.0, "{label:?} centred at {centre}, panel at {}", x0 + 75);
    }
}

#[test]
fn bench_analytic_draws_its_plot_and_keeps_its_json() {
    let dir = tmp();
    let png = dir.path().join("analytic.png");
    let o = pointao(
        &[
            "bench",
            "analytic",
            "--scene",
            "box",
            "--size",
            "48x32",
            "--rays",
            "8",
            "--plot-size",
            "600x360",
            "--json",
            "--plot",
        ],
        &[&png],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["scene"], "box", "one scene: the same object as before");
    assert_eq!(v["methods"].as_array().unwrap().len(), 5);
    let img = reopen(&png);
    assert_eq!(img.dimensions(), (600, 360));
    // Bars in the methods' colours, the dashed target line, and the title's text.
    for (method, rgb) in [("ssao", [255, 127, 14]), ("pointao", [31, 119, 180]), ("target", [200, 30, 30])] {
        assert!(of_colour(&img, rgb) > 40, "{method}: {} px", of_colour(&img, rgb));
    }
    assert!(dark(&img, 60..540, 0..30) > 150, "title: {}", dark(&img, 60..540, 0..30));

    // Several scenes: one panel each, a JSON array of the reports, a truth image each.
    let truth = dir.path().join("truth.png");
    let o = pointao(
        &["bench", "analytic", "--scene", "box,trench", "--size", "32x24", "--rays", "4", "--json", "--plot"],
        &[&png, Path::new("--truth-png"), &truth],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let scenes: Vec<&str> = v.as_array().unwrap().iter().map(|r| r["scene"].as_str().unwrap()).collect();
    assert_eq!(scenes, ["box", "trench"]);
    assert_eq!(reopen(&png).dimensions(), (900, 520), "the default size for two scenes");
    for scene in ["box", "trench"] {
        assert_eq!(reopen(&dir.path().join(format!("truth_{scene}.png"))).dimensions(), (32, 24));
    }
}

#[test]
fn a_plot_size_too_small_for_its_labels_is_refused_before_any_work() {
    let dir = tmp();
    let png = dir.path().join("small.png");
    let o = pointao(&["bench", "analytic", "--plot-size", "200x100", "--plot"], &[&png]);
    let line = one_line_failure(&o);
    assert!(line.contains("200x100") && line.contains("420x280"), "{line}");
    assert!(!png.exists());
}
