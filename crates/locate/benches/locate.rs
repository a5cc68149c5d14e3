//! Localisation benches: model build, scan preparation and the search on a simulated bin of
//! 13 gears (1032x772 depth, the default sensor).

use binpick_core::{bin::BIN_MARGIN, pose_from_rows};
use binpick_locate::{locate, LocateOptions, Model, ModelOptions, Scan};
use binpick_sim::scene::{make_bin_scene, BinSceneOptions};
use binpick_sim::shapes::{gear, GearParams};
use criterion::{criterion_group, criterion_main, Criterion};

fn benches(c: &mut Criterion) {
    let mesh = gear(&GearParams::default()).unwrap();
    // A finer gear for the 50k-triangle build target.
    let fine = gear(&GearParams { teeth: 32, root_segments: 64, ..Default::default() }).unwrap();
    assert!(fine.faces().len() >= 50_000, "{} triangles", fine.faces().len());
    let mut g = c.benchmark_group("model");
    g.sample_size(10);
    g.bench_function("build gear 2.9k triangles", |b| {
        b.iter(|| Model::build(&mesh, &ModelOptions::default()).unwrap())
    });
    g.bench_function(format!("build gear {}k triangles", fine.faces().len() / 1000), |b| {
        b.iter(|| Model::build(&fine, &ModelOptions::default()).unwrap())
    });
    g.finish();

    let model = Model::build(&mesh, &ModelOptions::default()).unwrap();
    let scene = make_bin_scene(&BinSceneOptions::new(mesh.clone(), 13, 100)).unwrap();
    let bp = scene.truth.bin;
    let bin = bp.calibrated(pose_from_rows(&scene.truth.t_cam_bin).unwrap(), BIN_MARGIN);
    let mut g = c.benchmark_group("locate 13 gears");
    g.sample_size(10);
    g.bench_function("scan from depth", |b| {
        b.iter(|| Scan::from_depth(&scene.frame.depth, &scene.camera, Some(&bin), &model).unwrap())
    });
    let scan = Scan::from_depth(&scene.frame.depth, &scene.camera, Some(&bin), &model).unwrap();
    g.bench_function("first pose", |b| {
        b.iter(|| locate(&model, &scan, &LocateOptions { max_parts: 1, ..Default::default() }).unwrap())
    });
    g.bench_function("all parts", |b| b.iter(|| locate(&model, &scan, &LocateOptions::default()).unwrap()));
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
