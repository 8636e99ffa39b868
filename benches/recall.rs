//! Recall per condition and resolution on the recall set (`synth::recall`,
//! issue 12): standard-layout tags (1-cell quiet zone) under dark and
//! cluttered surroundings, blur, noise, JPEG, uneven light and glare, small
//! tags and a hidden corner. Three detectors side by side on the same views:
//!
//! * ours: the plugin's detection path (`FrameProcessor`'s detector: OpenCV 5.1
//!   candidates, our decoder, AprilTag 3's quads as a fallback, our edge
//!   refinement, our second pass);
//! * ours without the AprilTag 3 fallback (what it adds);
//! * stock OpenCV 5.1 `ArucoDetector`, default parameters;
//! * AprilTag 3 (libapriltag, decimate 1, refine_edges).
//!
//! A marker counts as found with the right id and every corner within 1 px of
//! the truth; "wrong" is the right id with a corner further off.
//!
//! `cargo bench --bench recall` (RECALL_VIEWS=n views per cell, default 20;
//! two markers per view). Prints a Markdown table for docs/accuracy.md.

#[path = "common/apriltag.rs"]
mod apriltag;

use apriltag::{AprilTag3, CornerMap};
use nalgebra::Vector2;
use opencv::core::{Mat, Point2f, Vector};
use opencv::objdetect::{self, ArucoDetector};
use opencv::prelude::*;
use vrparity::camera::{read_image, GrayImage};
use vrparity::synth::recall::{
    corner_differences, recall_processor, recall_view, score, RecallCondition, RecallOutcome,
};
use vrparity::vision::{AprilTagSearch, Detector, Dictionary, SmallMarkerPass};

type Found = Vec<(i32, [Vector2<f64>; 4])>;

struct StockOpenCv {
    detector: ArucoDetector,
}

impl StockOpenCv {
    fn new() -> Self {
        let dictionary = objdetect::get_predefined_dictionary(
            objdetect::PredefinedDictionaryType::DICT_APRILTAG_36h11,
        )
        .expect("dictionary");
        let params = objdetect::DetectorParameters::default().expect("parameters");
        let refine = objdetect::RefineParameters::new_def().expect("refine parameters");
        StockOpenCv {
            detector: ArucoDetector::new(&dictionary, &params, refine).expect("ArucoDetector"),
        }
    }

    fn detect(&mut self, image: &GrayImage) -> Found {
        let mat = Mat::new_rows_cols_with_data::<u8>(
            image.height as i32,
            image.width as i32,
            &image.pixels,
        )
        .expect("Mat");
        let mut corners: Vector<Vector<Point2f>> = Vector::new();
        let mut ids: Vector<i32> = Vector::new();
        let mut rejected: Vector<Vector<Point2f>> = Vector::new();
        self.detector
            .detect_markers(&mat, &mut corners, &mut ids, &mut rejected)
            .expect("detectMarkers");
        ids.iter()
            .zip(corners.iter())
            .filter(|(_, q)| q.len() == 4)
            .map(|(id, q)| {
                (
                    id,
                    std::array::from_fn(|k| {
                        let p = q.get(k).unwrap();
                        Vector2::new(p.x as f64, p.y as f64)
                    }),
                )
            })
            .collect()
    }
}

