//! The cell's configuration, `cell.toml` (paths relative to the file's folder):
//!
//! ```toml
//! [server]
//! listen = "127.0.0.1:5150"     # address and port
//! request_timeout_s = 10.0      # a request that takes longer is answered `timeout`
//! idle_timeout_s = 300.0        # a client silent this long (or stuck mid-frame) is closed
//! max_clients = 64              # connections beyond this are closed at once
//! journal = "cell-state/picks.jsonl"   # optional: objects handed out and picks reported survive a restart
//!
//! [source]
//! kind = "folder"               # "folder": depth images or PCD clouds dropped into `dir`; "sim": binpick's simulated bin
//! dir = "scans"                 # folder: the newest .png/.tif/.pcd is the scan (write it under another name, then rename)
//! camera = "scans/camera.json"  # folder: intrinsics and depth unit (default: camera.json in dir)
//! bin = "bin.toml"              # folder, optional: the calibrated bin (`binpick sim bin` writes one)
//! # count = 13                  # sim: parts dropped into the bin
//! # seed = 1                    # sim: the drop's and the sensor's seed
//! # kind = "sim_belt"           # or a simulated belt of pistons: pistons = 6, facing_forward = 3, seed
//! # kind = "belt_folder"        # or gray belt images in dir (camera straight down): camera, belt_distance
//!
//! [camera]
//! t_base_cam = [[...], [...], [...], [0, 0, 0, 1]]  # hand-eye calibration, 4x4 row-major, metres
//!
//! [plan]
//! approach = 0.1                # approach distance along the tool's -z, metres
//! max_parts = 16                # parts located per capture
//!
//! [[parts]]                     # selectable by index (`select`); the first is selected at start
//! name = "gear"
//! mesh = "builtin:gear"         # or an STL/OBJ/PLY in metres
//! grasps = "gear.grasps.toml"   # its key grasp frames
//! # kind = "piston"             # a piston cell's part: piston = "piston.toml" (optional)
//!
//! [[grippers]]
//! name = "parallel jaw"
//! file = "gripper.toml"
//! ```

use std::path::{Path, PathBuf};

use binpick_core::{pose_from_rows, Pose, Real};
use serde::Deserialize;

use crate::error::{CellError, Result};

/// `[server]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerConfig {
    /// Address to listen on.
    #[serde(default = "default_listen")]
    pub listen: String,
    /// Limit per request, seconds.
    #[serde(default = "default_request_timeout")]
    pub request_timeout_s: Real,
    /// A client that sends nothing for this long is disconnected, seconds.
    #[serde(default = "default_idle_timeout")]
    pub idle_timeout_s: Real,
    /// Connections served at once.
    #[serde(default = "default_max_clients")]
    pub max_clients: usize,
    /// The journal of objects handed out and picks reported (none: state is lost on restart).
    #[serde(default)]
    pub journal: Option<PathBuf>,
}

fn default_listen() -> String {
    "127.0.0.1:5150".into()
}
fn default_request_timeout() -> Real {
    10.0
}
fn default_idle_timeout() -> Real {
    300.0
}
fn default_max_clients() -> usize {
    64
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            listen: default_listen(),
            request_timeout_s: default_request_timeout(),
            idle_timeout_s: default_idle_timeout(),
            max_clients: default_max_clients(),
            journal: None,
        }
    }
}

/// `[source]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SourceConfig {
    /// Depth images dropped into a folder.
    Folder {
        /// The folder.
        dir: PathBuf,
        /// The camera file (default `camera.json` in the folder).
        #[serde(default)]
        camera: Option<PathBuf>,
        /// The calibrated bin, if any.
        #[serde(default)]
        bin: Option<PathBuf>,
    },
    /// binpick's simulated bin of the first part.
    Sim {
        /// Parts dropped.
        #[serde(default = "default_count")]
        count: usize,
        /// Seed.
        #[serde(default)]
        seed: u64,
    },
    /// Gray belt images dropped into a folder (the first part must be a piston), from a camera
    /// looking straight down, image x along the belt's x.
    BeltFolder {
        /// The folder.
        dir: PathBuf,
        /// The camera file (default `camera.json` in the folder).
        #[serde(default)]
        camera: Option<PathBuf>,
        /// The camera's height above the belt, metres.
        belt_distance: Real,
    },
    /// binpick's simulated belt of pistons (the first part must be a piston), seen by a gray
    /// camera from above.
    SimBelt {
        /// Pistons on the belt.
        #[serde(default = "default_pistons")]
        pistons: usize,
        /// Of which lying on their side.
        #[serde(default = "default_facing_forward")]
        facing_forward: usize,
        /// Seed.
        #[serde(default)]
        seed: u64,
    },
}

fn default_pistons() -> usize {
    6
}
fn default_facing_forward() -> usize {
    3
}

