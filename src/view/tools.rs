//! The viewer's survey tools: pick, measure, filter by class, clip to a
//! box, preset views, and "copy view".
//!
//! Every coordinate here is the f64 of a dataset point ([`crate::stream::pick`]
//! returns the point itself, not a depth-buffer position), and every
//! measurement is computed from those in f64; the GPU only draws. The class
//! toggles and the clip box become the frame's [`PointFilter`], which both
//! splat paths apply while they splat ([`crate::render::filter`]): toggling
//! uploads nothing, as the session loads each point's class with it.

use crate::camera::Camera;
use crate::dataset::{ClassSet, ClipBox, Dataset, PointFilter};
use crate::stream::colour::class_name;
use crate::stream::Picked;
use crate::survey::geojson::{Bookmark, SurveyFile};
use crate::survey::measure::{Kind, LinearUnit, Measurement};
use crate::survey::profile::{ProfilePoint, Strip};
use glam::DVec3;

/// What a click does: show the point, or add it to a measurement of a kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ToolMode {
    /// Shows the clicked point's attributes.
    Pick,
    /// Adds the clicked point to a measurement ([`Kind`]: point, distance
    /// polyline, height difference, area polygon, angle, box volume).
    Measure(Kind),
    /// Two clicks set a profile's line: its strip is drawn in the view and
    /// its full-resolution points in the Profile window.
    Profile,
}

/// A profile cut in the viewer: its line's two picked points, and the strip's points.
pub struct ViewProfile {
    pub ends: [DVec3; 2],
    pub width: f64,
    pub points: Vec<ProfilePoint>,
}

/// A measurement being placed or placed: its kind and the dataset points clicked (f64).
#[derive(Debug, Clone, PartialEq)]
pub struct Measure {
    pub kind: Kind,
    pub points: Vec<DVec3>,
}

impl Measure {
    /// Whether it takes no more points.
    pub fn is_complete(&self) -> bool {
        self.points.len() >= self.kind.vertices().1
    }

    /// The measurement, once it has the points its kind needs.
    pub fn measurement(&self, name: String) -> Option<Measurement> {
        Measurement::new(self.kind, name, self.points.iter().map(|p| p.to_array()).collect()).ok()
    }

    /// The label of the whole measurement, in the dataset's unit.
    pub fn summary(&self, unit: &LinearUnit) -> String {
        match self.measurement(String::new()) {
            Some(m) => m.label(&m.values(), unit),
            None => format!("{}: {} point(s)", self.kind.name(), self.points.len()),
        }
    }
}

/// The tools' state.
pub struct Tools {
    pub mode: ToolMode,
    pub picked: Option<Picked>,
    pub measures: Vec<Measure>,
    /// Classes seen in the coarsest nodes, each with whether it is shown.
    pub classes: Vec<(u8, bool)>,
    pub clip_on: bool,
    pub clip_outside: bool,
    pub clip: ClipBox,
    /// The filter given on the command line (its returns rule stays).
    base: PointFilter,
    /// "Copy view" text, shown once copied.
    pub copied: Option<String>,
    /// The dataset's linear unit, for labels.
    pub unit: LinearUnit,
    /// The dataset's CRS as the GeoJSON names it.
    crs: Option<String>,
    /// Saved views.
    pub bookmarks: Vec<Bookmark>,
    /// The last two picked points (the older first): a clip box can span them.
    pub recent: [Option<DVec3>; 2],
    /// The last measurement takes no more points (its polyline or polygon is closed by "New").
    finished: bool,
    /// The profile tool's first end, its strip's width, and the last profile cut.
    profile_start: Option<DVec3>,
    pub profile_width: f64,
    pub profile: Option<ViewProfile>,
    /// The dataset read whole (the viewer's is paged), opened the first time a profile is cut.
    dataset_path: std::path::PathBuf,
    full: Option<std::sync::Arc<Dataset>>,
    /// Where "Save" writes the measurements and bookmarks (GeoJSON), and what became of the last save.
    pub file: Option<std::path::PathBuf>,
    pub saved: Option<String>,
}

