//! Fonts for egui, found on the system.
//!
//! The egui build here has no bundled fonts (its `default_fonts` crate is not
//! in the registry for 0.38), so the viewer loads a common system font:
//! `POINTAO_FONT` if set, else the first of a list of usual paths (DejaVu,
//! Liberation, Noto, then macOS and Windows fonts). Without one, egui draws
//! boxes for text; the viewer still works and says so once on stderr.

use egui::epaint::text::{FontData, FontInsert, FontPriority, InsertFontFamily};
use egui::FontFamily;
use std::path::{Path, PathBuf};

const PROPORTIONAL: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/noto/NotoSans-Regular.ttf",
    "/usr/share/fonts/noto/NotoSans-Regular.ttf",
    "/usr/share/fonts/google-noto/NotoSans-Regular.ttf",
    "/usr/share/fonts/truetype/ubuntu/Ubuntu-R.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\segoeui.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

const MONOSPACE: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSansMono.ttf",
    "/usr/share/fonts/TTF/DejaVuSansMono.ttf",
    "/usr/share/fonts/dejavu/DejaVuSansMono.ttf",
    "/usr/share/fonts/dejavu-sans-mono-fonts/DejaVuSansMono.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationMono-Regular.ttf",
    "/usr/share/fonts/liberation-mono/LiberationMono-Regular.ttf",
    "/usr/share/fonts/truetype/noto/NotoSansMono-Regular.ttf",
    "/System/Library/Fonts/Supplemental/Courier New.ttf",
    "C:\\Windows\\Fonts\\consola.ttf",
];

/// Installs a proportional and a monospace font into `ctx`; returns the
/// proportional font's path, `None` when no font was found.
pub fn install(ctx: &egui::Context) -> Option<PathBuf> {
    let from_env = std::env::var_os("POINTAO_FONT").map(PathBuf::from);
    let proportional = from_env.iter().map(PathBuf::as_path).chain(PROPORTIONAL.iter().map(Path::new)).find_map(read);
    let Some((path, bytes)) = proportional else {
        eprintln!(
            "pointao view: no font found (tried {} and {} more); text in the HUD shows as boxes. \
             Set POINTAO_FONT=/path/to/font.ttf, or install fonts-dejavu-core.",
            PROPORTIONAL[0],
            PROPORTIONAL.len() - 1
        );
        return None;
    };
    let mono = MONOSPACE.iter().map(Path::new).find_map(read);
    let both = |priority| {
        vec![
            InsertFontFamily { family: FontFamily::Proportional, priority },
            InsertFontFamily { family: FontFamily::Monospace, priority: FontPriority::Lowest },
        ]
    };
    ctx.add_font(FontInsert::new("pointao-sans", FontData::from_owned(bytes), both(FontPriority::Highest)));
    if let Some((_, mono)) = mono {
        ctx.add_font(FontInsert::new(
            "pointao-mono",
            FontData::from_owned(mono),
            vec![InsertFontFamily { family: FontFamily::Monospace, priority: FontPriority::Highest }],
        ));
    }
    Some(path)
}

fn read(path: &Path) -> Option<(PathBuf, Vec<u8>)> {
    let bytes = std::fs::read(path).ok()?;
    // A TrueType/OpenType file starts with one of these tags.
    let font = matches!(bytes.get(..4), Some(b"\0\x01\0\0" | b"OTTO" | b"true" | b"ttcf"));
    font.then(|| (path.to_path_buf(), bytes))
}
