//! The printed look of one marker: a square grid of black and white cells.

/// A square grid of `cells × cells` cells, row-major from the top-left as the
/// marker is seen printed (row 0 = top edge), *including* the black border
/// cells; `true` = white. The whole grid is the marker's outer black square,
/// whose edge length is a scene marker's `size_m`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MarkerPattern {
    pub cells: usize,
    pub bits: Vec<bool>,
}

impl MarkerPattern {
    /// An all-black square, used to validate the renderer's edges.
    pub fn solid_black(cells: usize) -> Self {
        let cells = cells.max(1);
        MarkerPattern {
            cells,
            bits: vec![false; cells * cells],
        }
    }

    /// A pattern from row-major bits (row 0 = top, `true` = white).
    pub fn from_bits(cells: usize, bits: Vec<bool>) -> Result<Self, String> {
        let p = MarkerPattern { cells, bits };
        p.validate()?;
        Ok(p)
    }

    /// Checks the grid is non-empty and has `cells²` bits.
    pub fn validate(&self) -> Result<(), String> {
        if self.cells == 0 {
            return Err("marker pattern has 0 cells per side".into());
        }
        let expected = self.cells.checked_mul(self.cells).ok_or_else(|| {
            format!(
                "marker pattern of {} cells per side is too large",
                self.cells
            )
        })?;
        if self.bits.len() != expected {
            return Err(format!(
                "marker pattern of {0}x{0} cells needs {expected} bits, got {1}",
                self.cells,
                self.bits.len()
            ));
        }
        Ok(())
    }

    /// Whether cell (`col`, `row`) is white; cells outside the grid count as black
    /// so a malformed pattern never reads out of bounds.
    #[inline]
    pub fn is_white(&self, col: usize, row: usize) -> bool {
        col < self.cells
            && row < self.cells
            && self
                .bits
                .get(row * self.cells + col)
                .copied()
                .unwrap_or(false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation() {
        assert!(MarkerPattern::from_bits(0, vec![]).is_err());
        assert!(MarkerPattern::from_bits(2, vec![true; 3]).is_err());
        let p = MarkerPattern::from_bits(2, vec![false, true, false, false]).unwrap();
        assert!(p.is_white(1, 0) && !p.is_white(0, 0) && !p.is_white(1, 1));
        assert!(!p.is_white(5, 0));
        let b = MarkerPattern::solid_black(6);
        assert_eq!(b.bits.len(), 36);
        assert!(b.bits.iter().all(|w| !w));
    }
}
