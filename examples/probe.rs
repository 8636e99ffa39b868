use vrparity::camera::GrayImage;
use vrparity::synth::session::{Scenario, SimSession};
use vrparity::vision::FrameProcessor;
fn main() {
    let mut sim = SimSession::new(Scenario::Still, 1280, 720, 1).unwrap();
    let c = sim.rig.config.clone();
    let mut p = FrameProcessor::new(
        sim.dictionary,
        sim.scene.intrinsics,
        c.table_marker,
        c.head_marker,
    )
    .unwrap();
    let mut img = GrayImage::new(1280, 720);
    for i in 0..10 {
        sim.render_frame(i, &mut img);
        let o = p.process(&img).unwrap();
        let tt = sim.scene.camera_from_marker(0);
        let th = sim.scene.camera_from_marker(1);
        let ct = sim.scene.marker_corners_px(0).unwrap();
        for m in &o.markers {
            let (truth, cs) = if m.detection.id == 0 {
                (tt, ct)
            } else {
                (th, sim.scene.marker_corners_px(1).unwrap())
            };
            let ce: Vec<String> = m
                .detection
                .corners_px
                .iter()
                .zip(cs.iter())
                .map(|(a, b)| format!("{:+.3},{:+.3}", a.x - b.x, a.y - b.y))
                .collect();
            if let Some(pose) = m.pose {
                let alt = pose
                    .alternative_camera_from_marker
                    .map(|a| a.angle_to(&truth).to_degrees());
                println!(
                    "id {} rot err {:.2}° alt {:?} pos err {:.1} mm amb {} corners {:?}",
                    m.detection.id,
                    pose.camera_from_marker.angle_to(&truth).to_degrees(),
                    alt,
                    (pose.camera_from_marker.translation - truth.translation).norm() * 1e3,
                    pose.ambiguous,
                    ce
                );
            }
        }
    }
}
