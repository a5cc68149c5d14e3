//! `binpick grasp`.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use binpick_core::{pose_to_rows, Point3, RayTable, Real};
use binpick_grasp::{plan_grasps, GraspError, GraspScene, GraspsFile, GripperFile, PlanOptions};
use image::Rgb;
use serde::Serialize;

use crate::cli::{GraspArgs, GraspFramesArgs};
use crate::{bad_input, emit};

fn user_error(path: &Path, e: GraspError) -> anyhow::Error {
    bad_input(anyhow::anyhow!("{}: {e}", path.display()))
}

#[derive(Serialize)]
struct GraspJson {
    part: usize,
    kgf: String,
    pose: [[Real; 4]; 4],
    opening: Real,
    penalty: Real,
    collision: Real,
    threat: Real,
    clearance: usize,
    /// A suction cup's seal: shares of the lip seen and on its plane.
    #[serde(skip_serializing_if = "Option::is_none")]
    seal: Option<[Real; 2]>,
    /// The force a suction cup must hold there (the part's weight known), newtons.
    #[serde(skip_serializing_if = "Option::is_none")]
    load: Option<Real>,
    feasible: bool,
}

/// `binpick grasp`.
pub fn run_grasp(a: &GraspArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let gripper_file: GripperFile = binpick_io::config::read_toml(&a.gripper).map_err(bad_input)?;
    let gripper = gripper_file.into_gripper().map_err(|e| user_error(&a.gripper, e))?;
    let grasps_file: GraspsFile = binpick_io::config::read_toml(&a.grasps).map_err(bad_input)?;
    let kgfs = grasps_file.clone().into_kgfs(&gripper).map_err(|e| user_error(&a.grasps, e))?;
    let poses = binpick_io::json::read_poses(&a.poses).map_err(bad_input)?;
    let camera = match &a.camera {
        Some(c) => Some(binpick_io::json::read_camera(c).map_err(bad_input)?),
        None => None,
    };
    let ext = a.scan.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let (points, depth) = if ext == "ply" || ext == "pcd" {
        let cloud = if ext == "ply" {
            binpick_io::ply::read_ply_cloud(&a.scan).map_err(bad_input)?
        } else {
            binpick_io::pcd::read_pcd_cloud(&a.scan).map_err(bad_input)?
        };
        if cloud.points().iter().any(|p| !p.coords.iter().all(|v| v.is_finite())) {
            return Err(bad_input(anyhow::anyhow!("{}: the cloud has non-finite points", a.scan.display())));
        }
        // An organised cloud on a pinhole grid is its sensor's depth image: the volumes'
        // re-check along the camera's rays needs one.
        match binpick_core::depth_from_organised(&cloud, 0.05) {
            Some((d, cam)) => (cloud.points().to_vec(), Some((d, cam))),
            None => (cloud.points().to_vec(), None),
        }
    } else {
        let Some(cam) = &camera else {
            return Err(bad_input(anyhow::anyhow!("{}: a depth image needs --camera camera.json", a.scan.display())));
        };
        let depth = crate::locate::read_depth_scan(&a.scan, cam, a.camera.as_deref())?;
        let cloud = depth.to_cloud(&RayTable::new(&cam.intrinsics)).map_err(|e| bad_input(anyhow::anyhow!("{e}")))?;
        (cloud.points().to_vec(), Some((depth, cam.intrinsics)))
    };
    let t_load = t0.elapsed();
    let t1 = Instant::now();
    // The overlay draws the depth as read (the bin's fill below is for planning only).
    let overlay_depth = if a.overlay.is_some() { depth.clone() } else { None };
    let mut scene = GraspScene::new(points, depth);
    // Gravity points down the calibrated bin's floor normal.
    let mut down = None;
    if let Some(p) = &a.bin {
        let bin = binpick_io::config::read_calibrated_bin(p).map_err(bad_input)?;
        scene.fill_with_boxes(&bin.slabs());
        down = Some(bin.down());
    }
    let parts: Vec<binpick_core::Pose> = poses.iter().map(|p| p.pose).collect();
    let mut mesh = None;
    if let Some(path) = &a.part {
        let m = crate::locate::read_part(path, a.mesh_unit)?;
        scene.add_known(&m, &parts).map_err(|e| user_error(path, e))?;
        mesh = Some(m);
    }
    if let Some(load) = grasps_file.load(mesh.as_ref()).map_err(|e| user_error(&a.grasps, e))? {
        scene.set_load(load, down);
    }
    let o = PlanOptions { pixel: a.pixel };
    let grasps = plan_grasps(&scene, &gripper, &parts, &kgfs, &o).map_err(|e| bad_input(anyhow::anyhow!("{e}")))?;
    let t_plan = t1.elapsed();
    if a.timings {
        let n = (parts.len() * kgfs.len()).max(1);
        eprintln!(
            "timings: {} parts x {} KGFs, {} feasible\n  load     {:8.1} ms\n  plan     {:8.1} ms ({:.2} ms per KGF, all threads)",
            parts.len(),
            kgfs.len(),
            grasps.iter().filter(|g| g.feasible).count(),
            t_load.as_secs_f64() * 1e3,
            t_plan.as_secs_f64() * 1e3,
            t_plan.as_secs_f64() * 1e3 / n as Real
        );
    }
    if let Some(out) = &a.overlay {
        let Some((depth, camera)) = &overlay_depth else {
            return Err(bad_input(anyhow::anyhow!("--overlay needs a depth image and --camera")));
        };
        write_overlay(out, depth, camera, &gripper, &grasps)?;
    }
    let mut text = String::new();
    if a.json {
        let list: Vec<GraspJson> = grasps
            .iter()
            .map(|g| GraspJson {
                part: g.part,
                kgf: kgfs[g.kgf].name.clone(),
                pose: pose_to_rows(&g.pose),
                opening: g.opening,
                penalty: g.penalty,
                collision: g.volumes.collision,
                threat: g.volumes.threat,
                clearance: g.clearance,
                seal: g.seal.map(|s| [s.seen, s.on_plane]),
                load: g.load,
                feasible: g.feasible,
            })
            .collect();
        let _ = writeln!(text, "{}", serde_json::to_string_pretty(&serde_json::json!({ "grasps": list }))?);
    } else {
        let feasible = grasps.iter().filter(|g| g.feasible).count();
        let _ = writeln!(text, "{} grasps ({feasible} feasible) for {} parts", grasps.len(), parts.len());
        for (i, g) in grasps.iter().enumerate() {
            let t = g.pose.translation.vector;
            let _ = writeln!(
                text,
                "{i:3}  part {:2}  {:12}  tcp ({:7.1}, {:7.1}, {:7.1}) mm  dof ({:6.3}, {:6.3})  penalty {:9.3} cm³ (collision {:.3}, threat {:.3})  clearance {}{}{}  {}",
                g.part,
                kgfs[g.kgf].name,
                t.x * 1e3,
                t.y * 1e3,
                t.z * 1e3,
                g.dof_values[0],
                g.dof_values[1],
                g.penalty * 1e6,
                g.volumes.collision * 1e6,
                g.volumes.threat * 1e6,
                g.clearance,
                g.seal.map_or(String::new(), |s| format!(
                    "  seal {:.0} % seen, {:.0} % on plane",
                    s.seen * 1e2,
                    s.on_plane * 1e2
                )),
                g.load.map_or(String::new(), |f| format!("  load {f:.2} of {:.2} N", gripper.force)),
                if g.feasible { "feasible" } else { "blocked" }
            );
        }
    }
    emit(&text)
}

