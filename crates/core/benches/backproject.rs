//! Back-projection of a 1032x772 depth image to an oriented, organised cloud (normals from the
//! pixel grid): a bin floor tilted 5° with boxes and a cylinder on it, every pixel valid.

use binpick_core::{CameraIntrinsics, DepthImage, GridNormalOptions, RayTable};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn scene(cam: &CameraIntrinsics) -> DepthImage {
    let (w, h) = (cam.width, cam.height);
    let mut data = vec![0.0f32; (w * h) as usize];
    for v in 0..h {
        for u in 0..w {
            let y = (v as f64 - cam.cy) / cam.fy;
            // Floor: 1.2 m away, tilted 5° about x.
            let t = 5f64.to_radians();
            let mut z = 1.2 / (t.cos() - y * t.sin());
            // Boxes 8 cm tall on a grid.
            if (u / 120 + v / 120) % 2 == 0 && u % 120 > 20 && v % 120 > 20 {
                z -= 0.08;
            }
            // A cylinder lying along x.
            let dy = y * z - 0.1;
            if dy.abs() < 0.05 {
                z = z.min(1.15 - (0.0025 - dy * dy).sqrt());
            }
            data[(v * w + u) as usize] = z as f32;
        }
    }
    DepthImage::new(w, h, data).expect("valid depths")
}

fn bench(c: &mut Criterion) {
    let cam = CameraIntrinsics::new(1100.0, 1100.0, 515.5, 385.5, 1032, 772).expect("camera");
    let depth = scene(&cam);
    let rays = RayTable::new(&cam);
    let opts = GridNormalOptions::default();
    let mut g = c.benchmark_group("backproject_1032x772");
    // Criterion calls this closure once per sample: the buffers live outside it, as they do in
    // a sensor loop, so that only the first call pays for fresh pages.
    let mut buf = binpick_core::depth::CloudBuffers::default();
    g.bench_function("oriented_cloud_reused_buffers", |b| {
        b.iter(|| {
            depth.to_oriented_cloud_into(&rays, &opts, &mut buf).expect("ok");
            black_box(buf.points.len())
        })
    });
    g.bench_function("oriented_cloud_fresh", |b| {
        b.iter(|| black_box(depth.to_oriented_cloud(&rays, &opts).expect("ok").len()))
    });
    g.bench_function("cloud_without_normals", |b| b.iter(|| black_box(depth.to_cloud(&rays).expect("ok").len())));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
