//! Frame and photo files: PNG and JPEG in (the recorded-session format,
//! DESIGN §7, and `vrparity detect`), 8-bit grey PNG out.

use super::{luma_bt601, GrayImage};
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

/// The largest image side [`read_image`] decodes, px: above any camera's
/// (the plugin's own frames are limited to `VRP_MAX_FRAME_SIDE`).
pub const MAX_IMAGE_SIDE: u32 = 16_384;
/// The most memory one decode may allocate: an 8-bit RGBA image of
/// 8192x8192 px (16-bit colour: half as many pixels).
pub const MAX_DECODE_BYTES: u64 = 256 << 20;
/// The most pixels a file may decode to: 8192x8192 (a 64-megapixel photo;
/// cameras give at most 8 Mpx). Detection needs about 2.3 bytes a pixel
/// beyond the grey image, so a decompression bomb at both limits peaks near
/// 330 MB (issue 16's bound for bombs: 500 MB; a 16384² grey file peaked at
/// 830 MB before this limit: docs/reliability.md).
pub const MAX_DECODE_PIXELS: u64 = 8192 * 8192;

/// The largest image file [`read_image`] opens (a 16384x16384 noise PNG is
/// about 270 MB; camera frames are a few MB).
pub const MAX_IMAGE_FILE_BYTES: u64 = 512 << 20;

/// Reads a PNG or JPEG (decided by content, not by name; grey, grey+alpha,
/// RGB, RGBA, palette; 8 or 16 bit) as 8-bit grey. Colour becomes ITU-R
/// BT.601 luma ([`luma_bt601`], the plugin's conversion too); alpha is
/// ignored. The size in the file's header is checked against
/// [`MAX_IMAGE_SIDE`], [`MAX_DECODE_PIXELS`] and [`MAX_DECODE_BYTES`] before
/// anything is decoded;
/// only regular files of at most [`MAX_IMAGE_FILE_BYTES`] are opened.
pub fn read_image(path: impl AsRef<Path>) -> Result<GrayImage, String> {
    read_image_sized(path, None)
}

/// [`read_image`], refusing before decoding an image whose header does not
/// declare `expected` (width, height): a session's frames must all have the
/// camera's size, so a frame claiming more costs nothing to refuse.
pub fn read_image_sized(
    path: impl AsRef<Path>,
    expected: Option<(u32, u32)>,
) -> Result<GrayImage, String> {
    let path = path.as_ref();
    crate::calibration::check_regular_file(path, MAX_IMAGE_FILE_BYTES)?;
    let file = File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    decode(
        std::io::BufReader::new(file),
        &path.display().to_string(),
        expected,
    )
}

/// [`read_image_sized`] of a file's bytes in memory (`name` for messages).
pub fn decode_image(
    bytes: &[u8],
    name: &str,
    expected: Option<(u32, u32)>,
) -> Result<GrayImage, String> {
    decode(std::io::Cursor::new(bytes), name, expected)
}