#[derive(Default, Clone)]
struct Tally {
    markers: usize,
    found: [usize; 4],
    wrong: [usize; 4],
    /// Worst corner error of each found marker, px.
    errors: [Vec<f64>; 4],
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// AprilTag's own real test photographs (tests/data/apriltag: JPEG, 799×533,
/// tags of 10–45 px on cubes outdoors) against AprilTag 3 at full resolution
/// (`AprilTagSearch`: decimate 1, refine_edges) as the reference, the way
/// issue 12 measured them: how many of its tags each detector finds, how far
/// their corners are from its corners (median over all corners of the tags
/// found), and how many tags a detector returns that the reference has not.
fn photos(stock: &mut StockOpenCv) {
    let names = [
        "33369213973_9d9bb4cc96_c",
        "34085369442_304b6bafd9_c",
        "34139872896_defdb2f8d9_c",
    ];
    let mut reference = AprilTagSearch::new(Dictionary::AprilTag36h11).expect("AprilTag 3");
    let mut decimate2 = AprilTag3::new(2.0);
    let methods = [
        "ours (refined corners)",
        "ours without AprilTag 3 quads",
        "stock OpenCV 5.1",
        "AprilTag 3, decimate 2 (its default)",
    ];
    let mut found = [0usize; 4];
    let mut extra = [0usize; 4];
    let mut differences: [Vec<f64>; 4] = Default::default();
    let mut total = 0;
    for name in names {
        let path = format!(
            "{}/tests/data/apriltag/{name}.jpg",
            env!("CARGO_MANIFEST_DIR")
        );
        let image = read_image(&path).expect("photo");
        let mut truth = Vec::new();
        reference.detect(&image, None, &mut truth);
        total += truth.len();
        let ours = |apriltag_quads: bool| -> Found {
            let mut d = Detector::new(Dictionary::AprilTag36h11).expect("detector");
            d.set_small_marker_pass(SmallMarkerPass::Always);
            d.set_apriltag_search(apriltag_quads);
            d.detect(&image)
                .expect("detect")
                .into_iter()
                .filter(|d| d.edge_refined)
                .map(|d| (d.id, d.corners_px))
                .collect()
        };
        // AprilTag's order (top-right, top-left, bottom-left, bottom-right of
        // the printed tag) and pixel convention (first pixel's centre at 0.5).
        let at2: Found = decimate2
            .detect_raw(&image)
            .into_iter()
            .map(|(id, p)| {
                let c = std::array::from_fn(|k| {
                    let q = p[(5 - k) % 4];
                    Vector2::new(q[0] - 0.5, q[1] - 0.5)
                });
                (id, c)
            })
            .collect();
        let results: [Found; 4] = [ours(true), ours(false), stock.detect(&image), at2];
        for (k, f) in results.iter().enumerate() {
            for t in &truth {
                if let Some(d) = corner_differences(f, t) {
                    found[k] += 1;
                    differences[k].extend_from_slice(&d);
                }
            }
            let centre = |c: &[Vector2<f64>; 4]| c.iter().sum::<Vector2<f64>>() / 4.0;
            extra[k] += f
                .iter()
                .filter(|(_, c)| {
                    !truth
                        .iter()
                        .any(|(_, t)| (centre(t) - centre(c)).norm() < (t[1] - t[0]).norm())
                })
                .count();
        }
    }
    println!("Real photographs (AprilTag's test set, 3 JPEGs): AprilTag 3 at decimate 1 finds {total} tags");
    println!();
    println!("| detector | of AprilTag 3's {total} | median corner difference | tags it has not |");
    println!("|---|---|---|---|");
    for k in 0..4 {
        println!(
            "| {} | {} | {:.3} px | {} |",
            methods[k],
            found[k],
            median(&differences[k]),
            extra[k]
        );
    }
    println!();
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    // Without --bench (`cargo test --all-targets`): one view per cell at 640x480.
    let full = std::env::args().any(|a| a == "--bench");
    let views: u64 = if full {
        std::env::var("RECALL_VIEWS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(20)
    } else {
        1
    };
    let resolutions: &[(u32, u32)] = if full {
        &[(640, 480), (1280, 720), (1920, 1080)]
    } else {
        &[(640, 480)]
    };
    let mut stock = StockOpenCv::new();
    photos(&mut stock);
    if std::env::var_os("RECALL_PHOTOS_ONLY").is_some() {
        return;
    }
    let mut apriltag = AprilTag3::new(1.0);
    println!(
        "| resolution | condition | markers | ours | ours without AprilTag 3 quads | stock OpenCV 5.1 | AprilTag 3 |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut totals = [Tally::default(), Tally::default()];
    for &(w, h) in resolutions {
        let mut ours = recall_processor(w, h).expect("processor");
        let mut ours_plain = recall_processor(w, h).expect("processor");
        ours_plain.detector_mut().set_apriltag_search(false);
        for condition in RecallCondition::ALL {
            let mut t = Tally::default();
            for seed in 0..views {
                let view = recall_view(condition, w, h, 1000 + seed).expect("view");
                ours.reset();
                ours_plain.reset();
                let refined = |p: &mut vrparity::vision::FrameProcessor| -> Found {
                    p.detector_mut()
                        .detect(&view.image)
                        .expect("detect")
                        .into_iter()
                        .filter(|d| d.edge_refined)
                        .map(|d| (d.id, d.corners_px))
                        .collect()
                };
                let found: [Found; 4] = [
                    refined(&mut ours),
                    refined(&mut ours_plain),
                    stock.detect(&view.image),
                    Vec::new(),
                ];
                let raw = apriltag.detect_raw(&view.image);
                for truth in &view.markers {
                    t.markers += 1;
                    let mapped: Found = raw
                        .iter()
                        .map(|(id, p)| (*id, CornerMap::fit(p, &truth.1).0.apply(p)))
                        .collect();
                    for (k, f) in found.iter().enumerate() {
                        let f = if k == 3 { &mapped } else { f };
                        match score(f, truth) {
                            RecallOutcome::Found(e) => {
                                t.found[k] += 1;
                                t.errors[k].push(e);
                            }
                            RecallOutcome::WrongCorners(_) => t.wrong[k] += 1,
                            RecallOutcome::Missed => {}
                        }
                    }
                }
            }
            let cell = |k: usize| cell(&t, k);
            println!(
                "| {w}x{h} | {condition} | {} | {} | {} | {} | {} |",
                t.markers,
                cell(0),
                cell(1),
                cell(2),
                cell(3)
            );
            let slot = usize::from(condition == RecallCondition::Small);
            if condition.fully_visible() {
                totals[slot].markers += t.markers;
                for k in 0..4 {
                    totals[slot].found[k] += t.found[k];
                    totals[slot].wrong[k] += t.wrong[k];
                    totals[slot].errors[k].extend_from_slice(&t.errors[k]);
                }
            }
            if !full && condition == RecallCondition::Standard {
                assert_eq!(
                    t.found[0], t.markers,
                    "smoke run: ours must find the standard tags"
                );
            }
        }
    }
    for (name, t) in ["all fully visible, >= 20 px", "all 15-30 px"]
        .iter()
        .zip(&totals)
    {
        println!(
            "| all | {name} | {} | {} | {} | {} | {} |",
            t.markers,
            cell(t, 0),
            cell(t, 1),
            cell(t, 2),
            cell(t, 3)
        );
    }
    println!(
        "\nrecall = right id at the marker's place with every corner within 2 px; \
         (n wrong) = right id with a corner further off; [x px] = median worst-corner error of the found"
    );
}

fn cell(t: &Tally, k: usize) -> String {
    let pct = 100.0 * t.found[k] as f64 / t.markers.max(1) as f64;
    let wrong = if t.wrong[k] > 0 {
        format!(" ({} wrong)", t.wrong[k])
    } else {
        String::new()
    };
    format!("{pct:.1} %{wrong} [{:.2} px]", median(&t.errors[k]))
}
