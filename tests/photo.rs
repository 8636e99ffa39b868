//! Real photographs (JPEG): OpenCV's tutorial photo (every marker is
//! found, refined) and AprilTag's test photos (against AprilTag 3), read
//! through the same JPEG reader as `vrparity detect`.

use nalgebra::Vector2;
use vrparity::camera::read_image;
use vrparity::synth::recall::corner_differences;
use vrparity::vision::{AprilTagSearch, Detector, Dictionary, MarkerDetection, SmallMarkerPass};

#[test]
fn all_six_markers_of_opencvs_tutorial_photo_are_found() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/opencv/singlemarkersoriginal.jpg"
    );
    let image = read_image(path).unwrap();
    let mut detector = Detector::new(Dictionary::Aruco6x6_250).unwrap();
    detector.set_small_marker_pass(SmallMarkerPass::Always);
    let found = detector.detect(&image).unwrap();
    let mut ids: Vec<i32> = found.iter().map(|d| d.id).collect();
    println!(
        "{} x {}: {:?}",
        image.width,
        image.height,
        found
            .iter()
            .map(|d| (d.id, d.edge_refined))
            .collect::<Vec<_>>()
    );
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), 6, "found ids {ids:?}");
    assert!(found.iter().all(|d| d.edge_refined), "{found:?}");
}

/// One photograph of AprilTag's test set (tests/data/apriltag).
struct Photo {
    name: &'static str,
    image: vrparity::camera::GrayImage,
}

const APRILTAG_PHOTOS: [&str; 3] = [
    "33369213973_9d9bb4cc96_c",
    "34085369442_304b6bafd9_c",
    "34139872896_defdb2f8d9_c",
];

fn apriltag_photos() -> Vec<Photo> {
    APRILTAG_PHOTOS
        .iter()
        .map(|name| Photo {
            name,
            image: read_image(format!(
                "{}/tests/data/apriltag/{name}.jpg",
                env!("CARGO_MANIFEST_DIR")
            ))
            .unwrap(),
        })
        .collect()
}

type Tag = (i32, [Vector2<f64>; 4]);

/// AprilTag 3.4.2's expected detections (the `.txt` beside each photo), in
/// OpenCV's corner order and pixel convention, as `AprilTagSearch` gives them.
fn shipped_truth(name: &str) -> Vec<Tag> {
    let path = format!(
        "{}/tests/data/apriltag/{name}.txt",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l
                .replace(['(', ')', ','], " ")
                .split_whitespace()
                .map(|t| t.parse().unwrap())
                .collect();
            assert_eq!(v.len(), 9, "line {l:?}");
            // AprilTag lists top-right, top-left, bottom-left, bottom-right;
            // its top-left pixel's centre is (0.5, 0.5).
            let p = |k: usize| Vector2::new(v[1 + 2 * k] - 0.5, v[2 + 2 * k] - 0.5);
            (v[0] as i32, [p(1), p(0), p(3), p(2)])
        })
        .collect()
}

fn centre(c: &[Vector2<f64>; 4]) -> Vector2<f64> {
    c.iter().sum::<Vector2<f64>>() / 4.0
}

fn shortest_side(c: &[Vector2<f64>; 4]) -> f64 {
    (0..4)
        .map(|k| (c[k] - c[(k + 1) % 4]).norm())
        .fold(f64::INFINITY, f64::min)
}

