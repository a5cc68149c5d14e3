//! Grasps on simulated bins of gears, checked by exact collision.
//!
//! `cargo run --release -p binpick-grasp --example grasp_eval -- SCENES COUNT [SEED]`
//!
//! Each scene: `binpick-locate` finds the gears in the depth image; binpick plans the
//! sample gripper's (`samples/gripper.toml`) key grasp frames (`samples/gear.grasps.toml`)
//! for every located part; the best feasible grasp of each part is checked with parry
//! (rapier's geometry) for intersection of each convex gripper part — at the planned pose,
//! fingers open — with every gear at its true pose (a triangle mesh) and the bin's slabs.

use std::path::Path;

use binpick_core::{pose_from_rows, Pose, RayTable, Real};
use binpick_grasp::{plan_grasps, GraspScene, GraspsFile, GripperFile, PlanOptions, Shape};
use binpick_locate::{locate, BinModel, LocateOptions, Model, ModelOptions, Scan};
use binpick_sim::physics::to_rapier;
use binpick_sim::scene::{make_bin_scene, BinSceneOptions};
use binpick_sim::shapes::{gear, GearParams};
use rapier3d_f64::glamx::DVec3;
use rapier3d_f64::parry::query::intersection_test;
use rapier3d_f64::parry::shape::{Cuboid, Cylinder, SharedShape, TriMesh};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scenes: usize = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(10);
    let count: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(13);
    let seed0: u64 = args.get(3).and_then(|v| v.parse().ok()).unwrap_or(100);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples");
    let gripper =
        binpick_io::config::read_toml::<GripperFile>(&root.join("gripper.toml")).unwrap().into_gripper().unwrap();
    let kgfs = binpick_io::config::read_toml::<GraspsFile>(&root.join("gear.grasps.toml"))
        .unwrap()
        .into_kgfs(&gripper)
        .unwrap();
    let mesh = gear(&GearParams::default()).unwrap();
    let model = Model::build(&mesh, &ModelOptions::default()).unwrap();
    let tri = TriMesh::new(mesh.vertices().iter().map(|p| DVec3::new(p.x, p.y, p.z)).collect(), mesh.faces().to_vec())
        .unwrap();
    let (mut located, mut with_grasp, mut checked, mut collisions) = (0, 0, 0, 0);
    let mut per_kgf_ms = Vec::new();
    for s in 0..scenes {
        let seed = seed0 + s as u64;
        let scene = make_bin_scene(&BinSceneOptions::new(mesh.clone(), count, seed)).unwrap();
        let bp = scene.truth.bin;
        let t_cam_bin = pose_from_rows(&scene.truth.t_cam_bin).unwrap();
        let bin = BinModel {
            length: bp.length,
            width: bp.width,
            height: bp.height,
            wall_slope: bp.wall_slope,
            margin: 0.004,
            t_cam_bin,
        };
        let scan =
            Scan::from_depth(&scene.frame.depth, &scene.camera, Some(&bin.for_part(&model)), model.spacing()).unwrap();
        let found = locate(&model, &scan, &LocateOptions { seed, ..Default::default() }).unwrap();
        let parts: Vec<Pose> = found.poses.iter().map(|l| l.pose).collect();
        located += parts.len();
        let cloud = scene.frame.depth.to_cloud(&RayTable::new(&scene.camera)).unwrap();
        let mut gs = GraspScene::new(cloud.points().to_vec(), Some((scene.frame.depth.clone(), scene.camera)));
        // The calibrated bin fills the depth the sensor lost on its steep inner walls.
        let slabs: Vec<(binpick_core::Vector3, Pose)> =
            bp.slabs().into_iter().map(|(h, p)| (h, t_cam_bin * p)).collect();
        gs.fill_with_boxes(&slabs);
        let t = std::time::Instant::now();
        let grasps = plan_grasps(&gs, &gripper, &parts, &kgfs, &PlanOptions::default()).unwrap();
        per_kgf_ms.push(t.elapsed().as_secs_f64() * 1e3 / (parts.len() * kgfs.len()).max(1) as Real);
        // Obstacles in the camera frame: every true gear, the bin's slabs.
        let mut obstacles: Vec<(Pose, SharedShape)> = scene
            .truth
            .instances
            .iter()
            .map(|i| (pose_from_rows(&i.pose).unwrap(), SharedShape::new(tri.clone())))
            .collect();
        for (he, pose) in bp.slabs() {
            obstacles.push((t_cam_bin * pose, SharedShape::new(Cuboid::new(DVec3::new(he.x, he.y, he.z)))));
        }
        if std::env::var("VERBOSE").is_ok() {
            for g in grasps.iter().filter(|g| g.part < 3) {
                println!(
                    "   part {} kgf {} feasible {} penalty {:.3} cm³ (collision {:.3}, threat {:.3}) dof {:.2}",
                    g.part,
                    g.kgf,
                    g.feasible,
                    g.penalty * 1e6,
                    g.volumes.collision * 1e6,
                    g.volumes.threat * 1e6,
                    g.dof_values[0]
                );
            }
        }
        if std::env::var("VERBOSE").is_ok() {
            if let Some(g) = grasps.first() {
                let grown = gripper.grown();
                for part in &grown.parts {
                    let single = binpick_grasp::Gripper { parts: vec![part.clone()], ..grown.clone() };
                    let v = binpick_grasp::plan::volumes_camera(
                        &single,
                        g.opening,
                        &g.pose,
                        &scene.frame.depth,
                        &scene.camera,
                    );
                    println!("   {}: collision {:.3} threat {:.3} cm³", part.name, v.collision * 1e6, v.threat * 1e6);
                }
            }
        }
        let mut scene_hits = 0;
        for (p, part_pose) in parts.iter().enumerate() {
            let Some(g) = grasps.iter().find(|g| g.part == p && g.feasible) else {
                if let (true, Some(b)) = (std::env::var("VERBOSE").is_ok(), grasps.iter().find(|g| g.part == p)) {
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
                }
                continue;
            };
            with_grasp += 1;
            checked += 1;
            let hit = gripper.parts.iter().any(|gp| {
                let pose = g.pose * gp.pose_at(g.opening);
                let shape: SharedShape = match gp.shape {
                    Shape::Cuboid { half } => SharedShape::new(Cuboid::new(DVec3::new(half.x, half.y, half.z))),
                    // parry's cylinders lie along y, binpick's along z.
                    Shape::Cylinder { radius, half_height } => SharedShape::new(Cylinder::new(half_height, radius)),
                };
                let pose = match gp.shape {
                    Shape::Cylinder { .. } => {
                        pose * Pose::from_parts(
                            binpick_core::Translation3::identity(),
                            binpick_core::UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
                        )
                    }
                    _ => pose,
                };
                obstacles.iter().enumerate().any(|(k, (op, os))| {
                    let hit = intersection_test(&to_rapier(&pose), shape.as_ref(), &to_rapier(op), os.as_ref())
                        .map(|r| r.intersecting)
                        .unwrap_or(false);
                    if hit && std::env::var("VERBOSE").is_ok() {
                        let depth = rapier3d_f64::parry::query::contact(&to_rapier(&pose), shape.as_ref(), &to_rapier(op), os.as_ref(), 0.0)
                            .ok()
                            .flatten()
                            .map_or(Real::NAN, |c| -c.dist);
                        println!(
                            "   part {p}: {} hits obstacle {k} ({}) by {:.2} mm; planned penalty {:.3} cm³ (collision {:.3}, threat {:.3})",
                            gp.name,
                            if k < scene.truth.instances.len() { "a gear" } else { "the bin" },
                            depth * 1e3,
                            g.penalty * 1e6,
                            g.volumes.collision * 1e6,
                            g.volumes.threat * 1e6
                        );
                    }
                    hit
                })
            });
            if hit {
                scene_hits += 1;
            }
        }
        collisions += scene_hits;
        println!(
            "seed {seed}: {} located, {} with a feasible grasp, {} collide (exact check)",
            parts.len(),
            grasps.iter().filter(|g| g.feasible).map(|g| g.part).collect::<std::collections::BTreeSet<_>>().len(),
            scene_hits
        );
    }
    per_kgf_ms.sort_by(|a, b| a.total_cmp(b));
    println!(
        "\n{scenes} scenes x {count} gears: {located} located, {with_grasp} with a feasible grasp ({:.1} %), {checked} grasps checked, {collisions} collide; median {:.2} ms per KGF (2 threads)",
        100.0 * with_grasp as Real / located.max(1) as Real,
        per_kgf_ms.get(per_kgf_ms.len() / 2).copied().unwrap_or(Real::NAN)
    );
}
