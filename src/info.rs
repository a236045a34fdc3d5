//! `pointao info`: what a LAS/LAZ file or a dataset holds, as text or JSON.
//!
//! A dataset is opened with its cross-checks and then read once in full
//! ([`Dataset::verify`]: every block against its checksum, every position
//! inside its node), so `info` is also how to check a dataset for damage.

use crate::dataset::{Dataset, DatasetError, METADATA_FILE};
use crate::las::{InputError, InputFile};
use serde_json::{json, Value};
use std::path::Path;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InfoError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

/// The report for `path`: a dataset folder or a LAS/LAZ file.
pub fn info(path: &Path) -> Result<Value, InfoError> {
    if path.is_dir() || path.join(METADATA_FILE).exists() {
        let ds = Dataset::open(path)?;
        ds.verify()?;
        Ok(dataset_info(&ds))
    } else {
        file_info(path)
    }
}

fn file_info(path: &Path) -> Result<Value, InfoError> {
    let f = InputFile::open(path)?;
    let tight = f.tight_bounds()?;
    let h = &f.header;
    let hb = h.bounds();
    let t = f.transforms();
    let attributes: Vec<&str> = crate::dataset::record_layout(f.format_id, usize::from(f.format().extra_bytes))
        .iter()
        .map(|l| l.kind.name())
        .collect();
    let crs: Vec<Value> = f
        .descriptive_vlrs()
        .filter(|(v, _)| v.is_crs())
        .map(|(v, _)| json!({"user_id": v.user_id, "record_id": v.record_id}))
        .collect();
    Ok(json!({
        "path": path.display().to_string(),
        "kind": if f.compressed { "laz" } else { "las" },
        "las_version": h.version().to_string(),
        "point_format": f.format_id,
        "record_length": f.record_len,
        "points": f.points(),
        "bounds": tight.map(|(min, max)| json!({"min": min, "max": max})),
        "header_bounds": {"min": [hb.min.x, hb.min.y, hb.min.z], "max": [hb.max.x, hb.max.y, hb.max.z]},
        "scale": [t.x.scale, t.y.scale, t.z.scale],
        "offset": [t.x.offset, t.y.offset, t.z.offset],
        "attributes": attributes,
        "extra_bytes": f.format().extra_bytes,
        "vlrs": h.vlrs().len(),
        "evlrs": h.evlrs().len(),
        "crs_vlrs": crs,
        "generating_software": h.generating_software(),
    }))
}

fn dataset_info(ds: &Dataset) -> Value {
    let m = &ds.metadata;
    // Opening checked every level against the count; sized from the nodes all the same.
    let deepest = ds.nodes.iter().map(|n| usize::from(n.key.level)).max().unwrap_or(0);
    let mut per_level = vec![(0u64, 0u64); (m.levels as usize).max(deepest + 1)];
    for n in &ds.nodes {
        let e = &mut per_level[usize::from(n.key.level)];
        e.0 += 1;
        e.1 += u64::from(n.points);
    }
    let g = &m.grid;
    json!({
        "path": ds.path.display().to_string(),
        "kind": "dataset",
        "format_version": m.version,
        "checksums": if m.has_checksums() { "verified" } else { "none (format version 1)" },
        "header": m.header,
        "points": m.points,
        "bounds": m.bounds,
        "cube": {"min": g.min_world(), "size": g.size},
        "scale": g.scale,
        "offset": g.offset,
        "point_format": m.point_format,
        "attributes": m.attributes.iter().map(|a| a.name.name()).collect::<Vec<_>>(),
        "nodes": m.nodes,
        "levels": m.levels,
        "per_level": per_level.iter().enumerate().map(|(l, (n, p))| json!({"level": l, "nodes": n, "points": p, "spacing": g.spacing(l as u8)})).collect::<Vec<_>>(),
        "root_spacing": m.root_spacing,
        "octree_bytes": m.octree_bytes,
        "bytes_per_point": if m.points > 0 { m.octree_bytes as f64 / m.points as f64 } else { 0.0 },
        "sources": m.sources,
        "crs": m.crs,
        "settings": m.settings,
    })
}

/// A short human-readable rendering of an info report.
pub fn to_text(v: &Value) -> String {
    let mut out = String::new();
    let get = |k: &str| v.get(k).cloned().unwrap_or(Value::Null);
    let fmt3 = |x: &Value| -> String {
        x.as_array()
            .map(|a| a.iter().map(|n| format!("{:.3}", n.as_f64().unwrap_or(f64::NAN))).collect::<Vec<_>>().join(", "))
            .unwrap_or_else(|| "-".into())
    };
    out += &format!("{}  ({})\n", get("path").as_str().unwrap_or(""), get("kind").as_str().unwrap_or(""));
    out += &format!("  points      {}\n", crate::progress::count(get("points").as_u64().unwrap_or(0)));
    if let Some(b) = v.get("bounds").filter(|b| !b.is_null()) {
        out += &format!("  min         {}\n  max         {}\n", fmt3(&b["min"]), fmt3(&b["max"]));
    }
    out += &format!("  scale       {}\n", v["scale"]);
    out += &format!("  offset      {}\n", v["offset"]);
    out += &format!("  point fmt   {}\n", get("point_format"));
    let attrs: Vec<&str> =
        v["attributes"].as_array().map(|a| a.iter().filter_map(|x| x.as_str()).collect()).unwrap_or_default();
    out += &format!("  attributes  {}\n", attrs.join(", "));
    if get("kind") == "dataset" {
        out += &format!("  nodes       {}  in {} levels\n", get("nodes"), get("levels"));
        out += &format!("  on disk     {:.1} bytes/point\n", get("bytes_per_point").as_f64().unwrap_or(0.0));
        if let Some(levels) = v["per_level"].as_array() {
            out += "  level  nodes      points    spacing\n";
            for l in levels {
                out += &format!(
                    "  {:>5} {:>6} {:>11} {:>10.4}\n",
                    l["level"],
                    l["nodes"],
                    crate::progress::count(l["points"].as_u64().unwrap_or(0)),
                    l["spacing"].as_f64().unwrap_or(0.0)
                );
            }
        }
    } else {
        out += &format!("  LAS         {}\n", get("las_version").as_str().unwrap_or(""));
    }
    out
}