/// The depth image in gray with the best grasps' gripper parts outlined (green feasible, red
/// blocked; at most ten).
fn write_overlay(
    path: &Path,
    depth: &binpick_core::DepthImage,
    camera: &binpick_core::CameraIntrinsics,
    gripper: &binpick_grasp::Gripper,
    grasps: &[binpick_grasp::Grasp],
) -> anyhow::Result<()> {
    let mut img = binpick_io::draw::depth_picture(depth);
    let project =
        |p: &Point3| (p.z > 1e-3).then(|| (camera.fx * p.x / p.z + camera.cx, camera.fy * p.y / p.z + camera.cy));
    for (i, g) in grasps.iter().take(10).enumerate() {
        let colour = if g.feasible { Rgb([40, 230, 40]) } else { Rgb([240, 40, 40]) };
        for (a, b) in gripper.outline(&g.pose, g.opening) {
            if let (Some(p), Some(q)) = (project(&a), project(&b)) {
                binpick_io::draw::line(&mut img, p, q, colour);
            }
        }
        if let Some(p) = project(&Point3::from(g.pose.translation.vector)) {
            binpick_io::draw::draw_number(&mut img, p.0 + 4.0, p.1 + 4.0, i, binpick_io::draw::WHITE);
        }
    }
    binpick_io::image::write_rgb8(path, &img).with_context(|| format!("writing the overlay {}", path.display()))
}

/// `binpick grasp-frames`.
pub fn run_grasp_frames(a: &GraspFramesArgs) -> anyhow::Result<()> {
    if !(a.clearance.is_finite() && (0.0..=0.05).contains(&a.clearance)) {
        return Err(bad_input(anyhow::anyhow!("--clearance {}: must be in [0, 0.05] m", a.clearance)));
    }
    if let Some(density) = a.density.filter(|d| !(d.is_finite() && (1.0..=25_000.0).contains(d))) {
        return Err(bad_input(anyhow::anyhow!("--density {density}: must be in [1, 25000] kg/m³")));
    }
    let gripper_file: GripperFile = binpick_io::config::read_toml(&a.gripper).map_err(bad_input)?;
    let gripper = gripper_file.into_gripper().map_err(|e| user_error(&a.gripper, e))?;
    let mesh = crate::locate::read_part(&a.part, a.mesh_unit)?;
    let o = binpick_grasp::ProposeOptions { clearance: a.clearance, ..Default::default() };
    let mut frames = binpick_grasp::propose_kgfs(&mesh, &gripper, &o).map_err(|e| user_error(&a.part, e))?;
    if let Some(density) = a.density {
        let Some((volume, com)) = mesh.volume_and_centroid() else {
            return Err(bad_input(anyhow::anyhow!(
                "{}: --density needs a closed mesh (it encloses no volume)",
                a.part.display()
            )));
        };
        // To the milligram and the micrometre, as the frames' positions are written.
        let round = |v: Real| (v * 1e6).round() / 1e6;
        frames.part = Some(binpick_grasp::PartMassFile {
            mass: round(volume * density).max(1e-6),
            com: Some([round(com.x), round(com.y), round(com.z)]),
        });
    }
    // What is written must read back against the same gripper.
    frames.clone().into_kgfs(&gripper).map_err(|e| user_error(&a.part, e))?;
    match &a.out {
        Some(path) => {
            binpick_io::config::write_toml(path, &frames)?;
            eprintln!("{}: {} key grasp frames", path.display(), frames.grasps.len());
        }
        None => print!("{}", binpick_io::config::to_toml(Path::new("grasp frames"), &frames)?),
    }
    Ok(())
}
