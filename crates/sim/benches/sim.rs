//! The simulator's speed targets: render a 1032x772 depth image of a 30-part bin (parts of
//! >= 10k triangles), and settle 30 parts in a bin.

use std::hint::black_box;

use binpick_sim::physics::{settle_in_bin, DropOptions};
use binpick_sim::render::{render_into, RenderBuffers, RenderItem, RenderOptions};
use binpick_sim::scene::{camera_above, default_camera};
use binpick_sim::shapes::{piston, BinParams, PistonParams};
use criterion::{criterion_group, criterion_main, Criterion};

fn bench(c: &mut Criterion) {
    // 1024 segments: 12 288 triangles per piston.
    let params = PistonParams { segments: 1024, ..Default::default() };
    let part = piston(&params).expect("piston");
    assert!(part.faces().len() >= 10_000);
    let bin = BinParams::default();
    let opts = DropOptions { count: 30, seed: 3, collider: params.collider(), ..Default::default() };
    let settled = settle_in_bin(&part, &bin, &opts).expect("settle");
    let cam = default_camera();
    let t_cam_world = camera_above(1.1).inverse();
    let bin_mesh = bin.mesh();
    let mut items: Vec<RenderItem> = settled
        .poses
        .iter()
        .enumerate()
        .map(|(i, p)| RenderItem { mesh: &part, pose: t_cam_world * p, id: i as u32 })
        .collect();
    items.push(RenderItem { mesh: &bin_mesh, pose: t_cam_world, id: 1000 });
    let ro = RenderOptions::default();
    // Buffers reused across frames, as a scene generator does; only the first pays for pages.
    let mut buf = RenderBuffers::new(&cam);
    c.bench_function("render_depth_1032x772_30_pistons_10k_tris", |b| {
        b.iter(|| {
            buf.clear();
            for item in &items {
                render_into(&cam, item, &ro, &mut buf);
            }
            black_box(buf.depth[0])
        })
    });
    let mut g = c.benchmark_group("settle");
    g.sample_size(10);
    g.bench_function("settle_30_pistons", |b| {
        b.iter(|| black_box(settle_in_bin(&part, &bin, &opts).expect("settle").time))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