fn decode<R: std::io::BufRead + std::io::Seek>(
    input: R,
    shown: &str,
    expected: Option<(u32, u32)>,
) -> Result<GrayImage, String> {
    use image::ImageDecoder;
    let mut reader = image::ImageReader::new(input)
        .with_guessed_format()
        .map_err(|e| format!("cannot read {shown}: {e}"))?;
    match reader.format() {
        Some(image::ImageFormat::Png) | Some(image::ImageFormat::Jpeg) => {}
        Some(other) => {
            return Err(format!(
                "{shown} is a {other:?} image; frames must be PNG or JPEG"
            ))
        }
        None => return Err(format!("{shown} is neither a PNG nor a JPEG image")),
    }
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    limits.max_alloc = Some(MAX_DECODE_BYTES);
    reader.limits(limits);
    let decoder = reader.into_decoder().map_err(|e| match e {
        // The header's size is beyond the limits: say which.
        image::ImageError::Limits(e) => format!(
            "cannot decode {shown}: {e} (at most {MAX_IMAGE_SIDE} px a side and {} MiB decoded)",
            MAX_DECODE_BYTES >> 20
        ),
        e => format!("cannot decode {shown}: {e}"),
    })?;
    let (w, h) = decoder.dimensions();
    if let Some((ew, eh)) = expected {
        if (w, h) != (ew, eh) {
            return Err(format!(
                "{shown}: image is {w}x{h}, but session.json says the camera is {ew}x{eh}"
            ));
        }
    }
    if u64::from(w) * u64::from(h) > MAX_DECODE_PIXELS {
        return Err(format!(
            "cannot decode {shown}: {w}x{h} px is more than the {} megapixels an image file may have",
            MAX_DECODE_PIXELS >> 20
        ));
    }
    // `Limits::max_alloc` bounds the decoders' own buffers, not the image
    // they decode into: its size is checked here.
    let bytes = decoder.total_bytes();
    if bytes > MAX_DECODE_BYTES {
        return Err(format!(
            "cannot decode {shown}: {w}x{h} px of {:?} is {} MiB decoded, more than the {} MiB allowed",
            decoder.color_type(),
            bytes >> 20,
            MAX_DECODE_BYTES >> 20
        ));
    }
    let decoded = image::DynamicImage::from_decoder(decoder).map_err(|e| match e {
        image::ImageError::Limits(e) => format!(
            "cannot decode {shown}: {e} (at most {} MiB decoded)",
            MAX_DECODE_BYTES >> 20
        ),
        e => format!("cannot decode {shown}: {e}"),
    })?;
    let (w, h) = (decoded.width(), decoded.height());
    GrayImage::from_pixels(w, h, to_gray(decoded)).map_err(|e| format!("{shown}: {e}"))
}

/// BT.601 luma of the decoded pixels. 8-bit colour is converted straight
/// from the decoded buffer: going through an RGB copy first would add three
/// quarters of an RGBA image's size to the peak (issue 16 §3: a bomb at the
/// decode limit must not need that much again).
fn to_gray(decoded: image::DynamicImage) -> Vec<u8> {
    use image::DynamicImage as D;
    match decoded {
        D::ImageRgb8(b) => b.pixels().map(|p| luma_bt601(p[0], p[1], p[2])).collect(),
        D::ImageRgba8(b) => b.pixels().map(|p| luma_bt601(p[0], p[1], p[2])).collect(),
        other if other.color().has_color() => other
            .into_rgb8()
            .pixels()
            .map(|p| luma_bt601(p[0], p[1], p[2]))
            .collect(),
        other => other.into_luma8().into_raw(),
    }
}

/// Encodes `image` as a baseline JPEG of `quality` (1–100) in memory and
/// decodes it again: the compression a real camera or photo adds, for the
/// recall tests.
pub fn jpeg_roundtrip(image: &GrayImage, quality: u8) -> Result<GrayImage, String> {
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality.clamp(1, 100))
        .encode(
            &image.pixels,
            image.width,
            image.height,
            image::ExtendedColorType::L8,
        )
        .map_err(|e| format!("cannot encode JPEG: {e}"))?;
    let decoded = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
        .map_err(|e| format!("cannot decode JPEG: {e}"))?
        .into_luma8();
    GrayImage::from_pixels(decoded.width(), decoded.height(), decoded.into_raw())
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
        assert_eq!(read_image(&p).unwrap(), img);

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
        let g = read_image(&p).unwrap();
        assert_eq!(g.pixels, vec![76, 150, 29, 255]);
        assert!(read_image(dir.join("missing.png"))
            .unwrap_err()
            .contains("missing.png"));
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[cfg(test)]
mod jpeg_tests {
    use super::*;

