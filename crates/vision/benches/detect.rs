//! The ellipse detector, one thread, on simulated conveyor images: 8 pistons (4 lying), three
//! bars across them, noise σ 8, blur σ 1; at 1024x768 and at the paper's 1264x1234.

use binpick_core::CameraIntrinsics;
use binpick_sim::conveyor::{make_conveyor_scene, ConveyorOptions};
use binpick_vision::{detect_ellipses, DetectOptions, EllipseDetector};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn image(width: u32, height: u32) -> image::GrayImage {
    let mut o = ConveyorOptions::new(8, 4, 42);
    o.occluders = 3;
    o.camera =
        CameraIntrinsics::new(1200.0, 1200.0, (width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0, width, height)
            .expect("camera");
    make_conveyor_scene(&o).expect("scene").image
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("detect_ellipses");
    let o = DetectOptions::default();
    for (w, h) in [(1024, 768), (1264, 1234)] {
        let img = image(w, h);
        // A camera loop keeps its detector (and its buffers) from frame to frame.
        let mut detector = EllipseDetector::new(o).expect("options");
        g.bench_function(format!("conveyor_{w}x{h}"), |b| {
            b.iter(|| black_box(detector.detect(&img).expect("detect").ellipses.len()))
        });
        g.bench_function(format!("conveyor_{w}x{h}_fresh_buffers"), |b| {
            b.iter(|| black_box(detect_ellipses(&img, &o).expect("detect").ellipses.len()))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