impl Tools {
    /// The tools for `ds`, starting from the command line's `filter`.
    pub fn new(ds: &Dataset, filter: PointFilter) -> Tools {
        let seen = classes_in_root(ds);
        let classes = seen.iter().map(|&c| (c, filter.classes.is_none_or(|s| s.contains(c)))).collect();
        let (min, max) = match (filter.clip, ds.metadata.bounds) {
            (Some(b), _) => (b.min, b.max),
            (None, Some(b)) => (b.min, b.max),
            (None, None) => ([0.0; 3], [1.0; 3]),
        };
        Tools {
            mode: ToolMode::Pick,
            picked: None,
            measures: Vec::new(),
            classes,
            clip_on: filter.clip.is_some(),
            clip_outside: filter.clip.is_some_and(|b| b.outside),
            clip: ClipBox { min, max, outside: false },
            base: filter,
            copied: None,
            unit: LinearUnit::of(ds.metadata.crs.as_ref()),
            crs: crate::survey::geojson::crs_name(ds.metadata.crs.as_ref()),
            bookmarks: Vec::new(),
            finished: false,
            recent: [None; 2],
            profile_start: None,
            profile_width: ds.metadata.bounds.map_or(1.0, |b| {
                ((DVec3::from(b.max) - DVec3::from(b.min)).length() / 200.0).max(ds.metadata.grid.scale[0])
            }),
            profile: None,
            dataset_path: ds.path.clone(),
            full: None,
            file: None,
            saved: None,
        }
    }

    /// Takes the measurements and bookmarks of a survey file.
    pub fn load(&mut self, file: &SurveyFile) {
        for m in &file.measurements {
            self.measures.push(Measure { kind: m.kind, points: m.vertices.iter().map(|v| DVec3::from(*v)).collect() });
        }
        self.bookmarks.extend(file.bookmarks.iter().cloned());
    }

    /// The measurements with the points their kinds need, and the bookmarks, as a survey file.
    pub fn survey_file(&self) -> SurveyFile {
        let measurements = self
            .measures
            .iter()
            .enumerate()
            .filter_map(|(i, m)| m.measurement(format!("{} {}", m.kind.name(), i + 1)))
            .collect();
        SurveyFile { measurements, bookmarks: self.bookmarks.clone(), crs: self.crs.clone() }
    }

    /// Writes [`Tools::survey_file`] to `file` (replacing it: the viewer was given it to save to).
    pub fn save(&mut self) -> Result<(), crate::survey::geojson::GeoJsonError> {
        let Some(path) = self.file.clone() else { return Ok(()) };
        let replace = crate::staging::Replace { force: true, clean_stale: None };
        let result = crate::survey::geojson::save(&path, &self.survey_file(), replace);
        self.saved = Some(match &result {
            Ok(()) => format!("saved {}", path.display()),
            Err(e) => e.to_string(),
        });
        result
    }

    /// The filter the toggles and the box make.
    pub fn filter(&self) -> PointFilter {
        let all_on = self.classes.iter().all(|(_, on)| *on);
        let classes = match (all_on, self.base.classes) {
            (true, None) => None,
            _ => Some(ClassSet::of(self.classes.iter().filter(|(_, on)| *on).map(|(c, _)| *c))),
        };
        let clip = self.clip_on.then_some(ClipBox { outside: self.clip_outside, ..self.clip });
        PointFilter { clip, classes, returns: self.base.returns }
    }

    /// A click picked `picked` (or nothing).
    pub fn clicked(&mut self, picked: Option<Picked>) {
        let Some(p) = picked else { return };
        let at = DVec3::new(p.point.x, p.point.y, p.point.z);
        self.picked = Some(p);
        self.recent = [self.recent[1], Some(at)];
        if self.mode == ToolMode::Profile {
            match self.profile_start.take() {
                None => self.profile_start = Some(at),
                Some(start) => self.cut_profile([start, at]),
            }
            return;
        }
        let ToolMode::Measure(kind) = self.mode else { return };
        match self.measures.last_mut() {
            Some(m) if m.kind == kind && !m.is_complete() && !self.finished => m.points.push(at),
            _ => self.measures.push(Measure { kind, points: vec![at] }),
        }
        self.finished = false;
    }

    /// Cuts the profile between `ends` (their xy), every full-resolution
    /// point of the strip that the filter keeps; the window waits meanwhile.
    fn cut_profile(&mut self, ends: [DVec3; 2]) {
        let strip = match Strip::new([ends[0].x, ends[0].y, ends[1].x, ends[1].y], self.profile_width) {
            Ok(s) => s,
            Err(e) => return self.saved = Some(e.to_string()),
        };
        if self.full.is_none() {
            match Dataset::open(&self.dataset_path) {
                Ok(ds) => self.full = Some(std::sync::Arc::new(ds)),
                Err(e) => return self.saved = Some(e.to_string()),
            }
        }
        let ds = self.full.as_ref().expect("opened above");
        let progress = crate::progress::Progress::new(false);
        match crate::survey::profile::points(ds, &strip, &self.filter(), &progress) {
            Ok(points) => self.profile = Some(ViewProfile { ends, width: self.profile_width, points }),
            Err(e) => self.saved = Some(e.to_string()),
        }
    }

