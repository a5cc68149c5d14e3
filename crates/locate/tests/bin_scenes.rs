//! Localisation against ground truth on simulated bins of gears (binpick-sim).

use binpick_core::{bin::BIN_MARGIN, pose_from_rows, CalibratedBin, DepthImage, Mesh, Point3, PointCloud, Pose, Real};
use binpick_locate::eval::match_poses;
use binpick_locate::{locate, LocateOptions, Model, ModelOptions, Scan};
use binpick_sim::scene::{make_bin_scene, BinScene, BinSceneOptions};
use binpick_sim::sensor::DepthSensorModel;
use binpick_sim::shapes::{gear, GearParams};

fn gear_mesh() -> Mesh {
    gear(&GearParams::default()).unwrap()
}

fn model() -> Model {
    Model::build(&gear_mesh(), &ModelOptions::default()).unwrap()
}

fn bin_of(scene: &BinScene) -> CalibratedBin {
    scene.truth.bin.calibrated(pose_from_rows(&scene.truth.t_cam_bin).unwrap(), BIN_MARGIN)
}

fn truth(scene: &BinScene) -> Vec<Pose> {
    scene.truth.instances.iter().map(|i| pose_from_rows(&i.pose).unwrap()).collect()
}

struct Outcome {
    top1: bool,
    found: usize,
    eligible: usize,
    returned: usize,
    wrong: usize,
    errors: Vec<Real>,
}

fn run(model: &Model, scene: &BinScene, scan: &Scan, seed: u64) -> Outcome {
    let r = locate(model, scan, &LocateOptions { seed, ..Default::default() }).unwrap();
    let poses: Vec<Pose> = r.poses.iter().map(|l| l.pose).collect();
    let t = truth(scene);
    let m = match_poses(model, &poses, &t, 0.1 * model.diameter());
    let mut o = Outcome {
        top1: m.matched.first().is_some_and(|x| x.is_some()),
        found: 0,
        eligible: 0,
        returned: poses.len(),
        wrong: m.matched.iter().filter(|x| x.is_none()).count(),
        errors: Vec::new(),
    };
    for (k, inst) in scene.truth.instances.iter().enumerate() {
        if inst.visible_fraction >= 0.5 {
            o.eligible += 1;
            o.found += m.matched.contains(&Some(k)) as usize;
        }
    }
    for (p, mk) in poses.iter().zip(&m.matched) {
        if let Some(k) = mk {
            o.errors.push((p.translation.vector - t[*k].translation.vector).norm());
        }
    }
    o
}

fn depth_scan(model: &Model, scene: &BinScene) -> Scan {
    Scan::from_depth(&scene.frame.depth, &scene.camera, Some(&bin_of(scene)), model).unwrap()
}

fn mean(v: &[Real]) -> Real {
    v.iter().sum::<Real>() / v.len().max(1) as Real
}

#[test]
fn noise_free_scans_are_recovered_exactly() {
    let model = model();
    let mut o = BinSceneOptions::new(gear_mesh(), 6, 11);
    o.sensor = DepthSensorModel::ideal();
    let scene = make_bin_scene(&o).unwrap();
    let r = run(&model, &scene, &depth_scan(&model, &scene), 1);
    assert!(r.top1);
    assert_eq!(r.found, r.eligible, "found {} of {}", r.found, r.eligible);
    assert_eq!(r.wrong, 0);
    // Sub-millimetre without noise: the residual is the sampling of model and scan.
    assert!(mean(&r.errors) < 0.0005, "mean translation error {:.3} mm", mean(&r.errors) * 1e3);
    assert!(r.errors.iter().all(|&e| e < 0.0015), "{:?}", r.errors);
}

#[test]
fn a_bin_of_thirteen_gears_with_sensor_noise() {
    let model = model();
    let scene = make_bin_scene(&BinSceneOptions::new(gear_mesh(), 13, 100)).unwrap();
    let r = run(&model, &scene, &depth_scan(&model, &scene), 100);
    assert!(r.top1);
    assert!(r.found as Real >= 0.9 * r.eligible as Real, "found {} of {}", r.found, r.eligible);
    assert!(r.wrong as Real <= 0.05 * r.returned as Real, "{} of {} wrong", r.wrong, r.returned);
    assert!(mean(&r.errors) < 0.001, "mean translation error {:.3} mm", mean(&r.errors) * 1e3);
}

