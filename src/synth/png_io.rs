//! PNG frames of the recorded-session format (DESIGN §7).

use crate::camera::{luma_bt601, GrayImage};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// Writes an 8-bit greyscale PNG.
pub fn write_png(image: &GrayImage, path: impl AsRef<Path>) -> Result<(), String> {
    let path = path.as_ref();
    let expected = image.width as usize * image.height as usize;
    if image.pixels.len() != expected || expected == 0 {
        return Err(format!(
            "cannot write {}: image {}x{} has {} bytes",
            path.display(),
            image.width,
            image.height,
            image.pixels.len()
        ));
    }
    let file = File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    let mut enc = png::Encoder::new(BufWriter::new(file), image.width, image.height);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc
        .write_header()
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    writer
        .write_image_data(&image.pixels)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    writer
        .finish()
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Reads a PNG (grey, grey+alpha, RGB, RGBA, palette; 8 or 16 bit) as grey.
/// Colour becomes ITU-R BT.601 luma ([`luma_bt601`], the plugin's conversion too); alpha is ignored.
pub fn read_png(path: impl AsRef<Path>) -> Result<GrayImage, String> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    // Palette and low bit depths expand to 8 bit; 16 bit is reduced to 8.
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec
        .read_info()
        .map_err(|e| format!("cannot read PNG {}: {e}", path.display()))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("cannot decode PNG {}: {e}", path.display()))?;
    if info.bit_depth != png::BitDepth::Eight {
        return Err(format!(
            "PNG {} has unsupported bit depth {:?}",
            path.display(),
            info.bit_depth
        ));
    }
    let channels = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(format!("PNG {} palette was not expanded", path.display()))
        }
    };
    let (w, h) = (info.width as usize, info.height as usize);
    let mut pixels = Vec::with_capacity(w * h);
    for row in buf.chunks(info.line_size).take(h) {
        for px in row.chunks(channels).take(w) {
            pixels.push(if channels >= 3 {
                luma_bt601(px[0], px[1], px[2])
            } else {
                px[0]
            });
        }
    }
    GrayImage::from_pixels(info.width, info.height, pixels)
        .map_err(|e| format!("PNG {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_grey_and_rgb_luma() {
        let dir = std::env::temp_dir().join(format!("vrparity_png_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let img = GrayImage::from_pixels(3, 2, vec![0, 10, 20, 200, 255, 7]).unwrap();
        let p = dir.join("g.png");
        write_png(&img, &p).unwrap();
        assert_eq!(read_png(&p).unwrap(), img);

        // An RGB file: pure red, green, blue, white.
        let p = dir.join("rgb.png");
        let file = File::create(&p).unwrap();
        let mut enc = png::Encoder::new(BufWriter::new(file), 4, 1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&[255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255])
            .unwrap();
        w.finish().unwrap();
        let g = read_png(&p).unwrap();
        assert_eq!(g.pixels, vec![76, 150, 29, 255]);
        assert!(read_png(dir.join("missing.png"))
            .unwrap_err()
            .contains("missing.png"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
