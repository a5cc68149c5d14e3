//! Grasps on simulated bins, checked by exact collision and clearance.
//!
//! `cargo run --release -p binpick-grasp --example grasp_eval -- SCENES COUNT [SEED]`
//!
//! Each scene: `binpick-locate` finds the parts in the depth image; binpick plans the
//! gripper's key grasp frames for every located part; the best feasible grasp of each part is
//! checked with parry (rapier's geometry) against every part at its true pose (a triangle
//! mesh) and the bin's slabs: intersection of each convex gripper part as planned (fingers
//! open, not grown by the margin), and its clearance (the least distance).
//!
//! Environment: `MESH` (any STL/OBJ/PLY; binpick's gear by default) with `MESH_UNIT`
//! (metres per file unit), `GRASPS` (its KGFs; `samples/gear.grasps.toml` by default, `auto`
//! for the frames `propose_kgfs` derives from the mesh),
//! `GRIPPER` (`samples/gripper.toml`), `PILE` (a heap in a bin sized to the part),
//! `METALLIC` (shiny parts: the sensor loses some of their returns), `INCIDENCE` (the steepest
//! face that returns, degrees from the ray; 75 by default), `TRUTH` (plan for the parts at least half visible at their true poses instead of the
//! located ones), `KNOWN=0` (leave out the located parts' own models: space they fill counts
//! as unseen), `VERBOSE`.

use std::path::{Path, PathBuf};

use binpick_core::bin::BIN_MARGIN;
use binpick_core::{pose_from_rows, Pose, RayTable, Real};
use binpick_grasp::{plan_grasps, GraspScene, GraspsFile, GripperFile, PlanOptions, Shape};
use binpick_locate::{locate, LocateOptions, Model, ModelOptions, Scan};
use binpick_sim::physics::to_rapier;
use binpick_sim::scene::{make_bin_scene, BinSceneOptions};
use binpick_sim::shapes::{gear, GearParams};
use rapier3d_f64::glamx::DVec3;
use rapier3d_f64::parry::query::{distance, intersection_test};
use rapier3d_f64::parry::shape::{Cuboid, Cylinder, SharedShape, TriMesh};

fn env<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
}