#[test]
fn noise_sweep() {
    // The default sensor has 0.3 mm at 1 m; three and six times that still find most parts.
    let model = model();
    for (sigma, min_recall) in [(0.0009, 0.85), (0.0018, 0.6)] {
        let mut o = BinSceneOptions::new(gear_mesh(), 10, 21);
        o.sensor.noise_sigma_1m = sigma;
        let scene = make_bin_scene(&o).unwrap();
        let r = run(&model, &scene, &depth_scan(&model, &scene), 3);
        let recall = r.found as Real / r.eligible as Real;
        assert!(r.top1, "σ {sigma}: top-1 wrong");
        assert!(recall >= min_recall, "σ {sigma}: recall {recall:.2}");
        assert_eq!(r.wrong, 0, "σ {sigma}: {} wrong", r.wrong);
    }
}

#[test]
fn occlusion_in_a_pile() {
    // Twenty gears in a bin a quarter of the default's floor: they pile up and hide each other.
    let model = model();
    let mut o = BinSceneOptions::new(gear_mesh(), 20, 31);
    o.bin.length = 0.3;
    o.bin.width = 0.2;
    let scene = make_bin_scene(&o).unwrap();
    let occluded = scene.truth.instances.iter().filter(|i| i.visible_fraction < 0.9).count();
    assert!(occluded >= 3, "the pile should hide parts ({occluded} occluded)");
    let r = run(&model, &scene, &depth_scan(&model, &scene), 5);
    assert!(r.top1);
    assert!(r.found as Real >= 0.8 * r.eligible as Real, "found {} of {}", r.found, r.eligible);
    assert_eq!(r.wrong, 0);
}

#[test]
fn unorganised_clouds_are_located_too() {
    let model = model();
    let scene = make_bin_scene(&BinSceneOptions::new(gear_mesh(), 8, 41)).unwrap();
    let rays = binpick_core::RayTable::new(&scene.camera);
    // Points only: the normals come from the cloud itself (kNN PCA).
    let cloud = scene.frame.depth.to_cloud(&rays).unwrap();
    let scan = Scan::from_cloud(&PointCloud::new(cloud.points().to_vec()), Some(&bin_of(&scene)), &model, 12).unwrap();
    let r = run(&model, &scene, &scan, 7);
    assert!(r.top1);
    assert!(r.found as Real >= 0.8 * r.eligible as Real, "found {} of {}", r.found, r.eligible);
    assert_eq!(r.wrong, 0);
}

#[test]
fn empty_and_partless_scans_give_no_poses() {
    let model = model();
    let cam = binpick_sim::scene::default_camera();
    let empty = DepthImage::empty(cam.width, cam.height);
    let scan = Scan::from_depth(&empty, &cam, None, model.spacing()).unwrap();
    assert!(locate(&model, &scan, &LocateOptions::default()).unwrap().poses.is_empty());
    // An empty bin: every point is bin, nothing is left to match.
    let o = BinSceneOptions::new(gear_mesh(), 1, 51);
    let scene = make_bin_scene(&o).unwrap();
    let mut depth = scene.frame.depth.clone();
    // Erase the one gear (no return where it was).
    for v in 0..depth.height() {
        for u in 0..depth.width() {
            let i = (v * depth.width() + u) as usize;
            if scene.render.instance[i] == 0 {
                depth.set(u, v, 0.0).unwrap();
            }
        }
    }
    let scan = Scan::from_depth(&depth, &scene.camera, Some(&bin_of(&scene)), &model).unwrap();
    let r = locate(&model, &scan, &LocateOptions::default()).unwrap();
    assert!(r.poses.is_empty(), "{} poses in an empty bin", r.poses.len());
    // A plane alone (no bin given) matches nothing either: a gear is not a plane.
    let plane: Vec<Point3> = (0..40_000)
        .map(|i| Point3::new((i % 200) as Real * 0.002 - 0.2, (i / 200) as Real * 0.002 - 0.2, 1.0))
        .collect();
    let scan = Scan::from_cloud(&PointCloud::new(plane), None, model.spacing(), 12).unwrap();
    let r = locate(&model, &scan, &LocateOptions::default()).unwrap();
    assert!(r.poses.is_empty(), "{} poses on a plane", r.poses.len());
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let model = model();
    let nan = PointCloud::new(vec![Point3::new(Real::NAN, 0.0, 1.0); 10]);
    assert!(Scan::from_cloud(&nan, None, model.spacing(), 12).is_err());
    assert!(Scan::from_cloud(&PointCloud::new(vec![]), None, model.spacing(), 12).is_ok_and(|s| locate(
        &model,
        &s,
        &LocateOptions::default()
    )
    .unwrap()
    .poses
    .is_empty()));
    assert!(Scan::from_cloud(&PointCloud::new(vec![]), None, 0.0, 12).is_err());
    let scan = Scan::from_cloud(&PointCloud::new(vec![Point3::new(0.0, 0.0, 1.0)]), None, 0.003, 12).unwrap();
    assert!(locate(&model, &scan, &LocateOptions { max_parts: 0, ..Default::default() }).is_err());
    assert!(locate(&model, &scan, &LocateOptions { min_quality: Real::NAN, ..Default::default() }).is_err());
}

