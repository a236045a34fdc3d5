//! The egui overlay: a HUD of what the stream and the GPU are doing, and a
//! side panel for the settings.
//!
//! Both only read the frame's [`FrameStats`] and edit a [`Settings`]; they
//! hold no state of their own beyond the smoothed frame rate. The panel
//! switches the shading live and shows PointAO's S_r and S_h, so their cost
//! appears in the HUD's frame and shading times.

use super::settings::{color_name, splat_name, Settings, COLOR_MODES, POINT_BUDGET_RANGE, POINT_SIZE_RANGE};
use crate::render::SplatMode;
use crate::shading::Shading;
use crate::stream::FrameStats;
use crate::stream::{ColorMode, Legend, Ramp};
use std::time::Instant;

/// Frames further apart than this (an idle viewer) do not count towards the rate.
const MAX_FRAME_GAP_S: f64 = 2.0;
/// Weight of the newest frame in the exponential average.
const SMOOTHING: f64 = 0.1;

/// Frame rate from the intervals between presented frames, exponentially smoothed.
#[derive(Debug, Clone, Default)]
pub struct FpsCounter {
    last: Option<Instant>,
    interval_s: Option<f64>,
}

impl FpsCounter {
    /// A frame was drawn at `now`.
    pub fn tick(&mut self, now: Instant) {
        if let Some(last) = self.last {
            let dt = now.duration_since(last).as_secs_f64();
            if dt > 0.0 && dt < MAX_FRAME_GAP_S {
                self.interval_s = Some(match self.interval_s {
                    Some(s) => s + SMOOTHING * (dt - s),
                    None => dt,
                });
            }
        }
        self.last = Some(now);
    }

    /// Smoothed frames per second; `None` before two frames close together.
    pub fn fps(&self) -> Option<f64> {
        self.interval_s.map(|s| 1.0 / s)
    }
}

/// What the HUD reports besides the frame's statistics.
pub struct HudInfo<'a> {
    pub stats: &'a FrameStats,
    pub fps: Option<f64>,
    /// Bytes of resident nodes and the budget ([`crate::stream::Session::gpu_memory`]).
    pub gpu_memory: (u64, u64),
    /// Bytes of the compute splat path's per-pixel buffers ([`crate::render::Renderer::compute_bytes`]).
    pub compute_bytes: u64,
    /// "name (backend, type)" of the adapter.
    pub adapter: &'a str,
    /// The colour mode in effect (a mode whose attribute is missing falls back).
    pub color_in_effect: ColorMode,
    /// The legend of the colours in effect ([`crate::stream::Session::legend`]).
    pub legend: Option<Legend>,
    /// Scripted run: (frame, of frames).
    pub scripted: Option<(usize, usize)>,
    /// GPU ms of the shading pass in the last frame, when measured.
    pub shade_ms: Option<f64>,
}

/// Draws the HUD and the panel for one frame; edits `settings`.
pub fn show(ui: &mut egui::Ui, settings: &mut Settings, info: &HudInfo<'_>) {
    if settings.show_panel {
        egui::Panel::right("pointao-settings").resizable(false).default_size(230.0).show(ui, |ui| {
            panel(ui, settings, info);
        });
    }
    if settings.show_hud {
        egui::Area::new(egui::Id::unique("pointao-hud"))
            .anchor(egui::Align2::LEFT_TOP, [6.0, 6.0])
            .interactable(false)
            .show(ui.ctx(), |ui| {
                egui::Frame::popup(ui.style())
                    .fill(egui::Color32::from_black_alpha(170))
                    .inner_margin(6.0)
                    .show(ui, |ui| hud(ui, info));
            });
    }
}

