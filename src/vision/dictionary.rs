//! The OpenCV predefined marker dictionaries, named as in DESIGN §7
//! (OpenCV's name without the `DICT_` prefix), and their bit patterns.

use super::MarkerPattern;
use super::VisionError;
use opencv::core::Mat;
use opencv::objdetect::{self, PredefinedDictionaryType as Cv};
use opencv::prelude::*;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::str::FromStr;

/// Every OpenCV predefined dictionary. The default is `APRILTAG_36h11`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Dictionary {
    Aruco4x4_50,
    Aruco4x4_100,
    Aruco4x4_250,
    Aruco4x4_1000,
    Aruco5x5_50,
    Aruco5x5_100,
    Aruco5x5_250,
    Aruco5x5_1000,
    Aruco6x6_50,
    Aruco6x6_100,
    Aruco6x6_250,
    Aruco6x6_1000,
    Aruco7x7_50,
    Aruco7x7_100,
    Aruco7x7_250,
    Aruco7x7_1000,
    /// Minimum Hamming distance 0: a few markers (e.g. id 1023) read the same
    /// when turned, so their corner order is undefined. Prefer another dictionary.
    ArucoOriginal,
    AprilTag16h5,
    AprilTag25h9,
    AprilTag36h10,
    #[default]
    AprilTag36h11,
}

impl Dictionary {
    /// All dictionaries, in OpenCV's enum order.
    pub const ALL: [Dictionary; 21] = [
        Dictionary::Aruco4x4_50,
        Dictionary::Aruco4x4_100,
        Dictionary::Aruco4x4_250,
        Dictionary::Aruco4x4_1000,
        Dictionary::Aruco5x5_50,
        Dictionary::Aruco5x5_100,
        Dictionary::Aruco5x5_250,
        Dictionary::Aruco5x5_1000,
        Dictionary::Aruco6x6_50,
        Dictionary::Aruco6x6_100,
        Dictionary::Aruco6x6_250,
        Dictionary::Aruco6x6_1000,
        Dictionary::Aruco7x7_50,
        Dictionary::Aruco7x7_100,
        Dictionary::Aruco7x7_250,
        Dictionary::Aruco7x7_1000,
        Dictionary::ArucoOriginal,
        Dictionary::AprilTag16h5,
        Dictionary::AprilTag25h9,
        Dictionary::AprilTag36h10,
        Dictionary::AprilTag36h11,
    ];