    #[test]
    fn jpeg_files_are_read_by_content_and_sizes_are_bounded() {
        let dir = std::env::temp_dir().join(format!("vrparity_jpeg_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A grey ramp: JPEG keeps it within a few levels.
        let pixels: Vec<u8> = (0..64 * 32).map(|i| ((i % 64) * 4) as u8).collect();
        let img = GrayImage::from_pixels(64, 32, pixels).unwrap();
        let back = jpeg_roundtrip(&img, 95).unwrap();
        assert_eq!((back.width, back.height), (64, 32));
        let worst = img
            .pixels
            .iter()
            .zip(&back.pixels)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst <= 12, "JPEG q95 ramp differs by {worst} levels");
        // Named .png but holding a JPEG: read by content.
        let mut bytes = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 90)
            .encode(&img.pixels, 64, 32, image::ExtendedColorType::L8)
            .unwrap();
        let p = dir.join("actually-a-jpeg.png");
        std::fs::write(&p, &bytes).unwrap();
        assert_eq!(read_image(&p).unwrap().width, 64);
        // A header that claims 100000x100000 is refused before decoding.
        let mut png_bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut png_bytes, 100_000, 100_000);
            enc.set_color(png::ColorType::Rgba);
            enc.set_depth(png::BitDepth::Sixteen);
            let _ = enc.write_header();
        }
        let p = dir.join("bomb.png");
        std::fs::write(&p, &png_bytes).unwrap();
        let err = read_image(&p).unwrap_err();
        assert!(err.contains("bomb.png"), "{err}");
        let p = dir.join("text.png");
        std::fs::write(&p, b"not an image at all").unwrap();
        assert!(read_image(&p)
            .unwrap_err()
            .contains("neither a PNG nor a JPEG"));
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[cfg(test)]
mod bomb_tests {
    use super::*;

    fn png_header(w: u32, h: u32, color: png::ColorType, depth: png::BitDepth) -> Vec<u8> {
        let mut bytes = Vec::new();
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut w = enc.write_header().unwrap();
        // The start of a zlib stream: the decoder reads the header up to
        // the first image data chunk, and no further before decoding.
        w.write_chunk(png::chunk::IDAT, &[0x78, 0x9c]).unwrap();
        drop(w);
        bytes
    }

    /// Issue 16 §3: a 16384² grey PNG of zeros (260 kB) was decoded and
    /// detected at 830 MB; an 11585² RGBA one at 665 MB. Files beyond
    /// 64 Mpx or 256 MiB decoded are refused from the header; up to them a
    /// header passes (the header-only file then fails to decode as truncated).
    #[test]
    fn decompression_bombs_are_refused_from_the_header() {
        use png::{BitDepth, ColorType};
        for (w, h, color, depth, needle) in [
            (
                16_384,
                16_384,
                ColorType::Grayscale,
                BitDepth::Eight,
                "megapixels",
            ),
            (
                8193,
                8192,
                ColorType::Grayscale,
                BitDepth::Eight,
                "8193x8192 px is more than the 64 megapixels",
            ),
            (
                11_585,
                11_585,
                ColorType::Rgba,
                BitDepth::Eight,
                "megapixels",
            ),
            (
                8192,
                8192,
                ColorType::Rgba,
                BitDepth::Sixteen,
                "is 512 MiB decoded, more than the 256 MiB",
            ),
            (
                16_385,
                1,
                ColorType::Grayscale,
                BitDepth::Eight,
                "at most 16384 px a side",
            ),
        ] {
            let err = decode_image(&png_header(w, h, color, depth), "bomb.png", None).unwrap_err();
            assert!(err.contains(needle), "{w}x{h} {color:?}: {err}");
        }
        for (w, h, color, depth) in [
            (8192, 8192, ColorType::Rgba, BitDepth::Eight),
            (16_384, 4096, ColorType::Grayscale, BitDepth::Sixteen),
        ] {
            let err = decode_image(&png_header(w, h, color, depth), "ok.png", None).unwrap_err();
            assert!(
                !err.contains("megapixels") && !err.contains("at most"),
                "{w}x{h}: {err}"
            );
        }
    }
}