fn hud(ui: &mut egui::Ui, info: &HudInfo<'_>) {
    let s = info.stats;
    let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
    egui::Grid::new("pointao-hud-grid").num_columns(2).spacing([10.0, 0.0]).show(ui, |ui| {
        let mut row = |name: &str, value: String| {
            ui.small(name);
            ui.label(egui::RichText::new(value).small().monospace());
            ui.end_row();
        };
        row("fps", info.fps.map_or("–".into(), |f| format!("{f:.1}")));
        let gpu = s.gpu_ms.map_or(String::new(), |g| format!(" (GPU {g:.2})"));
        row("frame", format!("{:.1} ms{gpu}", s.frame_ms));
        if let (Some(splat), Some(fill)) = (s.splat_gpu_ms, s.fill_gpu_ms) {
            row("GPU passes", format!("splats {splat:.2}, fill {fill:.2} ms"));
        }
        if let Some(ms) = info.shade_ms {
            row("shading", format!("{ms:.2} ms GPU"));
        }
        row("points", format!("{} of {} selected", count(s.points_drawn), count(s.points_selected)));
        row("nodes", format!("{} drawn, {} resident", s.nodes_drawn, s.nodes_resident));
        let state = if s.complete { "complete" } else { "streaming" };
        row("loads", format!("{} in flight ({state})", s.loads_in_flight));
        row("GPU memory", format!("{:.0} / {:.0} MiB", mib(info.gpu_memory.0), mib(info.gpu_memory.1)));
        let h = &s.hierarchy;
        row(
            "hierarchy",
            format!(
                "{:.1} of {:.1} MiB, {} of {} pages",
                mib(h.hierarchy_bytes_loaded),
                mib(h.hierarchy_bytes),
                h.hierarchy_pages_loaded,
                h.hierarchy_pages
            ),
        );
        if let Some(r) = &s.remote {
            let (fetched, cached) = (mib(r.remote_bytes_fetched), mib(r.remote_bytes_cached));
            let (n, retries, failed) = (r.remote_requests, r.remote_retries, r.remote_failures);
            row(
                "network",
                format!(
                    "{fetched:.1} MiB fetched, {cached:.1} cached, {n} requests, {retries} retries, {failed} failed"
                ),
            );
        }
        if info.compute_bytes > 0 {
            row("compute buffers", format!("{:.0} MiB", mib(info.compute_bytes)));
        }
        row("adapter", info.adapter.to_string());
        if let Some((i, n)) = info.scripted {
            row("scripted", format!("frame {i} of {n}"));
        }
    });
}

fn panel(ui: &mut egui::Ui, settings: &mut Settings, info: &HudInfo<'_>) {
    ui.heading("View");
    ui.add_space(4.0);

    ui.label("Point budget");
    ui.add(
        egui::Slider::new(&mut settings.point_budget, POINT_BUDGET_RANGE.0..=POINT_BUDGET_RANGE.1)
            .logarithmic(true)
            .custom_formatter(|v, _| count(v as u64)),
    );
    ui.add_space(6.0);

    ui.label("Colour");
    egui::ComboBox::from_id_salt("pointao-color").selected_text(color_name(settings.color)).show_ui(ui, |ui| {
        for mode in COLOR_MODES {
            ui.selectable_value(&mut settings.color, mode, color_name(mode));
        }
    });
    if info.color_in_effect != settings.color {
        ui.small(format!("not stored: showing {}", color_name(info.color_in_effect)));
    }
    if info.color_in_effect.is_scalar() {
        let now = settings.ramp.unwrap_or(info.color_in_effect.default_ramp());
        egui::ComboBox::from_id_salt("pointao-ramp").selected_text(now.name()).show_ui(ui, |ui| {
            for r in Ramp::ALL {
                if ui.selectable_label(now == r, r.name()).clicked() {
                    settings.ramp = Some(r);
                }
            }
        });
    }
    if let Some(legend) = &info.legend {
        legend_ui(ui, legend);
    }
    ui.add_space(6.0);

    ui.label("Splats");
    for mode in [SplatMode::Quad, SplatMode::Compute] {
        ui.radio_value(&mut settings.splat, mode, splat_name(mode));
    }
    ui.add_enabled(
        settings.splat == SplatMode::Compute,
        egui::Checkbox::new(&mut settings.blend, "blend the nearest surface's colours"),
    );
    ui.add_space(6.0);

    ui.label("Shading");
    egui::ComboBox::from_id_salt("pointao-shading").selected_text(settings.shade.shading.name()).show_ui(ui, |ui| {
        for s in Shading::ALL {
            ui.selectable_value(&mut settings.shade.shading, s, s.name());
        }
    });
    if settings.shade.shading == Shading::PointAo {
        let ao = &mut settings.shade.ao;
        ui.add(egui::Slider::new(&mut ao.hemispheres, 1..=8).text("S_r"));
        ui.add(egui::Slider::new(&mut ao.samples, 1..=256).logarithmic(true).text("S_h"));
        ui.add(egui::Slider::new(&mut ao.r0, 0.0..=4.0).text("r0"));
        ui.add(egui::Slider::new(&mut ao.strength, 0.0..=4.0).text("strength"));
        ui.checkbox(&mut ao.blur, "edge-aware blur");
    }
    ui.add_space(6.0);

    ui.label("Point size (× node spacing)");
    ui.add(egui::Slider::new(&mut settings.point_size, POINT_SIZE_RANGE.0..=POINT_SIZE_RANGE.1).logarithmic(true));
    ui.add_space(10.0);

    egui::CollapsingHeader::new("Keys").default_open(false).show(ui, |ui| {
        for line in [
            "W A S D  move",
            "Q / E  down / up",
            "mouse button held  look",
            "wheel  speed, Shift  ×4",
            "1–8 / C  colour mode, R  ramp",
            "P  splat path, B  blend (compute)",
            "+ / -  point size",
            "[ / ]  point budget",
            "F1  panel, H  HUD",
            "Esc  quit",
        ] {
            ui.small(line);
        }
    });
}

