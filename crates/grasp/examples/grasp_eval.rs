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
//! `GRIPPER` (`samples/gripper.toml`; several, comma-separated, for a cell that changes
//! tools: a part counts as grasped by the first that has a feasible grasp for it, and with
//! several `GRASPS` must be `auto`), `PILE` (a heap in a bin sized to the part),
//! `METALLIC` (shiny parts: the sensor loses some of their returns), `INCIDENCE` (the steepest
//! face that returns, degrees from the ray; 75 by default), `TRUTH` (plan for the parts at least half visible at their true poses instead of the
//! located ones), `KNOWN=0` (leave out the located parts' own models: space they fill counts
//! as unseen), `DENSITY` (what the planner is told the parts weigh, kg/m³: 2700 by default,
//! the simulator's; 0 plans without their weight), `VERBOSE`.
//!
//! A suction gripper (`GRIPPER=samples/suction.toml`) touches the part it picks: its check is
//! against every other part and the bin at the grasp pose, and against the picked part with
//! the cup backed off by the seal's flatness (what the bellows take up); the seal on the true
//! part is the lip's points cast along the approach onto the true parts (nearly all on the
//! picked one, within the flatness of the lip's plane); the hold is the statics of the part
//! (density 2700 kg/m³) on the lip at its true pose: the holding force at least
//! [`binpick_grasp::HOLD_SAFETY`] × [`binpick_grasp::suction_load`] (its weight × (1 + arm /
//! lip radius), the arm from the cup's axis to the part's centre of mass across the vertical),
//! the rule the planner applies to the located pose.

use std::path::{Path, PathBuf};

