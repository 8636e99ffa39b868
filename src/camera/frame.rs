/// An 8-bit grey image, rows top-down, tightly packed (`stride == width`).
/// Detection works on this; every input format is converted into it once.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
}

/// The 8-bit-per-channel pixel layouts a camera frame can arrive in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    Gray8,
    /// Bytes R, G, B.
    Rgb24,
    /// Bytes B, G, R (OpenCV's `CV_8UC3`).
    Bgr24,
    /// Bytes R, G, B, A (Unity `Color32`, `TextureFormat.RGBA32`).
    Rgba32,
    /// Bytes B, G, R, A (Windows/DirectShow, `TextureFormat.BGRA32`).
    Bgra32,
}

impl PixelFormat {
    pub const ALL: [PixelFormat; 5] = [
        PixelFormat::Gray8,
        PixelFormat::Rgb24,
        PixelFormat::Bgr24,
        PixelFormat::Rgba32,
        PixelFormat::Bgra32,
    ];

    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Gray8 => 1,
            PixelFormat::Rgb24 | PixelFormat::Bgr24 => 3,
            PixelFormat::Rgba32 | PixelFormat::Bgra32 => 4,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            PixelFormat::Gray8 => "GRAY8",
            PixelFormat::Rgb24 => "RGB24",
            PixelFormat::Bgr24 => "BGR24",
            PixelFormat::Rgba32 => "RGBA32",
            PixelFormat::Bgra32 => "BGRA32",
        }
    }
}

/// ITU-R BT.601 luma `0.299 R + 0.587 G + 0.114 B`, rounded half up, in exact
/// integer arithmetic: the one grey conversion of the project (PNG frames of a
/// recorded session and the plugin's live frames must give identical grey).
#[inline]
pub fn luma_bt601(r: u8, g: u8, b: u8) -> u8 {
    // At most (1000 * 255 + 500) / 1000 = 255: never truncates.
    ((299 * r as u32 + 587 * g as u32 + 114 * b as u32 + 500) / 1000) as u8
}

/// Where the pixels of a frame are in memory, as a caller describes them.
///
/// The frame's bytes start at the lowest address. `stride_bytes` is the
/// distance between the starts of consecutive rows in memory; a positive
/// stride means the image's top row comes first (rows top-down), a negative
/// one that the *last* row in memory is the top row (rows bottom-up, as
/// Unity's `Texture2D.GetPixels32` returns them). `|stride_bytes|` must be at
/// least `width * bytes_per_pixel`; padding bytes between rows are ignored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLayout {
    pub width: u32,
    pub height: u32,
    pub stride_bytes: i64,
    pub format: PixelFormat,
}

impl FrameLayout {
    /// Bytes from the lowest address to one past the last pixel:
    /// `(height - 1) * |stride_bytes| + width * bytes_per_pixel`. The error
    /// names the offending argument (`width`, `height`, `stride_bytes`).
    pub fn byte_len(&self) -> Result<usize, String> {
        if self.width == 0 {
            return Err("width is 0".into());
        }
        if self.height == 0 {
            return Err("height is 0".into());
        }
        let bpp = self.format.bytes_per_pixel() as u64;
        // u64 holds every product below: width * 4 < 2^34, stride < 2^63.
        let row = self.width as u64 * bpp;
        let stride = self.stride_bytes.unsigned_abs();
        if stride < row {
            return Err(format!(
                "stride_bytes {} is smaller than a row of {} {} pixels ({row} bytes)",
                self.stride_bytes,
                self.width,
                self.format.name()
            ));
        }
        let total = stride
            .checked_mul(self.height as u64 - 1)
            .and_then(|n| n.checked_add(row))
            .filter(|&n| n <= isize::MAX as u64)
            .ok_or_else(|| {
                format!(
                    "a frame of height {} with stride_bytes {} does not fit in memory",
                    self.height, self.stride_bytes
                )
            })?;
        usize::try_from(total).map_err(|_| {
            format!(
                "a frame of {total} bytes (height {}, stride_bytes {}) does not fit in memory",
                self.height, self.stride_bytes
            )
        })
    }
}