fn default_count() -> usize {
    13
}

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// `T_base_cam`, 4x4 row-major.
    pub t_base_cam: [[Real; 4]; 4],
}

/// `[plan]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanConfig {
    /// Approach distance, metres.
    #[serde(default = "default_approach")]
    pub approach: Real,
    /// Parts located per capture.
    #[serde(default = "default_max_parts")]
    pub max_parts: usize,
}

fn default_approach() -> Real {
    0.1
}
fn default_max_parts() -> usize {
    16
}

impl Default for PlanConfig {
    fn default() -> Self {
        Self { approach: default_approach(), max_parts: default_max_parts() }
    }
}

/// What kind of cell a part makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PartKind {
    /// Parts in a bin, seen by a depth camera, picked with key grasp frames.
    #[default]
    Bin,
    /// Pistons on a belt, seen by a gray camera, pushed up and stretch-grasped.
    Piston,
}

/// `[[parts]]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartConfig {
    /// Name.
    pub name: String,
    /// `bin` (default) or `piston`.
    #[serde(default)]
    pub kind: PartKind,
    /// Bin parts: the mesh path, or `builtin:gear`.
    #[serde(default)]
    pub mesh: Option<String>,
    /// Bin parts: metres per unit of the mesh file (0.001 for a mesh in millimetres);
    /// 1 by default.
    #[serde(default)]
    pub mesh_unit: Option<f64>,
    /// Bin parts: key grasp frames (`*.grasps.toml`).
    #[serde(default)]
    pub grasps: Option<PathBuf>,
    /// Pistons: `piston.toml` (sizes, mass, friction, the pin gripper); binpick's default
    /// piston when not given.
    #[serde(default)]
    pub piston: Option<PathBuf>,
}

/// `[[grippers]]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperConfig {
    /// Name.
    pub name: String,
    /// The gripper file.
    pub file: PathBuf,
}

/// `cell.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellConfig {
    /// `[server]`.
    #[serde(default)]
    pub server: ServerConfig,
    /// `[source]`.
    pub source: SourceConfig,
    /// `[camera]`.
    pub camera: CameraConfig,
    /// `[plan]`.
    #[serde(default)]
    pub plan: PlanConfig,
    /// `[[parts]]`.
    pub parts: Vec<PartConfig>,
    /// `[[grippers]]`.
    pub grippers: Vec<GripperConfig>,
    /// `[web]`: the operator's view ([`crate::web`]); none when absent.
    #[serde(default)]
    pub web: Option<crate::web::WebConfig>,
    /// `[locate]` (and `[locate.icp]`): the bin cell's search, [`binpick_locate::LocateOptions`];
    /// its `max_parts` comes from `[plan]` and its seed from the capture's number.
    #[serde(default)]
    pub locate: binpick_locate::LocateOptions,
    /// `[grasp]`: the bin cell's grasp planning, [`binpick_grasp::PlanOptions`].
    #[serde(default)]
    pub grasp: binpick_grasp::PlanOptions,
    /// `[detect]` (and `[detect.edges]`, `[detect.curves]`): the piston cell's ellipse
    /// detector, [`binpick_vision::DetectOptions`].
    #[serde(default)]
    pub detect: binpick_vision::DetectOptions,
    /// `[push]`: how the piston cell chooses a push, [`binpick_grasp::piston::PushOptions`].
    #[serde(default)]
    pub push: binpick_grasp::piston::PushOptions,
}

impl CellConfig {
    /// Reads and checks `cell.toml`; relative paths in it become relative to its folder.
    ///
    /// # Errors
    /// [`CellError::Config`] naming the file and the field.
    pub fn read(path: &Path) -> Result<CellConfig> {
        let mut c: CellConfig =
            binpick_io::config::read_toml(path).map_err(|e| CellError::input("the cell's configuration", e))?;
        let base = path.parent().unwrap_or(Path::new("."));
        c.resolve(base);
        c.check().map_err(|e| CellError::config(format!("{}: {}", path.display(), e.message())))?;
        Ok(c)
    }

    /// Makes relative paths relative to `base`.
    pub fn resolve(&mut self, base: &Path) {
        let fix = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        if let Some(j) = &mut self.server.journal {
            fix(j);
        }
        match &mut self.source {
            SourceConfig::Folder { dir, camera, bin } => {
                fix(dir);
                if let Some(c) = camera {
                    fix(c);
                }
                if let Some(b) = bin {
                    fix(b);
                }
            }
            SourceConfig::BeltFolder { dir, camera, .. } => {
                fix(dir);
                if let Some(c) = camera {
                    fix(c);
                }
            }
            SourceConfig::Sim { .. } | SourceConfig::SimBelt { .. } => {}
        }
        for p in &mut self.parts {
            if let Some(g) = &mut p.grasps {
                fix(g);
            }
            if let Some(f) = &mut p.piston {
                fix(f);
            }
            if let Some(m) = &mut p.mesh {
                if !m.starts_with("builtin:") && Path::new(m.as_str()).is_relative() {
                    *m = base.join(m.as_str()).to_string_lossy().into_owned();
                }
            }
        }
        for g in &mut self.grippers {
            fix(&mut g.file);
        }
    }

