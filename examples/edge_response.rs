//! Draws docs/images/edge-response.png: how far each pixel across an edge
//! along the pixel columns is from a camera's response (the blur, then the
//! pixel's area), with the renderer's blur after the area integration (before
//! session 12) and before it (now, `synth::view`), over the edge's sub-pixel
//! phase.
//!
//!     cargo run --release --example edge_response [-- out.png]

use nalgebra::Vector3;
use plotters::prelude::*;
use vrparity::geometry::{CameraIntrinsics, Pose};
use vrparity::report::Canvas;
use vrparity::synth::{edge_pixel_dark_fraction, MarkerPattern, Scene, SceneMarker};

const SIGMA: f64 = 0.8;
const ROW: usize = 10;

/// A black half-plane right of column `edge` (px), white to its left.
fn half_plane(edge: f64, blur: f64) -> Scene {
    let cam = CameraIntrinsics::ideal(40, 20, 500.0);
    let mut scene = Scene::new(cam);
    let (z, size) = (1.0, 10.0);
    let left = (edge - cam.cx) / cam.fx * z;
    scene.markers.push(SceneMarker::new(
        MarkerPattern::solid_black(1),
        size,
        Pose::from_translation(Vector3::new(left + size / 2.0, 0.0, z)),
    ));
    scene.blur_sigma_px = blur;
    scene
}

/// The renderer's former order: the exact area coverage, then a sampled Gaussian.
fn blurred_after(levels: &[f32], width: usize) -> Vec<f64> {
    let r = (4.0 * SIGMA).ceil() as isize;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-((i * i) as f64) / (2.0 * SIGMA * SIGMA)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    let row = &levels[ROW * width..(ROW + 1) * width];
    (0..width as isize)
        .map(|x| {
            (-r..=r)
                .map(|i| {
                    let xi = (x + i).clamp(0, width as isize - 1) as usize;
                    k[(i + r) as usize] / sum * row[xi] as f64
                })
                .sum()
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "docs/images/edge-response.png".into());
    plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        include_bytes!("../src/report/fonts/DejaVuSans.ttf"),
    )
    .map_err(|_| "font")?;
    let (mut before, mut now) = (Vec::new(), Vec::new());
    let (mut worst_before, mut worst_now) = (0.0f64, 0.0f64);
    for p in 0..50 {
        let edge = 20.0 + p as f64 / 50.0;
        let sharp = half_plane(edge, 0.0);
        let scene = half_plane(edge, SIGMA);
        let (black, white) = (scene.exposure.grey(0.0), scene.exposure.grey(1.0));
        let w = scene.intrinsics.width as usize;
        let after = blurred_after(&sharp.render_levels(), w);
        let levels = scene.render_levels();
        for n in 15..26 {
            let x = n as f64;
            let camera = edge_pixel_dark_fraction(x, edge, SIGMA);
            let dark = |v: f64| (white - v) / (white - black);
            let e_before = 100.0 * (dark(after[n]) - camera);
            let e_now = 100.0 * (dark(levels[ROW * w + n] as f64) - camera);
            worst_before = worst_before.max(e_before.abs());
            worst_now = worst_now.max(e_now.abs());
            before.push((x - edge, e_before));
            now.push((x - edge, e_now));
        }
    }
    println!(
        "worst pixel off the camera's response: {worst_before:.2} % of the contrast (blur after integration), {worst_now:.2} % (before)"
    );
    let (w, h) = (1000u32, 520u32);
    let mut canvas = Canvas::new(w, h);
    {
        let root = BitMapBackend::with_buffer(&mut canvas.pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("Rendered edge against a camera's response (blur σ {SIGMA} px, edge along the pixel columns)"),
                ("sans-serif", 20),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(-5.5f64..5.5, -3.2f64..3.2)?;
        chart
            .configure_mesh()
            .x_desc("pixel centre − edge (px)")
            .y_desc("rendered − camera (% of the contrast)")
            .label_style(("sans-serif", 15))
            .draw()?;
        let red = RGBColor(215, 40, 40);
        let blue = RGBColor(40, 90, 220);
        chart
            .draw_series(before.iter().map(|&p| Circle::new(p, 3, red.filled())))?
            .label("blur after the pixel's area (the renderer until session 12)")
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, red.filled()));
        chart
            .draw_series(now.iter().map(|&p| Circle::new(p, 3, blue.filled())))?
            .label("blur before it, on a 3× finer grid (now; a camera's order)")
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, blue.filled()));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
        root.present()?;
    }
    std::fs::write(&out, canvas.to_png()?)?;
    println!("wrote {out}");
    Ok(())
}
