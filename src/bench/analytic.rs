//! `bench analytic`: every method's default term on an analytic scene's exact
//! G-buffer (no points, no GPU), scored against the exact AO cast at the
//! scene's boxes, per region (all, crease, open ground, behind nearer objects).

use crate::camera::Camera;
use crate::shading::analytic_truth::{self, AnalyticTruth};
use crate::shading::metrics::{self, TruthComparison};
use crate::shading::truth::TruthParams;
use crate::shading::Shading;
use crate::synth::AnalyticConfig;

/// One run of `bench analytic`: the truth and every method's scores.
pub struct AnalyticBench {
    /// The scene's name (`box`, `stairs`, …).
    pub scene: &'static str,
    pub camera: Camera,
    pub truth: AnalyticTruth,
    /// Wall-clock seconds the truth took.
    pub truth_seconds: f64,
    /// Occluders farther than this from the surface (metres) did not count; `None`: any did.
    pub max_distance: Option<f64>,
    /// (method, comparison) for every method but `none`, in [`Shading::ALL`]'s order.
    pub scores: Vec<(Shading, TruthComparison)>,
}

/// Casts the exact AO of `config`'s scene seen by `camera` at `w`×`h` and
/// scores every method's default CPU reference against it.
pub fn bench_analytic(
    config: &AnalyticConfig,
    camera: &Camera,
    (w, h): (u32, u32),
    params: &TruthParams,
) -> AnalyticBench {
    let scene = config.world_scene();
    let t = std::time::Instant::now();
    let truth = analytic_truth::analytic_ao(&scene, camera, w, h, params);
    let truth_seconds = t.elapsed().as_secs_f64();
    let regions = analytic_truth::regions(&scene, &truth, &analytic_truth::RegionParams::default());
    let scores = metrics::score_methods_on_exact_gbuffer(&truth, camera, &regions);
    AnalyticBench {
        scene: config.scene.name(),
        camera: *camera,
        truth,
        truth_seconds,
        max_distance: params.max_distance.is_finite().then_some(params.max_distance),
        scores,
    }
}

impl AnalyticBench {
    /// The truth as grey visibility (white = open), the background black (an
    /// occlusion of 1) so that white walls stand out from it.
    pub fn truth_image(&self) -> image::RgbaImage {
        let t = &self.truth;
        let ao: Vec<f32> = t.image.ao.iter().zip(&t.surface).map(|(&a, s)| if s.is_some() { a } else { 1.0 }).collect();
        let grey = crate::shading::term_to_grey(&ao, t.image.width, t.image.height, 1.0);
        image::DynamicImage::ImageLuma8(grey).to_rgba8()
    }

    /// The report as JSON.
    pub fn json(&self) -> serde_json::Value {
        let t = &self.truth;
        let methods: Vec<_> = self
            .scores
            .iter()
            .map(|(s, c)| serde_json::json!({"method": s.name(), "fit": c.fit, "regions": c.regions}))
            .collect();
        serde_json::json!({
            "scene": self.scene,
            "size": [t.image.width, t.image.height],
            "eye": self.camera.eye.to_array(),
            "target": self.camera.target.to_array(),
            "truth": {"rays": t.rays, "max_distance": self.max_distance, "noise_floor": t.noise_floor, "seconds": self.truth_seconds},
            "methods": methods,
        })
    }

    /// The report as a heading line and a Markdown table, one row per method and region.
    pub fn table(&self) -> String {
        let t = &self.truth;
        let mut s = format!(
            "{} scene, {}x{}, truth {} rays a pixel (occluders within {}), noise floor {:.4}, {:.2} s\n",
            self.scene,
            t.image.width,
            t.image.height,
            t.rays,
            self.max_distance.map_or_else(|| "any distance".to_string(), |d| format!("{d} m")),
            t.noise_floor,
            self.truth_seconds
        );
        s += "| method | region | pixels | r | RMSE after fit | truth noise |\n| --- | --- | ---: | ---: | ---: | ---: |\n";
        let opt = |v: Option<f64>| v.map_or_else(|| "–".to_string(), |v| format!("{v:.4}"));
        for (shading, c) in &self.scores {
            for r in &c.regions {
                s += &format!(
                    "| {} | {} | {} | {} | {} | {:.4} |\n",
                    shading.name(),
                    r.region.name(),
                    r.pixels,
                    opt(r.r),
                    opt(r.rmse_fit),
                    r.noise_floor
                );
            }
        }
        s
    }
}