fn percentile(v: &mut [Real], q: Real) -> Real {
    if v.is_empty() {
        return Real::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as Real * q).round() as usize]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scenes: usize = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(10);
    let count: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(13);
    let seed0: u64 = args.get(3).and_then(|v| v.parse().ok()).unwrap_or(100);
    let verbose = std::env::var("VERBOSE").is_ok();
    let use_truth = std::env::var("TRUTH").is_ok();
    let use_known = std::env::var("KNOWN").map_or(true, |v| v != "0");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples");
    let path = |var: &str, default: &str| std::env::var(var).map_or_else(|_| root.join(default), PathBuf::from);
    let gripper = binpick_io::config::read_toml::<GripperFile>(&path("GRIPPER", "gripper.toml"))
        .expect("gripper")
        .into_gripper()
        .expect("gripper");
    let mesh = match std::env::var("MESH") {
        Ok(p) => binpick_io::mesh::read_mesh_scaled(Path::new(&p), env("MESH_UNIT").unwrap_or(1.0)).expect("mesh"),
        Err(_) => gear(&GearParams::default()).expect("gear"),
    };
    let grasps_file = if std::env::var("GRASPS").is_ok_and(|v| v == "auto") {
        binpick_grasp::propose_kgfs(&mesh, &gripper, &binpick_grasp::ProposeOptions::default()).expect("proposal")
    } else {
        binpick_io::config::read_toml::<GraspsFile>(&path("GRASPS", "gear.grasps.toml")).expect("grasps")
    };
    let kgfs = grasps_file.into_kgfs(&gripper).expect("grasps");
    let model = Model::build(&mesh, &ModelOptions::default()).expect("model");
    let tri = TriMesh::new(mesh.vertices().iter().map(|p| DVec3::new(p.x, p.y, p.z)).collect(), mesh.faces().to_vec())
        .expect("trimesh");
    let (mut planned, mut with_grasp, mut collisions) = (0, 0, 0);
    let mut clearances = Vec::new();
    let (mut per_kgf_ms, mut known_ms) = (Vec::new(), Vec::new());
    for s in 0..scenes {
        let seed = seed0 + s as u64;
        let mut so = if std::env::var("PILE").is_ok() {
            BinSceneOptions::pile_for(mesh.clone(), count, seed)
        } else {
            BinSceneOptions::new(mesh.clone(), count, seed)
        };
        so.metallic = std::env::var("METALLIC").is_ok();
        if let Some(deg) = env::<Real>("INCIDENCE") {
            so.sensor.max_incidence = deg.to_radians();
        }
        let scene = make_bin_scene(&so).expect("scene");
        let bp = scene.truth.bin;
        let t_cam_bin = pose_from_rows(&scene.truth.t_cam_bin).expect("pose");
        let truth: Vec<Pose> = scene.truth.instances.iter().map(|i| pose_from_rows(&i.pose).expect("pose")).collect();
        let parts: Vec<Pose> = if use_truth {
            scene
                .truth
                .instances
                .iter()
                .zip(&truth)
                .filter(|(i, _)| i.visible_fraction >= 0.5)
                .map(|(_, p)| *p)
                .collect()
        } else {
            let bin = model.bin_for_part(&bp.calibrated(t_cam_bin, BIN_MARGIN));
            let scan = Scan::from_depth(&scene.frame.depth, &scene.camera, Some(&bin), model.spacing()).expect("scan");
            let found = locate(&model, &scan, &LocateOptions { seed, ..Default::default() }).expect("locate");
            found.poses.iter().map(|l| l.pose).collect()
        };
        planned += parts.len();
        let cloud = scene.frame.depth.to_cloud(&RayTable::new(&scene.camera)).expect("cloud");
        let mut gs = GraspScene::new(cloud.points().to_vec(), Some((scene.frame.depth.clone(), scene.camera)));
        // The calibrated bin fills the depth the sensor lost on its steep inner walls.
        let slabs: Vec<(binpick_core::Vector3, Pose)> =
            bp.slabs().into_iter().map(|(h, p)| (h, t_cam_bin * p)).collect();
        gs.fill_with_boxes(&slabs);
        let t = std::time::Instant::now();
        if use_known {
            gs.add_known(&mesh, &parts).expect("known parts");
        }
        known_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = std::time::Instant::now();
        let grasps = plan_grasps(&gs, &gripper, &parts, &kgfs, &PlanOptions::default()).expect("plan");
        per_kgf_ms.push(t.elapsed().as_secs_f64() * 1e3 / (parts.len() * kgfs.len()).max(1) as Real);
        // Obstacles in the camera frame: every part at its true pose, the bin's slabs.
        let mut obstacles: Vec<(Pose, SharedShape)> =
            truth.iter().map(|p| (*p, SharedShape::new(tri.clone()))).collect();
        for (he, pose) in &slabs {
            obstacles.push((*pose, SharedShape::new(Cuboid::new(DVec3::new(he.x, he.y, he.z)))));
        }
        let mut scene_hits = 0;
        let mut scene_grasped = 0;
        for (p, part_pose) in parts.iter().enumerate() {
            let Some(g) = grasps.iter().find(|g| g.part == p && g.feasible) else {
                if let (true, Some(b)) = (verbose, grasps.iter().find(|g| g.part == p)) {
                    let c = part_pose.translation.vector;
                    println!(
                        "   part {p} at ({:.0}, {:.0}, {:.0}) mm, axis z {:.2}: no feasible grasp; best {} penalty {:.3} cm³ (collision {:.3}, threat {:.3})",
                        c.x * 1e3,
                        c.y * 1e3,
                        c.z * 1e3,
                        (part_pose.rotation * binpick_core::Vector3::z()).z,
                        kgfs[b.kgf].name,
                        b.penalty * 1e6,
                        b.volumes.collision * 1e6,
                        b.volumes.threat * 1e6
                    );
                    let grown = gripper.grown();
                    for part in &grown.parts {
                        let single = binpick_grasp::Gripper { parts: vec![part.clone()], ..grown.clone() };
                        let v = binpick_grasp::plan::volumes_camera(
                            &single,
                            b.opening,
                            &b.pose,
                            &scene.frame.depth,
                            &scene.camera,
                            gs.known(),
                        );
                        println!(
                            "     {}: collision {:.3} threat {:.3} cm³",
                            part.name,
                            v.collision * 1e6,
                            v.threat * 1e6
                        );
                    }
                }
                continue;
            };
            scene_grasped += 1;
            let mut least = Real::INFINITY;
            let mut hit = false;
            for gp in &gripper.parts {
                let pose = g.pose * gp.pose_at(g.opening);
                let (shape, pose): (SharedShape, Pose) = match gp.shape {
                    Shape::Cuboid { half } => (SharedShape::new(Cuboid::new(DVec3::new(half.x, half.y, half.z))), pose),
                    // parry's cylinders lie along y, binpick's along z.
                    Shape::Cylinder { radius, half_height } => (
                        SharedShape::new(Cylinder::new(half_height, radius)),
                        pose * Pose::from_parts(
                            binpick_core::Translation3::identity(),
                            binpick_core::UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
                        ),
                    ),
                };
                for (k, (op, os)) in obstacles.iter().enumerate() {
                    let (a, b) = (to_rapier(&pose), to_rapier(op));
                    let touching = intersection_test(&a, shape.as_ref(), &b, os.as_ref()).is_ok_and(|r| r.intersecting);
                    let d = if touching {
                        0.0
                    } else {
                        distance(&a, shape.as_ref(), &b, os.as_ref()).map_or(0.0, |r| r.distance)
                    };
                    if touching && verbose {
                        println!(
                            "   part {p}: {} hits obstacle {k} ({}); planned penalty {:.3} cm³ (collision {:.3}, threat {:.3})",
                            gp.name,
                            if k < truth.len() { "a part" } else { "the bin" },
                            g.penalty * 1e6,
                            g.volumes.collision * 1e6,
                            g.volumes.threat * 1e6
                        );
                    }
                    hit |= touching;
                    least = least.min(d);
                }
            }
            clearances.push(least);
            if hit {
                scene_hits += 1;
            }
        }
        with_grasp += scene_grasped;
        collisions += scene_hits;
        println!(
            "seed {seed}: {} {}, {scene_grasped} with a feasible grasp, {scene_hits} collide (exact check)",
            parts.len(),
            if use_truth { "at their true poses" } else { "located" },
        );
    }
    let half_margin = 0.5 * gripper.margin;
    let under = clearances.iter().filter(|&&c| c < half_margin).count();
    let checked = clearances.len();
    let (c05, c50) = (percentile(&mut clearances, 0.05), percentile(&mut clearances, 0.5));
    let least = clearances.first().copied().unwrap_or(Real::NAN);
    println!(
        "\n{} KGFs; {scenes} scenes x {count} parts{}: {planned} planned, {with_grasp} with a feasible grasp ({:.1} %), {collisions} collide; clearance to true parts and bin: least {:.2} mm, 5th percentile {:.2} mm, median {:.2} mm, {under} of {checked} under half the margin ({:.2} mm); median {:.2} ms per KGF (2 threads), known parts {} ({:.1} ms per scene)",
        kgfs.len(),
        if use_truth { " (true poses)" } else { "" },
        100.0 * with_grasp as Real / planned.max(1) as Real,
        least * 1e3,
        c05 * 1e3,
        c50 * 1e3,
        half_margin * 1e3,
        percentile(&mut per_kgf_ms, 0.5),
        if use_known { "on" } else { "off" },
        percentile(&mut known_ms, 0.5)
    );
}
