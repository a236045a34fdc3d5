//! Contact sheets: images side by side, each under its label, for the demo
//! and the benches.

use crate::shading::font;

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
