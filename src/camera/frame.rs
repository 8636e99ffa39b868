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

/// [`luma_bt601`] without the division, for the per-frame conversion: the
/// same value for every input (checked exhaustively by the tests).
///
/// `s / 1000 == (s / 8) / 125`, and `s / 8 <= 31_937` for every rounded sum
/// `s <= 255_500`; over that range `t / 125 == (t * 33_555) >> 22` (33_555 is
/// `2^22 / 125` rounded up, and its excess `33_555 * 125 - 2^22 = 71` times
/// 31_937 stays below `2^22`). A multiply and two shifts vectorise; a division
/// does not.
#[inline(always)]
fn luma_bt601_fast(r: u8, g: u8, b: u8) -> u8 {
    luma_of_rounded_sum(299 * r as u32 + 587 * g as u32 + 114 * b as u32 + 500)
}

/// `s / 1000` for `s <= 255_500` (see [`luma_bt601_fast`]).
#[inline(always)]
fn luma_of_rounded_sum(s: u32) -> u8 {
    (((s >> 3) * 33_555) >> 22) as u8
}

/// Grey of one row of 4-byte pixels with red at byte `RED` (0 for RGBA,
/// 2 for BGRA), green at 1 and blue at `2 - RED`; alpha ignored.
#[inline(always)]
fn luma_row_4<const RED: usize>(out: &mut [u8], src: &[u8]) {
    for (o, p) in out.iter_mut().zip(src.chunks_exact(4)) {
        *o = luma_bt601_fast(p[RED], p[1], p[2 - RED]);
    }
}

/// Grey of one row of 3-byte pixels, red at byte `RED` (0 for RGB24, 2 for BGR24).
#[inline(always)]
fn luma_row_3<const RED: usize>(out: &mut [u8], src: &[u8]) {
    for (o, p) in out.iter_mut().zip(src.chunks_exact(3)) {
        *o = luma_bt601_fast(p[RED], p[1], p[2 - RED]);
    }
}

/// Applies `row(out, src)` to every image row, top-down, taking the source
/// rows in memory order or reversed (negative stride). `data` holds at least
/// `layout.byte_len()` bytes and `pixels` `width * height`.
#[inline(always)]
fn for_each_row(
    layout: &FrameLayout,
    data: &[u8],
    pixels: &mut [u8],
    row: impl Fn(&mut [u8], &[u8]),
) {
    let (w, h) = (layout.width as usize, layout.height as usize);
    let stride = layout.stride_bytes.unsigned_abs() as usize;
    let row_len = w * layout.format.bytes_per_pixel();
    for (y, out) in pixels.chunks_exact_mut(w).enumerate() {
        let memory_row = if layout.stride_bytes < 0 {
            h - 1 - y
        } else {
            y
        };
        let start = memory_row * stride;
        row(out, &data[start..start + row_len]);
    }
}

/// The conversion loops, written so that LLVM vectorises them; inlined into
/// each of the instruction-set variants below.
#[inline(always)]
fn convert_rows(layout: &FrameLayout, data: &[u8], pixels: &mut [u8]) {
    match layout.format {
        PixelFormat::Gray8 => for_each_row(layout, data, pixels, |o, s| o.copy_from_slice(s)),
        PixelFormat::Rgb24 => for_each_row(layout, data, pixels, luma_row_3::<0>),
        PixelFormat::Bgr24 => for_each_row(layout, data, pixels, luma_row_3::<2>),
        PixelFormat::Rgba32 => for_each_row(layout, data, pixels, luma_row_4::<0>),
        PixelFormat::Bgra32 => for_each_row(layout, data, pixels, luma_row_4::<2>),
    }
}

/// The baseline build (SSE2 on x86-64, NEON on aarch64).
#[inline(never)]
fn convert_rows_portable(layout: &FrameLayout, data: &[u8], pixels: &mut [u8]) {
    convert_rows(layout, data, pixels)
}