    /// Checks the values (not the files).
    ///
    /// # Errors
    /// [`CellError::Config`] naming the field.
    pub fn check(&self) -> Result<()> {
        self.check_fields().map_err(CellError::config)
    }

    fn check_fields(&self) -> std::result::Result<(), String> {
        let s = &self.server;
        if !(s.request_timeout_s > 0.0 && s.request_timeout_s <= 3600.0) {
            return Err(format!("server.request_timeout_s = {}: must be in (0, 3600] s", s.request_timeout_s));
        }
        if !(s.idle_timeout_s > 0.0 && s.idle_timeout_s <= 86_400.0) {
            return Err(format!("server.idle_timeout_s = {}: must be in (0, 86400] s", s.idle_timeout_s));
        }
        if !(1..=10_000).contains(&s.max_clients) {
            return Err(format!("server.max_clients = {}: must be 1 to 10000", s.max_clients));
        }
        match self.source {
            SourceConfig::Sim { count, .. } if !(1..=200).contains(&count) => {
                return Err(format!("source.count = {count}: must be 1 to 200"));
            }
            SourceConfig::BeltFolder { belt_distance, .. } if !(belt_distance > 0.05 && belt_distance < 10.0) => {
                return Err(format!("source.belt_distance = {belt_distance}: must be in (0.05, 10) m"));
            }
            SourceConfig::SimBelt { pistons, facing_forward, .. }
                if !(1..=12).contains(&pistons) || facing_forward > pistons =>
            {
                return Err(format!(
                    "source.pistons = {pistons}, facing_forward = {facing_forward}: 1 to 12 pistons, at most all lying"
                ));
            }
            _ => {}
        }
        self.t_base_cam().map_err(|e| e.message())?;
        if !(self.plan.approach >= 0.0 && self.plan.approach <= 1.0) {
            return Err(format!("plan.approach = {}: must be in [0, 1] m", self.plan.approach));
        }
        if !(1..=100).contains(&self.plan.max_parts) {
            return Err(format!("plan.max_parts = {}: must be 1 to 100", self.plan.max_parts));
        }
        if self.parts.is_empty() {
            return Err("no [[parts]]: the cell needs at least one part".into());
        }
        for (k, p) in self.parts.iter().enumerate() {
            match p.kind {
                PartKind::Bin if p.mesh.is_none() || p.grasps.is_none() => {
                    return Err(format!("parts[{k}] `{}`: a bin part needs `mesh` and `grasps`", p.name));
                }
                PartKind::Piston if p.mesh.is_some() || p.grasps.is_some() => {
                    return Err(format!(
                        "parts[{k}] `{}`: a piston has `piston` (piston.toml), not `mesh` or `grasps`",
                        p.name
                    ));
                }
                _ => {}
            }
        }
        let first = self.parts[0].kind;
        match (&self.source, first) {
            (SourceConfig::Sim { .. } | SourceConfig::Folder { .. }, PartKind::Piston) => {
                return Err("source: depth scans of a bin, but parts[0] is a piston (use kind = \"sim_belt\")".into())
            }
            (SourceConfig::SimBelt { .. } | SourceConfig::BeltFolder { .. }, PartKind::Bin) => {
                return Err("source: a belt of pistons, but parts[0] is a bin part".into())
            }
            _ => {}
        }
        if self.grippers.is_empty() {
            return Err("no [[grippers]]: the cell needs at least one gripper".into());
        }
        if let Some(w) = &self.web {
            w.check().map_err(|e| e.message())?;
        }
        self.check_stages()
    }

    /// The stages' sections: their own checks, and the two fields the cell sets itself.
    fn check_stages(&self) -> std::result::Result<(), String> {
        let defaults = binpick_locate::LocateOptions::default();
        if self.locate.max_parts != defaults.max_parts {
            return Err("locate.max_parts: the cell takes it from plan.max_parts".into());
        }
        if self.locate.seed != defaults.seed {
            return Err("locate.seed: the cell seeds each capture with its number".into());
        }
        self.locate.validate().map_err(|e| format!("locate: {e}"))?;
        self.grasp.validate().map_err(|e| format!("grasp: {e}"))?;
        self.detect.validate().map_err(|e| format!("detect: {e}"))?;
        self.push.validate().map_err(|e| format!("push: {e}"))?;
        Ok(())
    }

    /// `T_base_cam`.
    ///
    /// # Errors
    /// [`CellError::Config`] when the matrix is no rigid transform.
    pub fn t_base_cam(&self) -> Result<Pose> {
        pose_from_rows(&self.camera.t_base_cam).map_err(|e| CellError::config_from("camera.t_base_cam", e))
    }
}
