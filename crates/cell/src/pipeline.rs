//! Perception and planning for one capture: depth scan → located parts (RANSAM,
//! `binpick-locate`) → ranked collision-free grasps (key grasp frames, `binpick-grasp`).

use std::path::Path;
use std::time::Instant;

use binpick_core::{CalibratedBin, CameraIntrinsics, DepthImage, Mesh, Pose, RayTable, Real};
use binpick_grasp::piston::PistonSpec;
use binpick_grasp::{plan_grasps, Grasp, GraspScene, GraspsFile, Gripper, GripperFile, Kgf, PlanOptions};
use binpick_locate::{locate, LocateOptions, Model, ModelOptions, Scan};
use serde::Serialize;

use crate::config::{CellConfig, GripperConfig, PartConfig, PartKind};
use crate::error::{CellError, Result};

/// A part the cell can pick.
#[derive(Debug, Clone)]
pub struct LoadedPart {
    /// Its name.
    pub name: String,
    /// What the cell knows of it.
    pub kind: LoadedKind,
}

/// A bin part or a piston.
#[derive(Debug, Clone)]
pub enum LoadedKind {
    /// A part in a bin.
    Bin(Box<BinPart>),
    /// A piston on a belt (its sizes, mass, friction and pin gripper).
    Piston(Box<PistonSpec>),
}

/// A bin part: its localisation model and key grasp frames per gripper.
#[derive(Debug, Clone)]
pub struct BinPart {
    /// Its mesh, metres.
    pub mesh: Mesh,
    /// Its RANSAM model.
    pub model: Model,
    /// Its KGFs, one list per gripper of the configuration.
    pub kgfs: Vec<Vec<Kgf>>,
    /// What it weighs (the grasps file's `[part]`), for a suction cup's hold.
    pub load: Option<binpick_grasp::Load>,
}

impl LoadedPart {
    /// The bin part, if it is one.
    pub fn bin(&self) -> Option<&BinPart> {
        match &self.kind {
            LoadedKind::Bin(b) => Some(b),
            LoadedKind::Piston(_) => None,
        }
    }

    /// The piston, if it is one.
    pub fn piston(&self) -> Option<&PistonSpec> {
        match &self.kind {
            LoadedKind::Piston(p) => Some(p),
            LoadedKind::Bin(_) => None,
        }
    }
}

/// A gripper the cell can use.
#[derive(Debug, Clone)]
pub struct LoadedGripper {
    /// Its name.
    pub name: String,
    /// The gripper.
    pub gripper: Gripper,
}

/// One depth scan to perceive.
#[derive(Debug, Clone)]
pub struct DepthScan {
    /// Where it came from (a file name, `sim look 3`).
    pub name: String,
    /// The depth image, metres.
    pub depth: DepthImage,
    /// Its camera.
    pub camera: CameraIntrinsics,
    /// The bin, when calibrated.
    pub bin: Option<CalibratedBin>,
}

/// A located part and its best grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planned {
    /// `T_cam_part`.
    pub t_cam_part: Pose,
    /// Localisation score in [0, 1].
    pub score: Real,
    /// Its best feasible grasp (`T_cam_tcp` in `pose`), if it has one.
    pub grasp: Option<Grasp>,
}

/// Where a capture's time went, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageTimes {
    /// Scan preparation (points, normals, bin removal).
    pub scan_ms: Real,
    /// Localisation.
    pub locate_ms: Real,
    /// Grasp planning.
    pub plan_ms: Real,
    /// All of it.
    pub total_ms: Real,
}

/// What one capture found: parts with a feasible grasp first, best grasp first; then the
/// parts without one.
#[derive(Debug, Clone, PartialEq)]
pub struct Perception {
    /// The parts.
    pub objects: Vec<Planned>,
    /// Its times.
    pub times: StageTimes,
}

/// Loads the configured parts (models built once) and grippers.
///
/// # Errors
/// [`CellError::Config`] naming the file that is missing or wrong.
pub fn load(config: &CellConfig) -> Result<(Vec<LoadedPart>, Vec<LoadedGripper>)> {
    let grippers: Vec<LoadedGripper> = config.grippers.iter().map(load_gripper).collect::<Result<_>>()?;
    let parts = config.parts.iter().map(|p| load_part(p, &grippers)).collect::<Result<_>>()?;
    Ok((parts, grippers))
}

fn load_gripper(g: &GripperConfig) -> Result<LoadedGripper> {
    let file: GripperFile =
        binpick_io::config::read_toml(&g.file).map_err(|e| CellError::input(format!("gripper `{}`", g.name), e))?;
    let gripper = file.into_gripper().map_err(|e| CellError::config(format!("{}: {e}", g.file.display())))?;
    Ok(LoadedGripper { name: g.name.clone(), gripper })
}