use binpick_core::bin::BIN_MARGIN;
use binpick_core::{pose_from_rows, Pose, RayTable, Real};
use binpick_grasp::{plan_grasps, GraspScene, GraspsFile, GripperFile, PlanOptions, Shape};
use binpick_locate::{locate, LocateOptions, Model, ModelOptions, Scan};
use binpick_sim::physics::to_rapier;
use binpick_sim::scene::{make_bin_scene, BinSceneOptions};
use binpick_sim::shapes::{gear, GearParams};
use rapier3d_f64::glamx::DVec3;
use rapier3d_f64::parry::query::{distance, intersection_test, Ray};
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
    let gripper_paths: Vec<PathBuf> = std::env::var("GRIPPER")
        .map_or_else(|_| vec![root.join("gripper.toml")], |v| v.split(',').map(PathBuf::from).collect());
    let grippers: Vec<binpick_grasp::Gripper> = gripper_paths
        .iter()
        .map(|p| binpick_io::config::read_toml::<GripperFile>(p).expect("gripper").into_gripper().expect("gripper"))
        .collect();
    let mesh = match std::env::var("MESH") {
        Ok(p) => binpick_io::mesh::read_mesh_scaled(Path::new(&p), env("MESH_UNIT").unwrap_or(1.0)).expect("mesh"),
        Err(_) => gear(&GearParams::default()).expect("gear"),
    };
    let auto = std::env::var("GRASPS").is_ok_and(|v| v == "auto");
    assert!(auto || grippers.len() == 1, "several grippers need GRASPS=auto");
    // The grippers with frames for the part, and their files' names (a cup too wide for every
    // face, or inside jaws too wide for every bore, is left out).
    let mut names: Vec<String> = Vec::new();
    let setups: Vec<(binpick_grasp::Gripper, Vec<binpick_grasp::Kgf>)> = grippers
        .into_iter()
        .zip(&gripper_paths)
        .filter_map(|(gripper, gripper_path)| {
            let file = if auto {
                match binpick_grasp::propose_kgfs(&mesh, &gripper, &binpick_grasp::ProposeOptions::default()) {
                    Ok(f) => f,
                    // A cup too wide for every face of the part, and jaws that grip from
                    // inside a part without a bore that takes them, are left out.
                    Err(e) if gripper.seal.is_some() || gripper.kind == binpick_grasp::GraspKind::Internal => {
                        println!("no frames for a gripper: {e}");
                        return None;
                    }
                    Err(e) => panic!("proposal: {e}"),
                }
            } else {
                binpick_io::config::read_toml::<GraspsFile>(&path("GRASPS", "gear.grasps.toml")).expect("grasps")
            };
            let kgfs = file.into_kgfs(&gripper).expect("grasps");
            names.push(gripper_path.display().to_string());
            Some((gripper, kgfs))
        })
        .collect();
    assert!(!setups.is_empty(), "no gripper has frames for the part");
    let model = Model::build(&mesh, &ModelOptions::default()).expect("model");
    // The part's volume and centre of mass (part frame), for the suction hold's statics.
    let (volume, com) = mesh.volume_and_centroid().expect("a closed part mesh");
    // The planner knows the part's weight unless `DENSITY=0` (the simulator's density else).
    let density = env::<Real>("DENSITY").unwrap_or(binpick_sim::physics::PART_DENSITY);
    let load = binpick_grasp::Load { mass: volume * binpick_sim::physics::PART_DENSITY, com };
    let (mut sealed_true, mut held) = (0usize, 0usize);
    let mut by_gripper = vec![0usize; setups.len()];
    let mut suction_grasped = 0usize;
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
        // Gravity in the camera frame, as the cell has it from the calibrated bin.
        let down = bp.calibrated(t_cam_bin, BIN_MARGIN).down();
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
            let scan = Scan::from_depth(&scene.frame.depth, &scene.camera, Some(&bin), &model).expect("scan");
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
        if density > 0.0 {
            gs.set_load(binpick_grasp::Load { mass: volume * density, com }, Some(down));
        }
        known_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = std::time::Instant::now();
        let plans: Vec<Vec<binpick_grasp::Grasp>> = setups
            .iter()
            .map(|(gripper, kgfs)| plan_grasps(&gs, gripper, &parts, kgfs, &PlanOptions::default()).expect("plan"))
            .collect();
        let all_kgfs: usize = setups.iter().map(|(_, k)| k.len()).sum();
        per_kgf_ms.push(t.elapsed().as_secs_f64() * 1e3 / (parts.len() * all_kgfs).max(1) as Real);
        // Obstacles in the camera frame: every part at its true pose, the bin's slabs.
        let mut obstacles: Vec<(Pose, SharedShape)> =
            truth.iter().map(|p| (*p, SharedShape::new(tri.clone()))).collect();
        for (he, pose) in &slabs {
            obstacles.push((*pose, SharedShape::new(Cuboid::new(DVec3::new(he.x, he.y, he.z)))));
        }
        let mut scene_hits = 0;
        let mut scene_grasped = 0;
        for (p, part_pose) in parts.iter().enumerate() {
            // The first gripper with a feasible grasp for the part (the first's plans when none).
            let chosen = plans.iter().position(|gs| gs.iter().any(|g| g.part == p && g.feasible)).unwrap_or(0);
            let (gripper, kgfs, grasps) = (&setups[chosen].0, &setups[chosen].1, &plans[chosen]);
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
                    if let Some(sc) = b.seal {
                        println!(
                            "     seal: {:.0} % of the lip seen, {:.0} % of that on its plane",
                            sc.seen * 1e2,
                            sc.on_plane * 1e2
                        );
                    }
                    let grown = gripper.grown();
                    for part in &grown.parts {
                        let single = binpick_grasp::Gripper { parts: vec![part.clone()], ..grown.clone() };
                        let v = binpick_grasp::plan::volumes_camera(
                            &single,
                            b.opening,
                            &(b.pose * gripper.standoff()),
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
            by_gripper[chosen] += 1;
            suction_grasped += usize::from(gripper.seal.is_some());
            let mut least = Real::INFINITY;
            let mut hit = false;
            // A suction cup's target: the obstacle most of its lip's rays meet first.
            let approach = g.pose.rotation * binpick_core::Vector3::z();
            let mut target = None;
            if let Some(seal) = gripper.seal {
                let contact = binpick_grasp::LipContact::cast(&seal, &g.pose, truth.len(), |o, d, reach| {
                    let ray = Ray::new(DVec3::new(o.x, o.y, o.z), DVec3::new(d.x, d.y, d.z));
                    obstacles
                        .iter()
                        .enumerate()
                        .filter_map(|(k, (op, os))| os.cast_ray(&to_rapier(op), &ray, reach, true).map(|t| (k, t)))
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                });
                target = contact.part;
                if let Some(t) = target {
                    let on = contact.on_part(seal.flatness).len();
                    if contact.seals(seal.flatness) {
                        sealed_true += 1;
                        let need =
                            binpick_grasp::suction_load(&load, &truth[t], &g.pose, seal.radius, Some(&down), 0.0);
                        if gripper.force >= binpick_grasp::HOLD_SAFETY * need {
                            held += 1;
                        }
                    } else if verbose {
                        let d: Vec<Real> =
                            contact.firsts.iter().flatten().filter(|(k, _)| *k == t).map(|(_, d)| *d).collect();
                        println!(
                            "   part {p}: the lip meets the true part on {on} of {} points ({} on it, {:.1} to {:.1} mm beyond the lip)",
                            contact.firsts.len(),
                            d.len(),
                            d.iter().copied().fold(Real::INFINITY, Real::min) * 1e3,
                            d.iter().copied().fold(Real::NEG_INFINITY, Real::max) * 1e3
                        );
                    }
                }
            }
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
                    // The part a cup seals on is checked with the cup backed off by the
                    // flatness; its clearance is not counted (it touches by design).
                    let is_target = target == Some(k);
                    let pose = match (is_target, gripper.seal) {
                        (true, Some(seal)) => {
                            let v = -approach * seal.flatness;
                            Pose::translation(v.x, v.y, v.z) * pose
                        }
                        _ => pose,
                    };
                    let (a, b) = (to_rapier(&pose), to_rapier(op));
                    let touching = intersection_test(&a, shape.as_ref(), &b, os.as_ref()).is_ok_and(|r| r.intersecting);
                    let d = if touching {
                        0.0
                    } else {
                        distance(&a, shape.as_ref(), &b, os.as_ref()).map_or(0.0, |r| r.distance)
                    };
                    if touching && verbose {
                        let c = rapier3d_f64::parry::query::contact(&a, shape.as_ref(), &b, os.as_ref(), 0.0)
                            .ok()
                            .flatten();
                        let at = c.map(|c| {
                            let q = g.pose.inverse() * binpick_core::Point3::new(c.point1.x, c.point1.y, c.point1.z);
                            format!(
                                "{:.1} mm deep at ({:.1}, {:.1}, {:.1}) mm in the TCP frame",
                                -c.dist * 1e3,
                                q.x * 1e3,
                                q.y * 1e3,
                                q.z * 1e3
                            )
                        });
                        println!(
                            "   part {p}: {} hits obstacle {k} ({}) {}; planned penalty {:.3} cm³ (collision {:.3}, threat {:.3}), seal {:?}",
                            gp.name,
                            if is_target { "the picked part" } else if k < truth.len() { "a part" } else { "the bin" },
                            at.unwrap_or_default(),
                            g.penalty * 1e6,
                            g.volumes.collision * 1e6,
                            g.volumes.threat * 1e6,
                            g.seal
                        );
                    }
                    hit |= touching;
                    if !is_target {
                        least = least.min(d);
                        if verbose && !touching && d < 0.5 * gripper.margin {
                            println!(
                                "   part {p}: {} passes {:.2} mm from obstacle {k} ({})",
                                gp.name,
                                d * 1e3,
                                if k < truth.len() { "a part" } else { "the bin" }
                            );
                        }
                    }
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
    let half_margin = 0.5 * setups.iter().map(|(g, _)| g.margin).fold(Real::INFINITY, Real::min);
    let under = clearances.iter().filter(|&&c| c < half_margin).count();
    let checked = clearances.len();
    let (c05, c50) = (percentile(&mut clearances, 0.05), percentile(&mut clearances, 0.5));
    let least = clearances.first().copied().unwrap_or(Real::NAN);
    let all_kgfs_total: usize = setups.iter().map(|(_, k)| k.len()).sum();
    if setups.len() > 1 {
        println!(
            "grasped by: {}",
            names.iter().zip(&by_gripper).map(|(n, c)| format!("{n} {c}")).collect::<Vec<_>>().join(", ")
        );
    }
    if setups.iter().any(|(g, _)| g.seal.is_some()) {
        println!(
            "suction: {sealed_true} of {suction_grasped} feasible grasps seal on the true part, {held} hold by statics ({:.0} g parts)",
            load.mass * 1e3,
        );
    }
    println!(
        "\n{} KGFs; {scenes} scenes x {count} parts{}: {planned} planned, {with_grasp} with a feasible grasp ({:.1} %), {collisions} collide; clearance to true parts and bin: least {:.2} mm, 5th percentile {:.2} mm, median {:.2} mm, {under} of {checked} under half the margin ({:.2} mm); median {:.2} ms per KGF (2 threads), known parts {} ({:.1} ms per scene)",
        all_kgfs_total,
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