    /// The Profile window: the strip's points, distance along the line against
    /// z at true scale, coloured by class.
    pub fn profile_ui(&self, ui: &mut egui::Ui) {
        let Some(p) = &self.profile else { return };
        let u = &self.unit.symbol;
        let length = (p.ends[1].truncate() - p.ends[0].truncate()).length();
        ui.label(format!("{} points, {length:.3} {u} long, {:.3} {u} wide", p.points.len(), p.width));
        let (lo, hi) =
            p.points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| (a.min(q.point.z), b.max(q.point.z)));
        if p.points.is_empty() {
            return;
        }
        let (w, h) = (ui.available_width().max(200.0), 220.0f32);
        let (rect, _) = ui.allocate_exact_size(egui::vec2(w, h), egui::Sense::hover());
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, egui::Color32::from_gray(20));
        // True scale: one factor for both axes, the smaller of what fits.
        let scale = (f64::from(w) / length.max(1e-9)).min(f64::from(h) / (hi - lo).max(1e-9));
        for q in &p.points {
            let x = rect.left() + (q.distance * scale) as f32;
            let y = rect.bottom() - ((q.point.z - lo) * scale) as f32;
            let c = crate::stream::colour::class_color(q.point.classification.unwrap_or(1)).to_le_bytes();
            painter.rect_filled(
                egui::Rect::from_min_size(egui::pos2(x, y), egui::vec2(1.5, 1.5)),
                0.0,
                egui::Color32::from_rgb(c[0], c[1], c[2]),
            );
        }
        ui.small(format!("z {lo:.3} – {hi:.3} {u}; distance 0 – {length:.3} {u}, true scale"));
    }

    /// Ends the measurement being placed, so the next click starts another.
    pub fn finish(&mut self) {
        self.finished = true;
    }

    /// The panel: tool, picked point, measurements, classes, clip box, views.
    /// Returns a camera change the panel asked for.
    pub fn ui(&mut self, ui: &mut egui::Ui, camera: &Camera, bounds: (DVec3, DVec3)) -> Option<Camera> {
        let mut new_camera = None;
        ui.horizontal_wrapped(|ui| {
            ui.selectable_value(&mut self.mode, ToolMode::Pick, "Pick");
            for kind in Kind::ALL {
                ui.selectable_value(&mut self.mode, ToolMode::Measure(kind), kind.name());
            }
            ui.selectable_value(&mut self.mode, ToolMode::Profile, "profile");
        });
        if self.mode == ToolMode::Profile {
            ui.horizontal(|ui| {
                ui.label("strip width");
                ui.add(egui::DragValue::new(&mut self.profile_width).speed(0.1).range(1e-3..=1e6).max_decimals(3));
                ui.label(if self.profile_start.is_some() { "click the line's end" } else { "click the line's start" });
            });
        }
        if let Some(p) = &self.picked {
            egui::CollapsingHeader::new("Picked point").default_open(true).show(ui, |ui| {
                let v = serde_json::to_value(&p.point).unwrap_or_default();
                egui::Grid::new("pointao-picked").num_columns(2).show(ui, |ui| {
                    for (k, value) in v.as_object().into_iter().flatten() {
                        ui.label(k);
                        ui.monospace(value.to_string());
                        ui.end_row();
                    }
                });
            });
        }
        ui.separator();
        ui.label(format!("Measurements ({})", self.measures.len()));
        let mut delete = None;
        for (i, m) in self.measures.iter().enumerate() {
            ui.horizontal(|ui| {
                ui.monospace(format!("{}. {}", i + 1, m.summary(&self.unit)));
                if ui.small_button("✖").clicked() {
                    delete = Some(i);
                }
            });
        }
        if let Some(i) = delete {
            self.measures.remove(i);
        }
        ui.horizontal(|ui| {
            if ui.button("New").clicked() {
                self.finish();
            }
            if ui.button("Undo point").clicked() {
                if let Some(m) = self.measures.last_mut() {
                    m.points.pop();
                }
                self.measures.retain(|m| !m.points.is_empty());
            }
            if self.file.is_some() && ui.button("Save").clicked() {
                let _ = self.save();
            }
        });
        if let Some(s) = &self.saved {
            ui.small(s);
        }
        ui.separator();
        if !self.classes.is_empty() {
            egui::CollapsingHeader::new("Classes").default_open(true).show(ui, |ui| {
                for (c, on) in &mut self.classes {
                    let rgba = crate::stream::colour::class_color(*c).to_le_bytes();
                    ui.horizontal(|ui| {
                        let (rect, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
                        ui.painter().rect_filled(rect, 2.0, egui::Color32::from_rgb(rgba[0], rgba[1], rgba[2]));
                        ui.checkbox(on, format!("{c} {}", class_name(*c)));
                    });
                }
            });
        }
        egui::CollapsingHeader::new("Clip box").show(ui, |ui| {
            ui.checkbox(&mut self.clip_on, "clip");
            ui.checkbox(&mut self.clip_outside, "keep outside");
            for (a, axis) in ["x", "y", "z"].iter().enumerate() {
                ui.horizontal(|ui| {
                    let step = ((bounds.1 - bounds.0)[a].abs() / 200.0).max(1e-3);
                    ui.label(*axis);
                    ui.add(egui::DragValue::new(&mut self.clip.min[a]).speed(step).max_decimals(3));
                    ui.add(egui::DragValue::new(&mut self.clip.max[a]).speed(step).max_decimals(3));
                    if self.clip.min[a] > self.clip.max[a] {
                        self.clip.max[a] = self.clip.min[a];
                    }
                });
            }
            ui.horizontal_wrapped(|ui| {
                if let Some(p) = &self.picked {
                    if ui.button("Centre on picked point").clicked() {
                        let c = [p.point.x, p.point.y, p.point.z];
                        for (a, centre) in c.iter().enumerate() {
                            let half = 0.5 * (self.clip.max[a] - self.clip.min[a]);
                            (self.clip.min[a], self.clip.max[a]) = (centre - half, centre + half);
                        }
                    }
                }
                if let [Some(a), Some(b)] = self.recent {
                    if ui.button("Box of the last two picks").clicked() {
                        (self.clip.min, self.clip.max) = (a.min(b).to_array(), a.max(b).to_array());
                        self.clip_on = true;
                    }
                }
                for (label, factor) in [("Grow", 1.25), ("Shrink", 0.8)] {
                    if ui.button(label).clicked() {
                        for a in 0..3 {
                            let (c, half) = (
                                0.5 * (self.clip.min[a] + self.clip.max[a]),
                                0.5 * (self.clip.max[a] - self.clip.min[a]),
                            );
                            (self.clip.min[a], self.clip.max[a]) = (c - half * factor, c + half * factor);
                        }
                    }
                }
            });
        });
        ui.separator();
        ui.horizontal_wrapped(|ui| {
            let (lo, hi) = bounds;
            let fov = camera.fov_y.to_degrees();
            let (centre, size) = ((lo + hi) * 0.5, (hi - lo).length().max(1e-3));
            let view = |eye: DVec3, target: DVec3| Camera { near: camera.near, ..Camera::new(eye, target, fov) };
            if ui.button("Top").clicked() {
                new_camera = Some(view(centre + DVec3::new(0.0, -1e-3 * size, 1.2 * size), centre));
            }
            if ui.button("Front").clicked() {
                new_camera = Some(view(centre + DVec3::new(0.0, -1.2 * size, 0.0), centre));
            }
            if ui.button("Side").clicked() {
                new_camera = Some(view(centre + DVec3::new(1.2 * size, 0.0, 0.0), centre));
            }
            if ui.button("Frame all").clicked() {
                let aspect = ui.ctx().content_rect().aspect_ratio() as f64;
                new_camera = Some(Camera { near: camera.near, ..Camera::framing(lo, hi, fov, aspect.max(0.1)) });
            }
            if ui.button("Bookmark").clicked() {
                let name = format!("view {}", self.bookmarks.len() + 1);
                let fov = camera.fov_y.to_degrees();
                self.bookmarks.push(Bookmark {
                    name,
                    eye: camera.eye.to_array(),
                    target: camera.target.to_array(),
                    fov,
                });
            }
            if ui.button("Copy view").clicked() {
                let text = view_flags(camera);
                println!("{text}");
                ui.ctx().copy_text(text.clone());
                self.copied = Some(text);
            }
        });
        if let Some(t) = &self.copied {
            ui.small(t);
        }
        new_camera
    }

    /// Draws the picked point and the measurements over the frame: markers at
    /// each point, segments between them, labels with their lengths. `to_screen`
    /// maps a frame pixel to egui points.
    pub fn overlay(&self, painter: &egui::Painter, camera: &Camera, size: (u32, u32), pixels_per_point: f32) {
        let project = |p: DVec3| {
            camera
                .project(p, size.0, size.1)
                .map(|(px, _, _)| egui::pos2(px[0] as f32 / pixels_per_point, px[1] as f32 / pixels_per_point))
        };
        let yellow = egui::Color32::from_rgb(255, 220, 40);
        let font = egui::FontId::proportional(13.0);
        let label = |at: egui::Pos2, text: String| {
            let galley = painter.layout_no_wrap(text, font.clone(), egui::Color32::WHITE);
            let rect = egui::Rect::from_min_size(at + egui::vec2(6.0, -18.0), galley.size()).expand(2.0);
            painter.rect_filled(rect, 3.0, egui::Color32::from_black_alpha(180));
            painter.galley(rect.min + egui::vec2(2.0, 2.0), galley, egui::Color32::WHITE);
        };
        let u = &self.unit.symbol;
        for m in &self.measures {
            let screen: Vec<Option<egui::Pos2>> = m.points.iter().map(|p| project(*p)).collect();
            let mut edges: Vec<(usize, usize)> = (1..screen.len()).map(|i| (i - 1, i)).collect();
            if m.kind == Kind::Area && screen.len() >= 3 {
                edges.push((screen.len() - 1, 0));
            }
            for (i, j) in edges {
                if let (Some(a), Some(b)) = (screen[i], screen[j]) {
                    painter.line_segment([a, b], egui::Stroke::new(2.0, yellow));
                    if m.kind == Kind::Distance {
                        let length = (m.points[j] - m.points[i]).length();
                        label(egui::pos2((a.x + b.x) * 0.5, (a.y + b.y) * 0.5), format!("{length:.3} {u}"));
                    }
                }
            }
            for s in screen.iter().flatten() {
                painter.circle_filled(*s, 4.0, yellow);
            }
            if let Some(Some(end)) = screen.last() {
                label(*end + egui::vec2(0.0, 20.0), m.summary(&self.unit));
            }
        }
        if let Some(p) = &self.profile {
            let along = (p.ends[1] - p.ends[0]).truncate().normalize_or_zero();
            let across = DVec3::new(-along.y, along.x, 0.0) * (0.5 * p.width);
            let corners = [p.ends[0] - across, p.ends[1] - across, p.ends[1] + across, p.ends[0] + across];
            let screen: Vec<Option<egui::Pos2>> = corners.iter().map(|c| project(*c)).collect();
            for i in 0..4 {
                if let (Some(a), Some(b)) = (screen[i], screen[(i + 1) % 4]) {
                    painter.line_segment([a, b], egui::Stroke::new(2.0, egui::Color32::from_rgb(0, 230, 255)));
                }
            }
        }
        if let Some(p) = &self.picked {
            if let Some(s) = project(DVec3::new(p.point.x, p.point.y, p.point.z)) {
                painter.circle_stroke(s, 6.0, egui::Stroke::new(2.0, egui::Color32::from_rgb(0, 230, 255)));
            }
        }
    }
}

