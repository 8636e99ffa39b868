//! Our own bit decoder, for the squares OpenCV found but could not decode.
//!
//! OpenCV reads a candidate's bits after removing the perspective into a
//! small canonical image and thresholding it with one Otsu level for the
//! whole marker. That fails where the light is not even over the marker (a
//! glare spot, a gradient), on small or blurred tags whose cells are 2–3 px,
//! and when its candidate filter keeps the outside of the white quiet zone
//! instead of the black border (a standard 1-cell quiet zone against a darker
//! surround). Here each cell is sampled at its centre through the
//! candidate's homography, and thresholded against a spatially varying model
//! of black and white: a plane fitted to the black border ring and one to the
//! white quiet-zone ring (as AprilTag 3 does). The bits are matched to the
//! dictionary allowing at most [`MAX_CORRECTED_BITS`] errors (and never more
//! than the dictionary's own correction capacity), with the border mostly
//! black: a match is then as safe as OpenCV's own.

use super::{marker_pattern, Dictionary, VisionError};
use crate::camera::GrayImage;
use crate::geometry::homography_of_square;
use nalgebra::{Matrix3, Vector2, Vector3};

type V2 = Vector2<f64>;

/// Most bit errors a decoded code may have (AprilTag 3's default for 36h11
/// is 2; OpenCV allows up to 60 % of the dictionary's correction capacity).
pub const MAX_CORRECTED_BITS: u32 = 2;
/// Most border cells that may read white (glare, blur into the quiet zone).
const MAX_BORDER_ERRORS: usize = 2;
/// Least white-minus-black difference at the marker, grey levels.
const MIN_CONTRAST: f64 = 12.0;

/// Every marker code of a dictionary in its four rotations.
pub(crate) struct CodeBook {
    /// Data bits per side.
    bits: usize,
    /// `(code, id, rotation)`: code bit `r·bits + c` is data cell (row r, col c)
    /// of the pattern turned `rotation` quarter turns clockwise, 1 = white.
    codes: Vec<(u64, i32, usize)>,
    max_errors: u32,
}

impl CodeBook {
    pub(crate) fn new(dictionary: Dictionary) -> Result<CodeBook, VisionError> {
        let bits = dictionary.bits();
        let cells = dictionary.cells();
        let mut codes = Vec::with_capacity(4 * dictionary.count());
        for id in 0..dictionary.count() as i32 {
            let pattern = marker_pattern(dictionary, id).map_err(VisionError::InvalidInput)?;
            for rotation in 0..4 {
                let mut code = 0u64;
                for r in 0..bits {
                    for c in 0..bits {
                        // Cell (r, c) of the pattern turned clockwise k times
                        // holds cell rot⁻¹(r, c) of the printed one.
                        let (mut pr, mut pc) = (r + 1, c + 1);
                        for _ in 0..rotation {
                            let (nr, nc) = (cells - 1 - pc, pr);
                            pr = nr;
                            pc = nc;
                        }
                        if pattern.is_white(pc, pr) {
                            code |= 1 << (r * bits + c);
                        }
                    }
                }
                codes.push((code, id, rotation));
            }
        }
        let min_distance = min_distance(&codes, bits);
        Ok(CodeBook {
            bits,
            codes,
            max_errors: MAX_CORRECTED_BITS.min(min_distance.saturating_sub(1) / 2),
        })
    }

    /// The id and rotation whose code is nearest to `code`, within the allowed errors.
    fn lookup(&self, code: u64) -> Option<(i32, usize)> {
        let mut best: Option<(u32, i32, usize)> = None;
        for &(c, id, rot) in &self.codes {
            let d = (c ^ code).count_ones();
            if d <= self.max_errors && best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, id, rot));
            }
        }
        best.map(|(_, id, rot)| (id, rot))
    }
}

/// The least Hamming distance between two different markers' codes, or a
/// marker and a rotation of itself (what error correction must respect).
fn min_distance(codes: &[(u64, i32, usize)], bits: usize) -> u32 {
    let mut best = (bits * bits) as u32;
    for &(a, ida, _) in codes.iter().filter(|c| c.2 == 0) {
        for &(b, idb, rb) in codes {
            if !(ida == idb && rb == 0) {
                best = best.min((a ^ b).count_ones());
            }
        }
    }
    best
}

/// How a candidate quad relates to the marker: its black square, or the
/// outside of its one-cell white quiet zone (what OpenCV's candidate filter
/// keeps when something darker touches the quiet zone).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum QuadIs {
    BlackSquare,
    QuietZone,
}

/// Decodes the square seen at `quad` (any corner first, clockwise in the
/// image): the marker id and its black square's corners in OpenCV order
/// (top-left, top-right, bottom-right, bottom-left as printed). Tries the
/// quad as the black square, then as the outside of the quiet zone.
pub(crate) fn decode_quad(
    book: &CodeBook,
    image: &GrayImage,
    quad: &[V2; 4],
) -> Option<(i32, [V2; 4])> {
    [QuadIs::BlackSquare, QuadIs::QuietZone]
        .into_iter()
        .find_map(|is| decode_as(book, image, quad, is))
}