fn load_part(p: &PartConfig, grippers: &[LoadedGripper]) -> Result<LoadedPart> {
    let bad = |e: &dyn std::fmt::Display| CellError::config(format!("part `{}`: {e}", p.name));
    if p.kind == PartKind::Piston {
        let spec: PistonSpec = match &p.piston {
            Some(path) => binpick_io::config::read_toml(path).map_err(|e| bad(&e))?,
            None => PistonSpec::default(),
        };
        spec.validate().map_err(|e| bad(&e))?;
        return Ok(LoadedPart { name: p.name.clone(), kind: LoadedKind::Piston(Box::new(spec)) });
    }
    let (Some(mesh_name), Some(grasps)) = (&p.mesh, &p.grasps) else {
        return Err(bad(&"a bin part needs `mesh` and `grasps`"));
    };
    let mesh = match mesh_name.strip_prefix("builtin:") {
        Some("gear") => binpick_sim::shapes::gear(&Default::default()).map_err(|e| bad(&e))?,
        Some(other) => return Err(bad(&format!("no built-in mesh `{other}` (there is `gear`)"))),
        None => {
            binpick_io::mesh::read_mesh_scaled(Path::new(mesh_name), p.mesh_unit.unwrap_or(1.0)).map_err(|e| bad(&e))?
        }
    };
    let model = Model::build(&mesh, &ModelOptions::default()).map_err(|e| bad(&e))?;
    let file: GraspsFile = binpick_io::config::read_toml(grasps).map_err(|e| bad(&e))?;
    let kgfs = grippers
        .iter()
        .map(|g| {
            file.clone()
                .into_kgfs(&g.gripper)
                .map_err(|e| CellError::config(format!("{} with gripper `{}`: {e}", grasps.display(), g.name)))
        })
        .collect::<Result<_>>()?;
    let load = file.load(Some(&mesh)).map_err(|e| CellError::config(format!("{}: {e}", grasps.display())))?;
    Ok(LoadedPart { name: p.name.clone(), kind: LoadedKind::Bin(Box::new(BinPart { mesh, model, kgfs, load })) })
}

/// Locates `part` in the scan with `locate_options` and plans the grasps of `gripper` (the
/// `gripper`-th KGF list) with `plan_options`.
///
/// # Errors
/// [`CellError::Pipeline`] when the scan is unusable (no points, NaN) or a stage fails.
pub fn perceive(
    scan: &DepthScan,
    part: &BinPart,
    gripper_index: usize,
    gripper: &Gripper,
    locate_options: &LocateOptions,
    plan_options: &PlanOptions,
) -> Result<Perception> {
    let context = |stage: &str| format!("{}: {stage}", scan.name);
    let fail_locate =
        |stage: &str, e: binpick_locate::LocateError| CellError::Locate { context: context(stage), source: e };
    let fail_grasp =
        |stage: &str, e: binpick_grasp::GraspError| CellError::Grasp { context: context(stage), source: e };
    let t0 = Instant::now();
    let prepared = Scan::from_depth(
        &scan.depth,
        &scan.camera,
        scan.bin.as_ref().map(|b| part.model.bin_for_part(b)).as_ref(),
        &part.model,
    )
    .map_err(|e| fail_locate("scan", e))?;
    let scan_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = Instant::now();
    let found = locate(&part.model, &prepared, locate_options).map_err(|e| fail_locate("locate", e))?;
    let locate_ms = t1.elapsed().as_secs_f64() * 1e3;
    let t2 = Instant::now();
    let poses: Vec<Pose> = found.poses.iter().map(|l| l.pose).collect();
    if poses.is_empty() {
        let total_ms = t0.elapsed().as_secs_f64() * 1e3;
        return Ok(Perception {
            objects: Vec::new(),
            times: StageTimes { scan_ms, locate_ms, plan_ms: 0.0, total_ms },
        });
    }
    let cloud = scan
        .depth
        .to_cloud(&RayTable::new(&scan.camera))
        .map_err(|e| fail_locate("cloud", binpick_locate::LocateError::from(e)))?;
    let mut gs = GraspScene::new(cloud.points().to_vec(), Some((scan.depth.clone(), scan.camera)));
    if let Some(bin) = &scan.bin {
        gs.fill_with_boxes(&bin.slabs());
    }
    if let Some(load) = part.load {
        // Gravity points down the calibrated bin's floor normal.
        gs.set_load(load, scan.bin.as_ref().map(CalibratedBin::down));
    }
    // The located parts' own models: space they fill is known, not unseen.
    gs.add_known(&part.mesh, &poses).map_err(|e| fail_grasp("grasp", e))?;
    let kgfs = &part.kgfs[gripper_index];
    let grasps = plan_grasps(&gs, gripper, &poses, kgfs, plan_options).map_err(|e| fail_grasp("grasp", e))?;
    let plan_ms = t2.elapsed().as_secs_f64() * 1e3;
    // Parts in the order of their best feasible grasp, then the rest by score.
    let mut objects: Vec<Planned> = Vec::with_capacity(poses.len());
    let mut taken = vec![false; poses.len()];
    for g in grasps.iter().filter(|g| g.feasible) {
        if !taken[g.part] {
            taken[g.part] = true;
            let l = &found.poses[g.part];
            objects.push(Planned { t_cam_part: l.pose, score: l.score, grasp: Some(*g) });
        }
    }
    for (k, l) in found.poses.iter().enumerate() {
        if !taken[k] {
            objects.push(Planned { t_cam_part: l.pose, score: l.score, grasp: None });
        }
    }
    let total_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(Perception { objects, times: StageTimes { scan_ms, locate_ms, plan_ms, total_ms } })
}