/// The `render` flags that give `camera`'s view.
pub fn view_flags(camera: &Camera) -> String {
    let v = |p: DVec3| format!("{},{},{}", p.x, p.y, p.z);
    // Degrees to 1e-9: the radians' round trip would print 59.99999999999999.
    let fov = (camera.fov_y.to_degrees() * 1e9).round() / 1e9;
    format!("--eye {} --target {} --fov {fov}", v(camera.eye), v(camera.target))
}

/// The classes among the points of the root node (a sample of the whole scan), ascending.
fn classes_in_root(ds: &Dataset) -> Vec<u8> {
    use crate::dataset::AttributeKind;
    let Some(root) = ds.root() else { return Vec::new() };
    let Ok(Some(block)) = ds.read_attribute(root, AttributeKind::Classification) else { return Vec::new() };
    let mut seen = ClassSet::NONE;
    for &b in &block {
        seen.insert(crate::dataset::filter::class_of(ds.metadata.point_format, b));
    }
    seen.iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measures_take_the_points_their_kind_needs_and_print_exact_views() {
        let o = DVec3::new(5e6, 5e6, 100.0);
        let m = Measure {
            kind: Kind::Distance,
            points: vec![o, o + DVec3::new(3.0, 4.0, 0.0), o + DVec3::new(3.0, 4.0, 12.0)],
        };
        assert!(!m.is_complete(), "a polyline takes more points");
        let values = m.measurement(String::new()).unwrap().values();
        assert!(matches!(values, crate::survey::measure::Values::Distance { length, .. } if length == 17.0));
        let h = Measure { kind: Kind::Height, points: vec![o, o + DVec3::new(0.0, 0.0, -2.5)] };
        assert!(h.is_complete());
        assert!(Measure { kind: Kind::Area, points: vec![o, o] }.measurement(String::new()).is_none());
        assert_eq!(
            view_flags(&Camera::new(o, o + DVec3::X, 60.0)),
            "--eye 5000000,5000000,100 --target 5000001,5000000,100 --fov 60"
        );
    }
}