/// The AVX2 variant: RGBA32/BGRA32 rows with explicit intrinsics
/// ([`luma_row_4_avx2`]), the other formats with the portable loops compiled
/// for AVX2. Without AVX2, x86-64 has no cheap byte shuffle and LLVM gathers
/// the channels one byte at a time; even with it, the autovectorised loop
/// (32-bit multiplies) took 1.7x a memcpy.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn convert_rows_avx2(layout: &FrameLayout, data: &[u8], pixels: &mut [u8]) {
    match layout.format {
        // SAFETY (both): the caller guarantees AVX2.
        PixelFormat::Rgba32 => for_each_row(layout, data, pixels, |o, s| unsafe {
            luma_row_4_avx2::<0>(o, s)
        }),
        PixelFormat::Bgra32 => for_each_row(layout, data, pixels, |o, s| unsafe {
            luma_row_4_avx2::<2>(o, s)
        }),
        _ => convert_rows(layout, data, pixels),
    }
}

/// [`luma_row_4`] with AVX2 intrinsics, 16 pixels per step: the pixel words
/// are masked into 16-bit (red, blue) and (green, alpha) pairs, so two
/// `vpmaddwd` give the weighted sum; `>> 3` packs it into 16 bits, where one
/// `vpmulhuw` and a shift do the division (as [`luma_of_rounded_sum`]).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn luma_row_4_avx2<const RED: usize>(out: &mut [u8], src: &[u8]) {
    use std::arch::x86_64::*;
    let n = out.len().min(src.len() / 4);
    // Low 16 bits of a masked word hold byte 0, high 16 bits byte 2.
    let (weight_byte0, weight_byte2) = if RED == 0 { (299, 114) } else { (114, 299) };
    let weights_rb = _mm256_set1_epi32((weight_byte2 << 16) | weight_byte0);
    let weights_ga = _mm256_set1_epi32(587);
    let mask = _mm256_set1_epi32(0x00FF_00FF);
    let round = _mm256_set1_epi32(500);
    let magic = _mm256_set1_epi16(33_555u16 as i16);
    // After the two in-lane packs, 4-pixel groups sit in dwords 0, 4, 1, 5.
    let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    let sum = |p: __m256i| {
        let rb = _mm256_madd_epi16(_mm256_and_si256(p, mask), weights_rb);
        let ga = _mm256_madd_epi16(_mm256_and_si256(_mm256_srli_epi32(p, 8), mask), weights_ga);
        _mm256_srli_epi32(_mm256_add_epi32(_mm256_add_epi32(rb, ga), round), 3)
    };
    let mut i = 0;
    while i + 16 <= n {
        // SAFETY: pixels i..i + 16 are in `src` (4 bytes each) and `out`.
        unsafe {
            let p0 = _mm256_loadu_si256(src.as_ptr().add(4 * i) as *const __m256i);
            let p1 = _mm256_loadu_si256(src.as_ptr().add(4 * i + 32) as *const __m256i);
            // <= 31_937: fits u16 without saturating.
            let t = _mm256_packus_epi32(sum(p0), sum(p1));
            let y = _mm256_srli_epi16(_mm256_mulhi_epu16(t, magic), 6);
            let bytes = _mm256_permutevar8x32_epi32(_mm256_packus_epi16(y, y), order);
            _mm_storeu_si128(
                out.as_mut_ptr().add(i) as *mut __m128i,
                _mm256_castsi256_si128(bytes),
            );
        }
        i += 16;
    }
    for (o, p) in out[i..n].iter_mut().zip(src[4 * i..].chunks_exact(4)) {
        *o = luma_bt601_fast(p[RED], p[1], p[2 - RED]);
    }
}

/// A whole-frame conversion loop (one instruction-set variant).
#[cfg(test)]
type ConvertRows = fn(&FrameLayout, &[u8], &mut [u8]);