    /// The OpenCV name without `DICT_`, e.g. `"APRILTAG_36h11"`, `"4X4_50"`.
    pub fn name(self) -> &'static str {
        use Dictionary::*;
        match self {
            Aruco4x4_50 => "4X4_50",
            Aruco4x4_100 => "4X4_100",
            Aruco4x4_250 => "4X4_250",
            Aruco4x4_1000 => "4X4_1000",
            Aruco5x5_50 => "5X5_50",
            Aruco5x5_100 => "5X5_100",
            Aruco5x5_250 => "5X5_250",
            Aruco5x5_1000 => "5X5_1000",
            Aruco6x6_50 => "6X6_50",
            Aruco6x6_100 => "6X6_100",
            Aruco6x6_250 => "6X6_250",
            Aruco6x6_1000 => "6X6_1000",
            Aruco7x7_50 => "7X7_50",
            Aruco7x7_100 => "7X7_100",
            Aruco7x7_250 => "7X7_250",
            Aruco7x7_1000 => "7X7_1000",
            ArucoOriginal => "ARUCO_ORIGINAL",
            AprilTag16h5 => "APRILTAG_16h5",
            AprilTag25h9 => "APRILTAG_25h9",
            AprilTag36h10 => "APRILTAG_36h10",
            AprilTag36h11 => "APRILTAG_36h11",
        }
    }

    /// Data bits per side, without the black border (4 for `4X4_50`, 6 for `APRILTAG_36h11`).
    pub fn bits(self) -> usize {
        use Dictionary::*;
        match self {
            Aruco4x4_50 | Aruco4x4_100 | Aruco4x4_250 | Aruco4x4_1000 | AprilTag16h5 => 4,
            Aruco5x5_50 | Aruco5x5_100 | Aruco5x5_250 | Aruco5x5_1000 | AprilTag25h9
            | ArucoOriginal => 5,
            Aruco6x6_50 | Aruco6x6_100 | Aruco6x6_250 | Aruco6x6_1000 | AprilTag36h10
            | AprilTag36h11 => 6,
            Aruco7x7_50 | Aruco7x7_100 | Aruco7x7_250 | Aruco7x7_1000 => 7,
        }
    }

    /// Cells per side of the printed black square: the data bits plus a one-cell border.
    pub fn cells(self) -> usize {
        self.bits() + 2
    }

    /// Number of markers (valid ids are `0..count`).
    pub fn count(self) -> usize {
        use Dictionary::*;
        match self {
            Aruco4x4_50 | Aruco5x5_50 | Aruco6x6_50 | Aruco7x7_50 => 50,
            Aruco4x4_100 | Aruco5x5_100 | Aruco6x6_100 | Aruco7x7_100 => 100,
            Aruco4x4_250 | Aruco5x5_250 | Aruco6x6_250 | Aruco7x7_250 => 250,
            Aruco4x4_1000 | Aruco5x5_1000 | Aruco6x6_1000 | Aruco7x7_1000 => 1000,
            ArucoOriginal => 1024,
            AprilTag16h5 => 30,
            AprilTag25h9 => 35,
            AprilTag36h10 => 2320,
            AprilTag36h11 => 587,
        }
    }

    fn opencv_name(self) -> Cv {
        use Dictionary::*;
        match self {
            Aruco4x4_50 => Cv::DICT_4X4_50,
            Aruco4x4_100 => Cv::DICT_4X4_100,
            Aruco4x4_250 => Cv::DICT_4X4_250,
            Aruco4x4_1000 => Cv::DICT_4X4_1000,
            Aruco5x5_50 => Cv::DICT_5X5_50,
            Aruco5x5_100 => Cv::DICT_5X5_100,
            Aruco5x5_250 => Cv::DICT_5X5_250,
            Aruco5x5_1000 => Cv::DICT_5X5_1000,
            Aruco6x6_50 => Cv::DICT_6X6_50,
            Aruco6x6_100 => Cv::DICT_6X6_100,
            Aruco6x6_250 => Cv::DICT_6X6_250,
            Aruco6x6_1000 => Cv::DICT_6X6_1000,
            Aruco7x7_50 => Cv::DICT_7X7_50,
            Aruco7x7_100 => Cv::DICT_7X7_100,
            Aruco7x7_250 => Cv::DICT_7X7_250,
            Aruco7x7_1000 => Cv::DICT_7X7_1000,
            ArucoOriginal => Cv::DICT_ARUCO_ORIGINAL,
            AprilTag16h5 => Cv::DICT_APRILTAG_16h5,
            AprilTag25h9 => Cv::DICT_APRILTAG_25h9,
            AprilTag36h10 => Cv::DICT_APRILTAG_36h10,
            AprilTag36h11 => Cv::DICT_APRILTAG_36h11,
        }
    }

    /// The OpenCV dictionary object.
    pub(crate) fn opencv(self) -> Result<objdetect::Dictionary, VisionError> {
        objdetect::get_predefined_dictionary(self.opencv_name())
            .map_err(|e| VisionError::opencv("get_predefined_dictionary", e))
    }

    /// An error unless `id` names a marker of this dictionary.
    pub fn check_id(self, id: i32) -> Result<(), VisionError> {
        if id < 0 || id as usize >= self.count() {
            return Err(VisionError::InvalidInput(format!(
                "marker id {id} is not in dictionary {self} (valid ids 0..={})",
                self.count() - 1
            )));
        }
        Ok(())
    }
}

impl fmt::Display for Dictionary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Dictionary {
    type Err = String;