#[test]
fn same_seed_same_poses_on_any_thread_count() {
    let model = model();
    let scene = make_bin_scene(&BinSceneOptions::new(gear_mesh(), 6, 61)).unwrap();
    let scan = depth_scan(&model, &scene);
    let o = LocateOptions { seed: 9, ..Default::default() };
    let a = locate(&model, &scan, &o).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let b = pool.install(|| locate(&model, &scan, &o).unwrap());
    assert_eq!(a.poses, b.poses);
}

#[test]
fn tripoles_on_depth_edges_find_the_parts_too() {
    let model = model();
    assert!(model.tripole_count() > 10_000);
    let scene = make_bin_scene(&BinSceneOptions::new(gear_mesh(), 8, 71)).unwrap();
    let scan = depth_scan(&model, &scene);
    assert!(scan.edge_points().len() > 100);
    let o = LocateOptions { mode: binpick_locate::SearchMode::Tripole, seed: 2, ..Default::default() };
    let r = locate(&model, &scan, &o).unwrap();
    let poses: Vec<Pose> = r.poses.iter().map(|l| l.pose).collect();
    let m = match_poses(&model, &poses, &truth(&scene), 0.1 * model.diameter());
    let eligible = scene.truth.instances.iter().filter(|i| i.visible_fraction >= 0.5).count();
    let found = m.matched.iter().filter(|x| x.is_some()).count();
    assert!(m.matched.first().is_some_and(|x| x.is_some()));
    assert!(found as Real >= 0.8 * eligible as Real, "found {found} of {eligible}");
    assert_eq!(found, poses.len(), "wrong poses");
}

/// Spread gears are equally complete and lie at one depth: their confidences and depths move
/// with the seed and the noise, so the picking order breaks those ties by the place in the view
/// (measured with `locate_eval SEEDS=4` on 5 scenes of 30: the top pose the same part for every
/// seed in 5/5, 1/5 when ranked by confidence and then depth alone).
#[test]
fn the_top_pose_is_the_same_part_for_every_seed() {
    let model = model();
    let mut stable = 0;
    for scene_seed in [100, 101, 102] {
        let scene = make_bin_scene(&BinSceneOptions::new(gear_mesh(), 30, scene_seed)).unwrap();
        let scan = depth_scan(&model, &scene);
        let t = truth(&scene);
        let tops: Vec<Option<usize>> = (0..3)
            .map(|seed| {
                let r = locate(&model, &scan, &LocateOptions { seed, ..Default::default() }).unwrap();
                let top = r.poses.first().map(|l| l.pose);
                top.and_then(|p| match_poses(&model, &[p], &t, 0.1 * model.diameter()).matched[0])
            })
            .collect();
        eprintln!("scene {scene_seed}: top poses {tops:?}");
        assert!(tops.iter().all(|t| t.is_some()), "scene {scene_seed}: a top pose is wrong: {tops:?}");
        stable += tops.iter().all(|t| *t == tops[0]) as usize;
    }
    assert_eq!(stable, 3, "the top pose changed with the seed in {} of 3 scenes", 3 - stable);
}