/// The legend in the panel: the ramp as a bar with its range, or a row per class.
fn legend_ui(ui: &mut egui::Ui, legend: &Legend) {
    let colour = |c: u32| egui::Color32::from_rgb(c as u8, (c >> 8) as u8, (c >> 16) as u8);
    match legend {
        Legend::Ramp { title, unit, ramp, range, sqrt } => {
            let (rect, _) =
                ui.allocate_exact_size(egui::vec2(ui.available_width().min(200.0), 14.0), egui::Sense::hover());
            // Thin vertical strips: egui fills rectangles, not gradients.
            const STRIPS: usize = 100;
            let w = rect.width() / STRIPS as f32;
            for i in 0..STRIPS {
                let t = (i as f32 + 0.5) / STRIPS as f32;
                let x = rect.left() + i as f32 * w;
                let strip = egui::Rect::from_min_max(egui::pos2(x, rect.top()), egui::pos2(x + w + 0.5, rect.bottom()));
                ui.painter().rect_filled(strip, 0.0, colour(ramp.rgba(t)));
            }
            let stretch = if *sqrt { ", √ stretch" } else { "" };
            let unit = if unit.is_empty() { String::new() } else { format!(" {unit}") };
            ui.small(format!(
                "{title}: {} – {}{unit}{stretch}",
                Legend::label(range, range.lo),
                Legend::label(range, range.hi)
            ));
        }
        Legend::Classes { rows, counted } => {
            egui::Grid::new("pointao-legend-classes").num_columns(3).spacing([6.0, 2.0]).show(ui, |ui| {
                for row in rows {
                    let (rect, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
                    ui.painter().rect_filled(rect, 2.0, colour(row.color));
                    ui.small(format!("{} {}", row.class, row.name));
                    ui.small(count(row.count));
                    ui.end_row();
                }
            });
            ui.small(format!("counts: {counted}"));
        }
    }
}

/// 1234 → "1234", 12_345 → "12.3 k", 5_000_000 → "5.00 M".
fn count(n: u64) -> String {
    match n {
        0..10_000 => n.to_string(),
        10_000..1_000_000 => format!("{:.1} k", n as f64 / 1e3),
        _ => format!("{:.2} M", n as f64 / 1e6),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn fps_is_smoothed_and_ignores_idle_gaps() {
        let mut f = FpsCounter::default();
        let t0 = Instant::now();
        f.tick(t0);
        assert_eq!(f.fps(), None);
        f.tick(t0 + Duration::from_millis(20));
        assert!((f.fps().unwrap() - 50.0).abs() < 1e-6);
        f.tick(t0 + Duration::from_secs(10)); // idle: not a 0.1 fps frame
        assert!((f.fps().unwrap() - 50.0).abs() < 1e-6);
        f.tick(t0 + Duration::from_millis(10_040));
        let fps = f.fps().unwrap();
        assert!(fps < 50.0 && fps > 40.0, "{fps}");
    }

    #[test]
    fn counts_read_well() {
        assert_eq!(count(1234), "1234");
        assert_eq!(count(12_345), "12.3 k");
        assert_eq!(count(5_000_000), "5.00 M");
    }

    #[test]
    fn the_overlay_lays_out_without_a_window() {
        let ctx = egui::Context::default();
        let mut settings = Settings::new(&Default::default(), SplatMode::Quad, 1.0);
        let stats = FrameStats { points_drawn: 12_345, ..Default::default() };
        let info = HudInfo {
            stats: &stats,
            fps: Some(60.0),
            gpu_memory: (1 << 20, 1 << 30),
            compute_bytes: 0,
            adapter: "test",
            color_in_effect: ColorMode::Elevation,
            legend: Some(Legend::Ramp {
                title: "Elevation",
                unit: "m",
                ramp: Ramp::Classic,
                range: crate::stream::ColorRange::new(0.0, 10.0).unwrap(),
                sqrt: false,
            }),
            scripted: None,
            shade_ms: Some(1.5),
        };
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(800.0, 600.0))),
            ..Default::default()
        };
        let out = ctx.run_ui(input, |ui| show(ui, &mut settings, &info));
        assert!(!out.shapes.is_empty());
    }
}