impl GrayImage {
    pub fn new(width: u32, height: u32) -> Self {
        GrayImage {
            width,
            height,
            pixels: vec![0; width as usize * height as usize],
        }
    }

    pub fn from_pixels(width: u32, height: u32, pixels: Vec<u8>) -> Result<Self, String> {
        let expected = width as usize * height as usize;
        if pixels.len() != expected {
            return Err(format!(
                "image of {width}x{height} needs {expected} bytes, got {}",
                pixels.len()
            ));
        }
        Ok(GrayImage {
            width,
            height,
            pixels,
        })
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> u8 {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// Converts the frame `data` described by `layout` into this image
    /// (top-down grey, BT.601 luma for colour, alpha ignored), reusing its
    /// allocation when it is large enough. `data` must hold at least
    /// `layout.byte_len()` bytes. On error the image is left unchanged.
    pub fn convert_from(&mut self, layout: &FrameLayout, data: &[u8]) -> Result<(), String> {
        let len = layout.byte_len()?;
        if data.len() < len {
            return Err(format!(
                "the frame needs {len} bytes but only {} were given",
                data.len()
            ));
        }
        let (w, h) = (layout.width as usize, layout.height as usize);
        let stride = layout.stride_bytes.unsigned_abs() as usize;
        let row_len = w * layout.format.bytes_per_pixel();
        self.width = layout.width;
        self.height = layout.height;
        self.pixels.resize(w * h, 0);
        for (y, out) in self.pixels.chunks_exact_mut(w).enumerate() {
            let memory_row = if layout.stride_bytes < 0 {
                h - 1 - y
            } else {
                y
            };
            let start = memory_row * stride;
            let src = &data[start..start + row_len];
            match layout.format {
                PixelFormat::Gray8 => out.copy_from_slice(src),
                PixelFormat::Rgb24 => {
                    for (o, p) in out.iter_mut().zip(src.chunks_exact(3)) {
                        *o = luma_bt601(p[0], p[1], p[2]);
                    }
                }
                PixelFormat::Bgr24 => {
                    for (o, p) in out.iter_mut().zip(src.chunks_exact(3)) {
                        *o = luma_bt601(p[2], p[1], p[0]);
                    }
                }
                PixelFormat::Rgba32 => {
                    for (o, p) in out.iter_mut().zip(src.chunks_exact(4)) {
                        *o = luma_bt601(p[0], p[1], p[2]);
                    }
                }
                PixelFormat::Bgra32 => {
                    for (o, p) in out.iter_mut().zip(src.chunks_exact(4)) {
                        *o = luma_bt601(p[2], p[1], p[0]);
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_luma_is_the_rounded_bt601_formula() {
        // The float formula rounds the same way except at exact ties, where
        // its binary coefficients fall on either side of .5.
        for r in (0..=255u8).step_by(3) {
            for g in (0..=255u8).step_by(5) {
                for b in 0..=255u8 {
                    let exact = 299 * r as u32 + 587 * g as u32 + 114 * b as u32;
                    let float = 0.299 * r as f64 + 0.587 * g as f64 + 0.114 * b as f64;
                    let got = luma_bt601(r, g, b);
                    if exact % 1000 != 500 {
                        assert_eq!(got, float.round() as u8, "({r}, {g}, {b})");
                    } else {
                        assert_eq!(got as u32, exact / 1000 + 1, "tie ({r}, {g}, {b})");
                    }
                }
            }
        }
        assert_eq!(luma_bt601(255, 255, 255), 255);
        assert_eq!(luma_bt601(0, 0, 0), 0);
        assert_eq!(
            [
                luma_bt601(255, 0, 0),
                luma_bt601(0, 255, 0),
                luma_bt601(0, 0, 255)
            ],
            [76, 150, 29]
        );
    }

    /// A 3x2 frame whose pixel (x, y) has grey level 10 * (y * 3 + x) + 1,
    /// encoded in `format` with `pad` bytes after each row, bottom-up if asked.
    fn frame(format: PixelFormat, pad: usize, bottom_up: bool) -> (FrameLayout, Vec<u8>) {
        let (w, h) = (3usize, 2usize);
        let bpp = format.bytes_per_pixel();
        let stride = w * bpp + pad;
        let mut data = vec![0xEE; stride * h];
        for y in 0..h {
            let row = if bottom_up { h - 1 - y } else { y };
            for x in 0..w {
                let v = (10 * (y * w + x) + 1) as u8;
                let px = &mut data[row * stride + x * bpp..][..bpp];
                match format {
                    PixelFormat::Gray8 => px[0] = v,
                    // Grey colours (r = g = b) have luma v exactly.
                    PixelFormat::Rgb24 | PixelFormat::Bgr24 => px.copy_from_slice(&[v, v, v]),
                    PixelFormat::Rgba32 | PixelFormat::Bgra32 => px.copy_from_slice(&[v, v, v, 7]),
                }
            }
        }
        let stride = stride as i64 * if bottom_up { -1 } else { 1 };
        (
            FrameLayout {
                width: w as u32,
                height: h as u32,
                stride_bytes: stride,
                format,
            },
            data,
        )
    }

    #[test]
    fn every_format_and_row_order_gives_the_same_top_down_grey() {
        let expected = vec![1, 11, 21, 31, 41, 51];
        let mut img = GrayImage::new(0, 0);
        for format in PixelFormat::ALL {
            for pad in [0, 5] {
                for bottom_up in [false, true] {
                    let (layout, data) = frame(format, pad, bottom_up);
                    img.convert_from(&layout, &data).unwrap();
                    assert_eq!((img.width, img.height), (3, 2));
                    assert_eq!(
                        img.pixels, expected,
                        "{format:?} pad {pad} bottom-up {bottom_up}"
                    );
                }
            }
        }
    }

    #[test]
    fn channel_order_is_respected() {
        let mut img = GrayImage::new(0, 0);
        let layout = |format| FrameLayout {
            width: 1,
            height: 1,
            stride_bytes: 4,
            format,
        };
        img.convert_from(&layout(PixelFormat::Rgba32), &[255, 0, 0, 0])
            .unwrap();
        assert_eq!(img.pixels, [76]);
        img.convert_from(&layout(PixelFormat::Bgra32), &[255, 0, 0, 0])
            .unwrap();
        assert_eq!(img.pixels, [29]);
        img.convert_from(&layout(PixelFormat::Rgb24), &[0, 0, 255])
            .unwrap();
        assert_eq!(img.pixels, [29]);
        img.convert_from(&layout(PixelFormat::Bgr24), &[0, 0, 255])
            .unwrap();
        assert_eq!(img.pixels, [76]);
    }

    #[test]
    fn bad_layouts_name_the_argument() {
        let ok = FrameLayout {
            width: 4,
            height: 2,
            stride_bytes: 16,
            format: PixelFormat::Rgba32,
        };
        assert_eq!(ok.byte_len().unwrap(), 32);
        assert_eq!(
            FrameLayout {
                stride_bytes: -20,
                ..ok
            }
            .byte_len()
            .unwrap(),
            36
        );
        let err = |l: FrameLayout| l.byte_len().unwrap_err();
        assert!(err(FrameLayout { width: 0, ..ok }).starts_with("width"));
        assert!(err(FrameLayout { height: 0, ..ok }).starts_with("height"));
        assert!(err(FrameLayout {
            stride_bytes: -15,
            ..ok
        })
        .contains("stride_bytes -15 is smaller than a row"));
        let huge = FrameLayout {
            width: u32::MAX,
            height: u32::MAX,
            stride_bytes: i64::MAX,
            format: PixelFormat::Gray8,
        };
        assert!(err(huge).contains("does not fit in memory"));
        let mut img = GrayImage::new(1, 1);
        let e = img.convert_from(&ok, &[0; 31]).unwrap_err();
        assert!(e.contains("needs 32 bytes"), "{e}");
        assert_eq!(img, GrayImage::new(1, 1));
    }
}
