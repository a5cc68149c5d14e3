//! Bin scene folders: complete, consistent with their ground truth, reproducible.

use binpick_sim::scene::{make_bin_scene, write_bin_scene, BinSceneOptions};
use binpick_sim::shapes::BinParams;

#[test]
fn same_seed_same_scene_byte_for_byte() {
    let part = binpick_core::Mesh::cuboid(binpick_core::Vector3::new(0.03, 0.02, 0.01));
    let mut o = BinSceneOptions::new(part.clone(), 6, 11);
    o.camera = binpick_core::CameraIntrinsics::new(330.0, 330.0, 171.5, 128.5, 344, 258).unwrap();
    o.bin = BinParams { length: 0.25, width: 0.2, height: 0.1, ..Default::default() };
    o.camera_height = 0.6;
    let dirs = [tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap()];
    for d in &dirs {
        let s = make_bin_scene(&o).unwrap();
        write_bin_scene(d.path(), &s, &part, 0.0001).unwrap();
    }
    let names = ["depth.png", "intensity.png", "image.png", "camera.json", "cloud.ply", "truth.json", "part.stl"];
    for n in names {
        let a = std::fs::read(dirs[0].path().join(n)).unwrap();
        let b = std::fs::read(dirs[1].path().join(n)).unwrap();
        assert!(a == b, "{n} differs between two runs with the same seed");
    }
    // The truth lists every part, and visible parts have pixels in the render.
    let s = make_bin_scene(&o).unwrap();
    assert_eq!(s.truth.instances.len(), 6);
    for inst in &s.truth.instances {
        assert!((0.0..=1.0).contains(&inst.visible_fraction));
        assert_eq!(inst.visible_pixels, s.render.count(inst.id));
    }
    assert!(s.truth.instances.iter().any(|i| i.visible_fraction > 0.9), "someone lies on top");
    // The written depth is the render plus sensor effects: away from edges, within noise.
    let read = binpick_io::depth::read_depth(&dirs[0].path().join("depth.png"), 0.0001).unwrap();
    let (mut close, mut valid) = (0, 0);
    for (i, d) in read.data().iter().enumerate() {
        if *d > 0.0 && s.render.instance[i] < 6 {
            valid += 1;
            close += ((*d as f64 - s.render.depth[i]).abs() < 0.002) as usize;
        }
    }
    assert!(valid > 500 && close as f64 > 0.9 * valid as f64, "{close} of {valid}");
}