fn decode_as(
    book: &CodeBook,
    image: &GrayImage,
    quad: &[V2; 4],
    is: QuadIs,
) -> Option<(i32, [V2; 4])> {
    let n = book.bits + 2;
    // Grid coordinates: the black square spans [0, n]² (s right, t down).
    let span = match is {
        QuadIs::BlackSquare => (0.0, n as f64),
        QuadIs::QuietZone => (-1.0, n as f64 + 1.0),
    };
    let h = homography_of_square(quad, 1.0)?;
    let to_image = |s: f64, t: f64| -> Option<V2> {
        let x = 2.0 * (s - span.0) / (span.1 - span.0) - 1.0;
        let y = 1.0 - 2.0 * (t - span.0) / (span.1 - span.0);
        apply(&h, x, y)
    };
    // The smallest cell must span a pixel or so, or there is nothing to read.
    let c0 = to_image(0.0, 0.0)?;
    let c1 = to_image(n as f64, 0.0)?;
    let c3 = to_image(0.0, n as f64)?;
    if (c1 - c0).norm().min((c3 - c0).norm()) < 1.2 * n as f64 {
        return None;
    }
    // Mean of a 3×3 pattern in the cell's central half: robust to noise,
    // away from the blurred cell edges.
    let cell = |i: isize, j: isize| -> Option<f64> {
        let mut acc = 0.0;
        for dy in [-0.2, 0.0, 0.2] {
            for dx in [-0.2, 0.0, 0.2] {
                let p = to_image(i as f64 + 0.5 + dx, j as f64 + 0.5 + dy)?;
                acc += super::refine::sample(image, p)?;
            }
        }
        Some(acc / 9.0)
    };
    let ni = n as isize;
    // Black model from the border ring, white from the quiet-zone ring.
    let mut black = PlaneFit::default();
    let mut white = PlaneFit::default();
    for k in 0..ni - 1 {
        for (i, j) in [(k, 0), (ni - 1, k), (ni - 1 - k, ni - 1), (0, ni - 1 - k)] {
            black.add(i as f64, j as f64, cell(i, j)?);
        }
    }
    for k in -1..ni {
        for (i, j) in [(k, -1), (ni, k), (ni - 1 - k, ni), (-1, ni - 1 - k)] {
            white.add(i as f64, j as f64, cell(i, j)?);
        }
    }
    let (black, white) = (black.solve()?, white.solve()?);
    let mid = (n as f64 - 1.0) / 2.0;
    if !(eval(&white, mid, mid) - eval(&black, mid, mid) >= MIN_CONTRAST) {
        return None;
    }
    let threshold = |i: isize, j: isize| {
        0.5 * (eval(&black, i as f64, j as f64) + eval(&white, i as f64, j as f64))
    };
    let mut border_errors = 0;
    for k in 0..ni - 1 {
        for (i, j) in [(k, 0), (ni - 1, k), (ni - 1 - k, ni - 1), (0, ni - 1 - k)] {
            if cell(i, j)? > threshold(i, j) {
                border_errors += 1;
            }
        }
    }
    if border_errors > MAX_BORDER_ERRORS {
        return None;
    }
    let bits = book.bits;
    let mut code = 0u64;
    for r in 0..bits {
        for c in 0..bits {
            let (i, j) = (c as isize + 1, r as isize + 1);
            if cell(i, j)? > threshold(i, j) {
                code |= 1 << (r * bits + c);
            }
        }
    }
    let (id, rotation) = book.lookup(code)?;
    // The black square's corners as seen, first at the grid's (0, 0); the
    // pattern read turned `rotation` times clockwise puts the printed
    // top-left at seen corner `rotation`.
    let seen = [
        to_image(0.0, 0.0)?,
        to_image(n as f64, 0.0)?,
        to_image(n as f64, n as f64)?,
        to_image(0.0, n as f64)?,
    ];
    Some((id, std::array::from_fn(|k| seen[(k + rotation) % 4])))
}

fn apply(h: &Matrix3<f64>, x: f64, y: f64) -> Option<V2> {
    let p = h * Vector3::new(x, y, 1.0);
    (p.z.abs() > 1e-12).then(|| V2::new(p.x / p.z, p.y / p.z))
}

fn eval(plane: &Vector3<f64>, s: f64, t: f64) -> f64 {
    plane.x + plane.y * s + plane.z * t
}

/// Least-squares plane `v = a + b·s + c·t` over cell values.
#[derive(Default)]
struct PlaneFit {
    ata: Matrix3<f64>,
    atb: Vector3<f64>,
}

impl PlaneFit {
    fn add(&mut self, s: f64, t: f64, v: f64) {
        let a = Vector3::new(1.0, s, t);
        self.ata += a * a.transpose();
        self.atb += a * v;
    }

    fn solve(&self) -> Option<Vector3<f64>> {
        self.ata
            .lu()
            .solve(&self.atb)
            .filter(|p| p.iter().all(|v| v.is_finite()))
    }
}