/// For each reference tag: how far each of our corners is from the
/// reference's same corner (`synth::recall::corner_differences`), or `None`.
fn match_tags(ours: &[MarkerDetection], truth: &[Tag]) -> Vec<Option<[f64; 4]>> {
    let ours: Vec<Tag> = ours.iter().map(|d| (d.id, d.corners_px)).collect();
    truth.iter().map(|t| corner_differences(&ours, t)).collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Real photographs (JPEG, 799×533, small tags on cubes outdoors) with
/// AprilTag 3 as the reference, the way issue 12 measured them: AprilTag 3 at
/// full resolution with edge refinement (`AprilTagSearch`, decimate 1) finds
/// 46 tags. We must find at least 90 % of them, with the same corner order,
/// and our corners within 0.35 px of AprilTag's (median over all corners).
/// Where we find tags AprilTag does not (steep cube faces), they are counted
/// and printed, not judged: no reference exists for them.
#[test]
fn real_photos_match_apriltag_3() {
    let (mut reference, mut found, mut refined, mut extra) = (0, 0, 0, 0);
    let mut diffs = Vec::new();
    let mut reference_search = AprilTagSearch::new(Dictionary::AprilTag36h11).unwrap();
    for photo in apriltag_photos() {
        let mut truth = Vec::new();
        reference_search.detect(&photo.image, None, &mut truth);
        let mut detector = Detector::new(Dictionary::AprilTag36h11).unwrap();
        detector.set_small_marker_pass(SmallMarkerPass::Always);
        let ours = detector.detect(&photo.image).unwrap();
        let matched = match_tags(&ours, &truth);
        for ((id, t), m) in truth.iter().zip(&matched) {
            match m {
                Some(d) => println!(
                    "{}: id {id} side {:.1} px: corners off by {:.3} {:.3} {:.3} {:.3} px",
                    photo.name,
                    shortest_side(t),
                    d[0],
                    d[1],
                    d[2],
                    d[3]
                ),
                None => println!(
                    "{}: id {id} side {:.1} px at {:.0?}: missed",
                    photo.name,
                    shortest_side(t),
                    centre(t)
                ),
            }
        }
        reference += truth.len();
        found += matched.iter().flatten().count();
        diffs.extend(matched.iter().flatten().flatten().copied());
        // Ours the reference has no tag near (a tag AprilTag 3 missed, or a false find).
        extra += ours
            .iter()
            .filter(|d| {
                !truth
                    .iter()
                    .any(|(_, t)| (centre(t) - centre(&d.corners_px)).norm() < shortest_side(t))
            })
            .count();
        refined += ours.iter().filter(|d| d.edge_refined).count();
    }
    let median_px = median(diffs);
    println!(
        "AprilTag 3 (decimate 1) finds {reference}; we find {found} of them \
         (median corner difference {median_px:.3} px) and {extra} it does not; \
         {refined} of ours refined"
    );
    assert!(reference >= 40, "the reference found only {reference} tags");
    assert!(found * 10 >= reference * 9, "found {found} of {reference}");
    assert!(median_px <= 0.35, "median corner difference {median_px} px");
}

/// The same photographs against the detections AprilTag 3.4.2's own test
/// expects (default settings, decimate 2; shipped beside the photos): every
/// tag found. The corner differences are wider (AprilTag's corners from a
/// half-resolution quad search), so only a bound that catches a wrong corner
/// order or pixel convention (half a pixel) is asserted.
#[test]
fn real_photos_hold_every_tag_of_apriltags_own_test() {
    let (mut reference, mut found) = (0, 0);
    let mut diffs = Vec::new();
    for photo in apriltag_photos() {
        let truth = shipped_truth(photo.name);
        let mut detector = Detector::new(Dictionary::AprilTag36h11).unwrap();
        detector.set_small_marker_pass(SmallMarkerPass::Always);
        let ours = detector.detect(&photo.image).unwrap();
        let matched = match_tags(&ours, &truth);
        reference += truth.len();
        found += matched.iter().flatten().count();
        diffs.extend(matched.iter().flatten().flatten().copied());
    }
    let median_px = median(diffs);
    println!(
        "AprilTag 3.4.2's test: {found} of {reference}, median corner difference {median_px:.3} px"
    );
    assert_eq!(reference, 34);
    assert_eq!(found, reference);
    assert!(median_px < 0.5, "median corner difference {median_px} px");
}