    /// Accepts the OpenCV name with or without `DICT_`; letter case is ignored
    /// so `apriltag_36h11` works too.
    fn from_str(s: &str) -> Result<Self, String> {
        let trimmed = s.trim();
        let upper = trimmed.to_ascii_uppercase();
        let bare = upper.strip_prefix("DICT_").unwrap_or(&upper);
        Dictionary::ALL
            .iter()
            .copied()
            .find(|d| d.name().to_ascii_uppercase() == bare)
            .ok_or_else(|| {
                let valid: Vec<&str> = Dictionary::ALL.iter().map(|d| d.name()).collect();
                format!(
                    "unknown marker dictionary \"{trimmed}\"; valid dictionaries: {}",
                    valid.join(", ")
                )
            })
    }
}

impl Serialize for Dictionary {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Dictionary {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// The printed bit grid of marker `id`, black border included, row-major from
/// the top-left as printed, `true` = white.
pub fn marker_pattern(dict: Dictionary, id: i32) -> Result<MarkerPattern, String> {
    dict.check_id(id).map_err(|e| e.to_string())?;
    let cells = dict.cells();
    let cv_dict = dict.opencv().map_err(|e| e.to_string())?;
    let mut img = Mat::default();
    // One pixel per cell: OpenCV copies its tiny marker image unscaled.
    cv_dict
        .generate_image_marker(id, cells as i32, &mut img, 1)
        .map_err(|e| format!("OpenCV generate_image_marker({dict}, {id}) failed: {e}"))?;
    if img.rows() != cells as i32 || img.cols() != cells as i32 {
        return Err(format!(
            "OpenCV drew a {}x{} marker for {dict}, expected {cells}x{cells}",
            img.cols(),
            img.rows()
        ));
    }
    let data = img
        .data_bytes()
        .map_err(|e| format!("OpenCV marker image not readable: {e}"))?;
    let bits: Vec<bool> = data.iter().map(|&v| v > 127).collect();
    Ok(MarkerPattern { cells, bits })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_roundtrip_and_default() {
        for d in Dictionary::ALL {
            assert_eq!(d.name().parse::<Dictionary>().unwrap(), d);
            let json = serde_json::to_string(&d).unwrap();
            assert_eq!(json, format!("\"{}\"", d.name()));
            assert_eq!(serde_json::from_str::<Dictionary>(&json).unwrap(), d);
        }
        assert_eq!(Dictionary::default().to_string(), "APRILTAG_36h11");
        assert_eq!(
            "DICT_4X4_50".parse::<Dictionary>().unwrap(),
            Dictionary::Aruco4x4_50
        );
        let err = "5X5_51".parse::<Dictionary>().unwrap_err();
        assert!(
            err.contains("5X5_51") && err.contains("APRILTAG_36h11") && err.contains("7X7_1000")
        );
        assert!(serde_json::from_str::<Dictionary>("\"nope\"").is_err());
    }

    #[test]
    fn all_is_in_opencv_enum_order() {
        // The C ABI's VRP_DICTIONARY_* values are indices into ALL.
        for (i, d) in Dictionary::ALL.iter().enumerate() {
            assert_eq!(d.opencv_name() as usize, i, "{d}");
        }
    }

    #[test]
    fn counts_and_sizes_match_opencv() {
        for d in Dictionary::ALL {
            let cv = d.opencv().unwrap();
            assert_eq!(cv.marker_size() as usize, d.bits(), "{d}");
            assert_eq!(cv.bytes_list().rows() as usize, d.count(), "{d}");
        }
    }

    #[test]
    fn pattern_has_black_border_and_differs_between_ids() {
        for d in Dictionary::ALL {
            let a = marker_pattern(d, 0).unwrap();
            let b = marker_pattern(d, 1).unwrap();
            let n = a.cells;
            assert_eq!(n, d.cells());
            assert_eq!(a.bits.len(), n * n);
            for i in 0..n {
                for (r, c) in [(0, i), (n - 1, i), (i, 0), (i, n - 1)] {
                    assert!(!a.bits[r * n + c], "{d}: border cell ({r},{c}) is white");
                }
            }
            assert_ne!(a.bits, b.bits, "{d}");
            assert!(a.bits.iter().any(|&w| w), "{d}: no white bit");
        }
        assert!(marker_pattern(Dictionary::AprilTag16h5, 30).is_err());
        assert!(marker_pattern(Dictionary::AprilTag16h5, -1).is_err());
    }
}
