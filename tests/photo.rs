//! A real photograph (JPEG, from OpenCV's own tutorial): every marker is
//! found, with our refined corners, through the same JPEG reader as
//! `vrparity detect`.

use vrparity::camera::read_image;
use vrparity::vision::{Detector, Dictionary, SmallMarkerPass};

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