/// The variants the tests compare; the first one is what `convert_from` uses
/// on this CPU.
#[cfg(test)]
fn available_variants() -> Vec<(&'static str, ConvertRows)> {
    let mut v: Vec<(&'static str, ConvertRows)> = Vec::new();
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected just above.
        v.push(("avx2", |l, d, p| unsafe { convert_rows_avx2(l, d, p) }));
    }
    v.push(("portable", convert_rows_portable));
    v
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
        self.width = layout.width;
        self.height = layout.height;
        // A no-op for a pooled buffer of the right size.
        self.pixels
            .resize(layout.width as usize * layout.height as usize, 0);
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 was detected just above (a cached atomic load).
            unsafe { convert_rows_avx2(layout, data, &mut self.pixels) };
            return Ok(());
        }
        convert_rows_portable(layout, data, &mut self.pixels);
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

    #[test]
    fn luma_without_division_is_exact_for_every_rounded_sum() {
        // Every value 299 R + 587 G + 114 B + 500 can take, and the rest of
        // the range up to the maximum.
        for s in 0..=255_000 + 500u32 {
            assert_eq!(luma_of_rounded_sum(s) as u32, s / 1000, "sum {s}");
        }
    }

    /// (layout, data) encoding `colours` (r, g, b, a) in `format`, one row per
    /// `width` colours, rows bottom-up if asked, `pad` bytes after each row.
    fn encode(
        colours: &[[u8; 4]],
        width: usize,
        format: PixelFormat,
        pad: usize,
        bottom_up: bool,
    ) -> (FrameLayout, Vec<u8>) {
        let height = colours.len() / width;
        let bpp = format.bytes_per_pixel();
        let stride = width * bpp + pad;
        let mut data = vec![0x5Au8; stride * height];
        for (i, &[r, g, b, a]) in colours.iter().enumerate() {
            let (x, y) = (i % width, i / width);
            let row = if bottom_up { height - 1 - y } else { y };
            let px = &mut data[row * stride + x * bpp..][..bpp];
            match format {
                PixelFormat::Gray8 => px[0] = r,
                PixelFormat::Rgb24 => px.copy_from_slice(&[r, g, b]),
                PixelFormat::Bgr24 => px.copy_from_slice(&[b, g, r]),
                PixelFormat::Rgba32 => px.copy_from_slice(&[r, g, b, a]),
                PixelFormat::Bgra32 => px.copy_from_slice(&[b, g, r, a]),
            }
        }
        let layout = FrameLayout {
            width: width as u32,
            height: height as u32,
            stride_bytes: stride as i64 * if bottom_up { -1 } else { 1 },
            format,
        };
        (layout, data)
    }

    fn expected_grey(colours: &[[u8; 4]], format: PixelFormat) -> Vec<u8> {
        colours
            .iter()
            .map(|&[r, g, b, _]| match format {
                PixelFormat::Gray8 => r,
                _ => luma_bt601(r, g, b),
            })
            .collect()
    }

    #[test]
    fn every_variant_gives_the_exact_luma_of_every_colour() {
        let variants = available_variants();
        // All 2^24 colours: one 256x256 frame of (g, b) per red level.
        let mut grey = vec![0u8; 256 * 256];
        for format in [
            PixelFormat::Rgba32,
            PixelFormat::Bgra32,
            PixelFormat::Rgb24,
            PixelFormat::Bgr24,
        ] {
            for r in 0..=255u8 {
                let colours: Vec<[u8; 4]> = (0..256 * 256)
                    .map(|i| [r, (i >> 8) as u8, i as u8, r ^ 0xA5])
                    .collect();
                let (layout, data) = encode(&colours, 256, format, 0, false);
                let expected = expected_grey(&colours, format);
                for (name, convert) in &variants {
                    grey.fill(0);
                    convert(&layout, &data, &mut grey);
                    assert!(grey == expected, "{name} {format:?} red {r}");
                }
            }
        }
    }

    #[test]
    fn every_variant_handles_odd_widths_strides_and_row_orders() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let variants = available_variants();
        for (width, height) in [(1, 1), (7, 3), (33, 5), (101, 9), (640, 4)] {
            let colours: Vec<[u8; 4]> = (0..width * height).map(|_| rng.gen()).collect();
            for format in PixelFormat::ALL {
                let expected = expected_grey(&colours, format);
                for pad in [0, 3] {
                    for bottom_up in [false, true] {
                        let (layout, data) = encode(&colours, width, format, pad, bottom_up);
                        for (name, convert) in &variants {
                            let mut grey = vec![0u8; width * height];
                            convert(&layout, &data, &mut grey);
                            assert_eq!(
                                grey, expected,
                                "{name} {format:?} {width}x{height} pad {pad} bottom-up {bottom_up}"
                            );
                        }
                        let mut img = GrayImage::new(0, 0);
                        img.convert_from(&layout, &data).unwrap();
                        assert_eq!(img.pixels, expected, "convert_from {format:?}");
                    }
                }
            }
        }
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
