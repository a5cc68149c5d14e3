//! `binpick demo`: simulated bins of gears picked empty through the real server and client on
//! loopback, with a report folder.
//!
//! The demo writes the cell's configuration (`cell/cell.toml`, the gripper and the key grasp
//! frames it uses — binpick's samples, built into the binary) into the report folder, starts
//! the server on a free loopback port with the simulated bin as its source, and runs
//! `robot-sim`'s pick cycles against it, one bin after the other. The report folder gets
//! `report.json` (every attempt, every capture's stage times), `summary.txt` and an overlay
//! PNG per capture of the first bin (the depth image, the located parts, the grasp handed out).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use binpick_core::{pose_to_rows, Real};
use serde::Serialize;

use crate::client::{Client, Encoding};
use crate::config::CellConfig;
use crate::error::{CellError, Result};
use crate::pipeline::StageTimes;
use crate::piston::BeltWorld;
use crate::robot::{run_pick_cycles, run_piston_cycles, PistonRobotReport, RobotOptions, RobotReport};
use crate::server::{CaptureRecord, Cell, Server, Watcher};
use crate::source::{sim_bin, sim_t_base_cam, sim_t_world_base, Source};

/// binpick's sample parallel-jaw gripper.
pub const SAMPLE_GRIPPER: &str = include_str!("../../../samples/gripper.toml");
/// binpick's sample key grasp frames of the built-in gear.
pub const SAMPLE_GEAR_GRASPS: &str = include_str!("../../../samples/gear.grasps.toml");
/// binpick's default piston and its pin gripper.
pub const SAMPLE_PISTON: &str = include_str!("../../../samples/piston.toml");

/// binpick's sample gripper, parsed.
///
/// # Errors
/// None in practice (the sample is checked by the tests).
pub fn sample_gripper() -> Result<binpick_grasp::Gripper> {
    let file: binpick_grasp::GripperFile =
        toml::from_str(SAMPLE_GRIPPER).map_err(|e| CellError::config(format!("the sample gripper: {e}")))?;
    file.into_gripper().map_err(|e| CellError::config(format!("the sample gripper: {e}")))
}

/// Options of [`run_demo`].
#[derive(Debug, Clone, PartialEq)]
pub struct DemoOptions {
    /// Bins picked one after the other.
    pub bins: usize,
    /// Gears per bin.
    pub count: usize,
    /// Seed of the first bin (bin k has seed + k).
    pub seed: u64,
    /// The report folder.
    pub out: PathBuf,
    /// How the robot talks to the cell.
    pub encoding: Encoding,
    /// Overlay PNGs written per cell (per capture, from the first).
    pub overlays: usize,
    /// Belts of pistons picked by the piston cell after the bins.
    pub belts: usize,
    /// Pistons per belt.
    pub pistons: usize,
    /// Of which lying on their side.
    pub facing_forward: usize,
    /// The bin cell's part instead of binpick's gear: a mesh file, metres per file unit, and
    /// its key grasp frames (`*.grasps.toml` for the sample gripper).
    pub part: Option<DemoPart>,
    /// Drop the bins' parts from a heap (several layers, tilted, touching) instead of spreading
    /// them over the floor.
    pub pile: bool,
    /// The operator's web view of the cells while they run (`None`: none).
    pub web: Option<crate::web::WebConfig>,
    /// Seconds the web view stays up after the last pick (for a look at the final state).
    pub web_linger_s: Real,
    /// A recording of every capture for the rerun viewer (`.rrd`; needs the `rerun` feature).
    pub rerun: Option<PathBuf>,
}

/// A part of the user's for the demo's bin cell.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoPart {
    /// The mesh (.stl, .obj, .ply).
    pub mesh: PathBuf,
    /// Metres per unit of the mesh file.
    pub mesh_unit: Real,
    /// Its key grasp frames for the gripper.
    pub grasps: PathBuf,
    /// The gripper (`gripper.toml`); the sample parallel jaws when `None`.
    pub gripper: Option<PathBuf>,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            bins: 1,
            count: 13,
            seed: 1,
            out: PathBuf::from("demo-report"),
            encoding: Encoding::Frames,
            overlays: 16,
            belts: 1,
            pistons: 6,
            facing_forward: 3,
            part: None,
            pile: false,
            web: None,
            web_linger_s: 0.0,
            rerun: None,
        }
    }
}

/// One capture in the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaptureSummary {
    /// `bin` or `belt`.
    pub cell: &'static str,
    /// The bin's (or belt's) index.
    pub bin: usize,
    /// The capture's id.
    pub capture: i32,
    /// Parts located.
    pub found: usize,
    /// Of which with a feasible grasp.
    pub pickable: usize,
    /// Stage times, ms.
    pub times: StageTimes,
}

/// The demo's report (`report.json`).
#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    /// Bins, gears per bin, first seed.
    pub bins: usize,
    /// Gears per bin.
    pub count: usize,
    /// Seed of the first bin.
    pub seed: u64,
    /// The encoding used.
    pub encoding: String,
    /// Every capture.
    pub captures: Vec<CaptureSummary>,
    /// Every bin's robot run.
    pub runs: Vec<RobotReport>,
    /// Pistons per belt and lying ones.
    pub pistons: (usize, usize),
    /// Every belt's robot run.
    pub belt_runs: Vec<PistonRobotReport>,
    /// The rerun recording, when one was written.
    pub recording: Option<crate::recording::RecordingSummary>,
}

impl DemoReport {
    /// Attempts and successful picks over all bins.
    pub fn picks(&self) -> (usize, usize) {
        let attempts = self.runs.iter().map(|r| r.attempts.len()).sum();
        (attempts, self.runs.iter().map(RobotReport::picked).sum())
    }

    /// The text summary.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "binpick demo: {} bin(s) of {} gears and {} belt(s) of {} pistons (seed {}), robot speaking {}",
            self.bins,
            self.count,
            self.belt_runs.len(),
            self.pistons.0,
            self.seed,
            self.encoding
        );
        self.write_bin_picks(&mut s);
        let n_bin = self.captures.iter().filter(|c| c.cell == "bin").count();
        if n_bin > 0 {
            let _ = writeln!(s, "bin cell compute per capture (ms, median / max over {n_bin} captures):");
            let rows = [
                ("scan", self.stage_times("bin", |t| t.scan_ms)),
                ("locate", self.stage_times("bin", |t| t.locate_ms)),
                ("grasp plan", self.stage_times("bin", |t| t.plan_ms)),
                ("total", self.stage_times("bin", |t| t.total_ms)),
            ];
            write_rows(&mut s, &rows, 1);
        }
        self.write_belts(&mut s);
        self.write_round_trips(&mut s);
        if let Some(r) = &self.recording {
            let _ = writeln!(
                s,
                "recording: {} ({} captures, {:.1} MB{}; `rerun {}` shows it)",
                r.path.display(),
                r.captures,
                r.bytes as Real / 1e6,
                if r.dropped > 0 { format!(", {} left out: the writer fell behind", r.dropped) } else { String::new() },
                r.path.display()
            );
        }
        s
    }

    /// One stage's time over the captures of a cell (`bin`, `belt`).
    fn stage_times(&self, cell: &str, f: fn(&StageTimes) -> Real) -> Vec<Real> {
        self.captures.iter().filter(|c| c.cell == cell).map(|c| f(&c.times)).collect()
    }

    /// The bins' picks: success, grasp accuracy, failures by stage, physics time, per bin.
    fn write_bin_picks(&self, s: &mut String) {
        if self.runs.is_empty() {
            return;
        }
        let (attempts, picked) = self.picks();
        let parts: usize = self.runs.iter().map(|r| r.parts_at_start).sum();
        let left: usize = self.runs.iter().map(|r| r.parts_left).sum();
        let _ = writeln!(
            s,
            "picks: {picked} of {attempts} attempts succeeded ({:.1} %); {} of {parts} parts out of the bins, {left} left",
            100.0 * picked as Real / attempts.max(1) as Real,
            parts - left
        );
        let attempts = || self.runs.iter().flat_map(|r| r.attempts.iter());
        let mm: Vec<Real> = attempts().filter_map(|a| a.grasp_error).map(|e| e.0).collect();
        if !mm.is_empty() {
            let slip: Vec<Real> = attempts().filter(|a| a.success).map(|a| a.slip_mm).collect();
            let _ = writeln!(
                s,
                "grasp accuracy (the part in the hand against the plan, {} picks): median {:.2} mm, p95 {:.2} mm; slip while held: median {:.3} mm, max {:.3} mm",
                mm.len(),
                median(&mm),
                quantile(&mm, 0.95),
                median(&slip),
                slip.iter().copied().fold(0.0, Real::max)
            );
        }
        let mut by_stage: std::collections::BTreeMap<String, usize> = std::collections::BTreeMap::new();
        for stage in attempts().filter_map(|a| a.failed_at) {
            *by_stage.entry(format!("{stage:?}").to_lowercase()).or_default() += 1;
        }
        if !by_stage.is_empty() {
            let list: Vec<String> = by_stage.iter().map(|(k, v)| format!("{k} {v}")).collect();
            let _ = writeln!(s, "failed picks by stage: {}", list.join(", "));
        }
        let walls: Vec<Real> = attempts().map(|a| a.pick_wall_s * 1e3).collect();
        if !walls.is_empty() {
            let _ = writeln!(
                s,
                "simulated pick (rapier: closing, lift 10 cm, hold 1 s; the bin settling again): median {:.0} ms, max {:.0} ms wall",
                median(&walls),
                walls.iter().copied().fold(0.0, Real::max)
            );
        }
        for (k, r) in self.runs.iter().enumerate() {
            let failures: Vec<String> = r
                .attempts
                .iter()
                .filter_map(|a| a.failure.as_ref().map(|f| format!("object {}: {}", a.object, failure_text(f))))
                .collect();
            let _ = writeln!(
                s,
                "  bin {k}: {}/{} picked in {} attempts, {} left, {:?}, {:.1} s{}",
                r.picked(),
                r.parts_at_start,
                r.attempts.len(),
                r.parts_left,
                r.ending,
                r.wall_s,
                if failures.is_empty() { String::new() } else { format!("; failed: {}", failures.join(", ")) }
            );
        }
    }

    /// The belts' picks and the piston cell's compute.
    fn write_belts(&self, s: &mut String) {
        if self.belt_runs.is_empty() {
            return;
        }
        let total: usize = self.belt_runs.iter().map(|r| r.pistons_at_start).sum();
        let picked: usize = self.belt_runs.iter().map(PistonRobotReport::picked).sum();
        let pushes: Vec<&crate::robot::PistonAttempt> =
            self.belt_runs.iter().flat_map(|r| r.attempts.iter().filter(|a| a.pushed)).collect();
        let _ = writeln!(
            s,
            "piston cell: {} belt(s) of {} pistons ({} lying): {picked} of {total} picked ({:.1} %), {} of {} pushed pistons picked after their push",
            self.belt_runs.len(),
            self.pistons.0,
            self.pistons.1,
            100.0 * picked as Real / total.max(1) as Real,
            pushes.iter().filter(|a| a.success).count(),
            pushes.len()
        );
        for (k, r) in self.belt_runs.iter().enumerate() {
            let _ = writeln!(
                s,
                "  belt {k}: {}/{} picked in {} rounds, {} left, {:?}, {:.1} s",
                r.picked(),
                r.pistons_at_start,
                r.rounds,
                r.pistons_left,
                r.ending,
                r.wall_s
            );
        }
        let _ = writeln!(s, "piston cell compute per capture (ms, median / max):");
        let rows =
            [("detect", self.stage_times("belt", |t| t.locate_ms)), ("plan", self.stage_times("belt", |t| t.plan_ms))];
        write_rows(s, &rows, 2);
    }

    /// The protocol's round trips seen by the simulated robots.
    fn write_round_trips(&self, s: &mut String) {
        let rt: Vec<&crate::robot::RoundTrips> =
            self.runs.iter().flat_map(|r| r.attempts.iter().map(|a| &a.round_trips)).collect();
        if !rt.is_empty() {
            let _ = writeln!(s, "bin cell protocol round trips on loopback (ms, median / max):");
            let rows = [
                ("capture", rt.iter().map(|r| r.capture_ms).collect::<Vec<_>>()),
                ("next_object", rt.iter().map(|r| r.next_object_ms).collect()),
                ("grasp", rt.iter().map(|r| r.grasp_ms).collect()),
                ("report", rt.iter().map(|r| r.report_ms).collect()),
            ];
            write_rows(s, &rows, 3);
        }
        let prt: Vec<&crate::robot::RoundTrips> =
            self.belt_runs.iter().flat_map(|r| r.attempts.iter().map(|a| &a.round_trips)).collect();
        if !prt.is_empty() {
            let captures: Vec<Real> = self.belt_runs.iter().flat_map(|r| r.capture_ms.iter().copied()).collect();
            let pushes: Vec<Real> = prt.iter().map(|r| r.next_object_ms).filter(|&t| t > 0.0).collect();
            let _ = writeln!(s, "piston cell protocol round trips on loopback (ms, median / max):");
            let rows = [
                ("capture", captures),
                ("push", pushes),
                ("grasp", prt.iter().map(|r| r.grasp_ms).collect()),
                ("report", prt.iter().map(|r| r.report_ms).collect()),
            ];
            write_rows(s, &rows, 3);
        }
    }
}

/// Rows of `name  median / max` with `decimals` decimals.
fn write_rows(s: &mut String, rows: &[(&str, Vec<Real>)], decimals: usize) {
    for (name, v) in rows {
        let max = v.iter().copied().fold(0.0, Real::max);
        let _ = writeln!(s, "  {name:<11} {:8.*} / {:8.*}", decimals, median(v), decimals, max);
    }
}

fn failure_text(f: &binpick_sim::bin_world::PickFailure) -> String {
    use binpick_sim::bin_world::PickFailure;
    match f {
        PickFailure::Collision { gripper_part, obstacle } => format!("approach: the {gripper_part} hit {obstacle}"),
        PickFailure::Empty => "closing: nothing between the fingers".into(),
        PickFailure::Several { parts } => format!("lift: {parts} parts came up"),
        PickFailure::Slipped => "lift: the part slipped out".into(),
        PickFailure::Dropped => "hold: the part fell out".into(),
    }
}

/// The `q` quantile (nearest rank; NaN for none).
pub fn quantile(v: &[Real], q: Real) -> Real {
    if v.is_empty() {
        return Real::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(Real::total_cmp);
    s[((s.len() - 1) as Real * q.clamp(0.0, 1.0)).round() as usize]
}

/// The median (NaN for none).
pub fn median(v: &[Real]) -> Real {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    match v.len() {
        0 => Real::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// The demo's cell configuration, with its files written into `dir`.
///
/// # Errors
/// [`CellError::Output`] when the folder cannot be written.
pub fn write_demo_config(
    dir: &Path,
    t_base_cam: [[Real; 4]; 4],
    count: usize,
    seed: u64,
    part: Option<&DemoPart>,
) -> Result<CellConfig> {
    let part_toml = match part {
        None => "[[parts]]\nname = \"gear\"\nmesh = \"builtin:gear\"\ngrasps = \"gear.grasps.toml\"\n".to_string(),
        Some(p) => {
            let abs = |f: &Path| {
                std::path::absolute(f)
                    .map_err(|e| CellError::config(format!("{}: {e}", f.display())))
                    .map(|a| a.to_string_lossy().into_owned())
            };
            let name = p.mesh.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "part".into());
            format!(
                "[[parts]]\nname = {:?}\nmesh = {:?}\nmesh_unit = {:?}\ngrasps = {:?}\n",
                name,
                abs(&p.mesh)?,
                p.mesh_unit,
                abs(&p.grasps)?
            )
        }
    };
    let gripper = match part.and_then(|p| p.gripper.as_ref()) {
        Some(g) => std::fs::read_to_string(g).map_err(|e| CellError::config(format!("{}: {e}", g.display())))?,
        None => SAMPLE_GRIPPER.to_string(),
    };
    write_config(
        dir,
        &[("gripper.toml", &gripper), ("gear.grasps.toml", SAMPLE_GEAR_GRASPS)],
        "the simulated bin",
        &format!("kind = \"sim\"\ncount = {count}\nseed = {seed}"),
        &t_base_cam,
        &format!("[plan]\napproach = 0.1\nmax_parts = 16\n\n{part_toml}"),
    )
}

/// The piston demo's cell configuration (`sim_belt` source, binpick's default piston), with its
/// files written into `dir`.
///
/// # Errors
/// [`CellError::Output`] when the folder cannot be written.
pub fn write_piston_demo_config(
    dir: &Path,
    t_base_cam: [[Real; 4]; 4],
    pistons: usize,
    facing_forward: usize,
    seed: u64,
) -> Result<CellConfig> {
    write_config(
        dir,
        &[("gripper.toml", SAMPLE_GRIPPER), ("piston.toml", SAMPLE_PISTON)],
        "a simulated belt of pistons",
        &format!("kind = \"sim_belt\"\npistons = {pistons}\nfacing_forward = {facing_forward}\nseed = {seed}"),
        &t_base_cam,
        "[[parts]]\nname = \"piston\"\nkind = \"piston\"\npiston = \"piston.toml\"\n\n\
         # The piston's own pin gripper is in piston.toml; the cell still names a gripper for `select`.\n",
    )
}

/// Writes `files` and a `cell.toml` (server on a free loopback port, `source`, `T_base_cam`,
/// `body`, the sample gripper) into `dir`, and reads it back.
fn write_config(
    dir: &Path,
    files: &[(&str, &str)],
    what: &str,
    source: &str,
    t_base_cam: &[[Real; 4]; 4],
    body: &str,
) -> Result<CellConfig> {
    let fail = |e: binpick_io::IoError| CellError::output("the demo's configuration", e);
    binpick_io::write::create_dir_all(dir).map_err(fail)?;
    for (name, text) in files {
        binpick_io::write::write_bytes(&dir.join(name), text.as_bytes()).map_err(fail)?;
    }
    let rows: Vec<String> =
        t_base_cam.iter().map(|r| format!("    [{}, {}, {}, {}],", r[0], r[1], r[2], r[3])).collect();
    let text = format!(
        "# A cell of `binpick demo`: {what} as the source, the robot's base where binpick's simulated\n\
         # robot stands. `binpick serve --config` this file to run the same cell.\n\
         [server]\nlisten = \"127.0.0.1:0\"\nrequest_timeout_s = 30.0\nidle_timeout_s = 120.0\n\n\
         [source]\n{source}\n\n[camera]\nt_base_cam = [\n{}\n]\n\n{body}\n\
         [[grippers]]\nname = \"parallel jaw\"\nfile = \"gripper.toml\"\n",
        rows.join("\n"),
    );
    let path = dir.join("cell.toml");
    binpick_io::write::write_bytes(&path, text.as_bytes()).map_err(fail)?;
    CellConfig::read(&path)
}

/// A server for a cell, on a free loopback port: its address and how to stop it.
async fn start_server(
    cell: &Arc<Cell>,
) -> Result<(String, tokio::sync::oneshot::Sender<()>, tokio::task::JoinHandle<Result<()>>)> {
    let server = Server::bind(Arc::clone(cell), "127.0.0.1:0").await?;
    let addr = server.local_addr()?.to_string();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let serving = tokio::spawn(server.run(async {
        let _ = stop_rx.await;
    }));
    Ok((addr, stop_tx, serving))
}

/// The captures a cell made since they were last taken (for the report and its overlays).
#[derive(Default)]
struct Collected(Mutex<Vec<Arc<CaptureRecord>>>);

impl Watcher for Collected {
    fn capture_done(self: Arc<Self>, _cell: Arc<Cell>, record: Arc<CaptureRecord>) {
        if let Ok(mut v) = self.0.lock() {
            v.push(record);
        }
    }
}

/// Watches `cell` for the report, and for `watchers`.
fn watched(cell: &Cell, watchers: &[Arc<dyn Watcher>]) -> Arc<Collected> {
    let collected = Arc::new(Collected::default());
    cell.watch(Arc::clone(&collected) as Arc<dyn Watcher>);
    for w in watchers {
        cell.watch(Arc::clone(w));
    }
    collected
}

/// Takes the captures a cell made and adds them to the report (`kind`, the bin's or belt's
/// index), writing overlays while fewer than the limit have been written for this cell.
fn record_captures(
    cell: &Cell,
    collected: &Collected,
    (kind, index): (&'static str, usize),
    captures: &mut Vec<CaptureSummary>,
    overlays: &mut Overlays,
) -> Result<()> {
    let records = std::mem::take(&mut *collected.0.lock().map_err(|_| CellError::Pipeline("poisoned".into()))?);
    for c in &records {
        let (found, pickable) = c.view.counts();
        captures.push(CaptureSummary {
            cell: kind,
            bin: index,
            capture: c.capture,
            found,
            pickable,
            times: c.view.times(),
        });
        if overlays.written < overlays.limit {
            overlays.written += 1;
            write_overlay(&overlays.dir.join(format!("{kind}{index:02}_capture{:03}.png", c.capture)), c, cell)?;
        }
    }
    Ok(())
}

/// Runs the demo (module docs); `progress` hears about every bin and belt as it finishes.
///
/// # Errors
/// [`CellError`] when the report folder cannot be written or the cell fails.
pub async fn run_demo(o: &DemoOptions, progress: impl Fn(&str)) -> Result<DemoReport> {
    let mesh = check_demo(o)?;
    // Before anything is written: a recording that cannot be made stops the demo here.
    let recording = o.rerun.as_deref().map(crate::recording::Recording::create).transpose()?.map(Arc::new);
    let overlays = Overlays { dir: o.out.join("overlays"), limit: o.overlays, written: 0 };
    if o.overlays > 0 {
        binpick_io::write::create_dir_all(&overlays.dir).map_err(|e| CellError::output("the overlays' folder", e))?;
    }
    // One web view for the whole demo: the bin cell, then the piston cell, are attached to it.
    let web = match &o.web {
        Some(config) => {
            let hub = Arc::new(crate::web::WebHub::new());
            let server = crate::web::WebServer::bind(Arc::clone(&hub), config).await?;
            progress(&format!("web view: http://{}/", server.local_addr()?));
            let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
            let serving = tokio::spawn(server.run(async {
                let _ = stop_rx.await;
            }));
            Some((hub, stop_tx, serving))
        }
        None => None,
    };
    let mut watchers: Vec<Arc<dyn Watcher>> = Vec::new();
    if let Some((hub, _, _)) = &web {
        watchers.push(Arc::clone(hub) as Arc<dyn Watcher>);
    }
    if let (Some(r), Some(path)) = (&recording, &o.rerun) {
        progress(&format!("recording every capture for the rerun viewer into {}", path.display()));
        watchers.push(Arc::clone(r) as Arc<dyn Watcher>);
    }
    let mut captures = Vec::new();
    // Each cell writes up to `o.overlays` of its own.
    let runs = match o.bins {
        0 => Vec::new(),
        _ => run_bins(o, &mesh, &watchers, &mut captures, &mut overlays.clone(), &progress).await?,
    };
    let belt_runs = match o.belts {
        0 => Vec::new(),
        _ => run_belts(o, &watchers, &mut captures, &mut overlays.clone(), &progress).await?,
    };
    let recording = recording.map(|r| r.finish()).transpose()?;
    if let Some((_, stop, serving)) = web {
        if o.web_linger_s > 0.0 {
            tokio::time::sleep(std::time::Duration::from_secs_f64(o.web_linger_s.min(3600.0))).await;
        }
        let _ = stop.send(());
        let _ = serving.await;
    }
    let report = DemoReport {
        bins: o.bins,
        count: o.count,
        seed: o.seed,
        encoding: match o.encoding {
            Encoding::Frames => "frames".into(),
            Encoding::Json => "JSON lines".into(),
        },
        captures,
        runs,
        pistons: (o.pistons, o.facing_forward),
        belt_runs,
        recording,
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| CellError::Pipeline(e.to_string()))?;
    let fail = |e: binpick_io::IoError| CellError::output("the demo's report", e);
    binpick_io::write::write_bytes(&o.out.join("report.json"), json.as_bytes()).map_err(fail)?;
    binpick_io::write::write_bytes(&o.out.join("summary.txt"), report.summary().as_bytes()).map_err(fail)?;
    Ok(report)
}

/// Where a cell's overlays go, how many it may write, how many it has.
#[derive(Debug, Clone)]
struct Overlays {
    dir: PathBuf,
    limit: usize,
    written: usize,
}

/// The options' ranges, and the bins' part, read and checked before anything is written.
fn check_demo(o: &DemoOptions) -> Result<binpick_core::Mesh> {
    if !(o.bins <= 100 && o.belts <= 100 && o.bins + o.belts >= 1) {
        return Err(CellError::config(format!("bins = {}, belts = {}: 0 to 100 each, not both 0", o.bins, o.belts)));
    }
    if !(1..=60).contains(&o.count) {
        return Err(CellError::config(format!("count = {}: must be 1 to 60", o.count)));
    }
    if !(1..=12).contains(&o.pistons) || o.facing_forward > o.pistons {
        return Err(CellError::config(format!(
            "pistons = {}, facing forward = {}: 1 to 12 pistons, at most all lying",
            o.pistons, o.facing_forward
        )));
    }
    match &o.part {
        None => binpick_sim::shapes::gear(&Default::default()).map_err(|e| CellError::config(e.to_string())),
        Some(p) => {
            let bad = |e: &dyn std::fmt::Display| CellError::config(format!("the demo's part: {e}"));
            let mesh = binpick_io::mesh::read_mesh_scaled(&p.mesh, p.mesh_unit).map_err(|e| bad(&e))?;
            binpick_locate::check_part_size(mesh.diameter()).map_err(|e| bad(&format!("{}: {e}", p.mesh.display())))?;
            if !p.grasps.is_file() {
                return Err(bad(&format!("{}: no such grasps file", p.grasps.display())));
            }
            if let Some(g) = &p.gripper {
                let file: binpick_grasp::GripperFile = binpick_io::config::read_toml(g).map_err(|e| bad(&e))?;
                file.into_gripper().map_err(|e| bad(&format!("{}: {e}", g.display())))?;
            }
            Ok(mesh)
        }
    }
}

/// The bin cell: a served cell over a simulated bin, emptied by the simulated robot, one bin
/// after another.
async fn run_bins(
    o: &DemoOptions,
    mesh: &binpick_core::Mesh,
    watchers: &[Arc<dyn Watcher>],
    captures: &mut Vec<CaptureSummary>,
    overlays: &mut Overlays,
    progress: &impl Fn(&str),
) -> Result<Vec<RobotReport>> {
    // The bin's camera is the same for every bin: T_base_cam from the first.
    let first = sim_bin(mesh, o.count, o.seed, o.pile)?;
    let config = write_demo_config(
        &o.out.join("cell"),
        pose_to_rows(&sim_t_base_cam(&first)),
        o.count,
        o.seed,
        o.part.as_ref(),
    )?;
    let world = Arc::new(Mutex::new(first));
    let cell = Arc::new(Cell::new(&config, Some(Source::Sim(Arc::clone(&world))))?);
    let collected = watched(&cell, watchers);
    let gripper = cell.grippers()[0].gripper.clone();
    let (addr, stop, serving) = start_server(&cell).await?;
    let mut client = Client::connect(&addr, o.encoding).await?;
    let mut runs = Vec::new();
    for bin in 0..o.bins {
        if bin > 0 {
            let w = sim_bin(mesh, o.count, o.seed + bin as u64, o.pile)?;
            *world.lock().map_err(|_| CellError::Pipeline("the simulated bin was poisoned".into()))? = w;
        }
        let report =
            run_pick_cycles(&mut client, &world, &gripper, &sim_t_world_base(), &RobotOptions::default()).await?;
        record_captures(&cell, &collected, ("bin", bin), captures, overlays)?;
        progress(&format!(
            "bin {bin}: {}/{} picked in {} attempts ({:.1} s)",
            report.picked(),
            report.parts_at_start,
            report.attempts.len(),
            report.wall_s
        ));
        runs.push(report);
    }
    drop(client);
    let _ = stop.send(());
    let _ = serving.await;
    Ok(runs)
}

/// The piston cell: a served cell over a simulated belt, cleared by the simulated robot, one
/// belt after another.
async fn run_belts(
    o: &DemoOptions,
    watchers: &[Arc<dyn Watcher>],
    captures: &mut Vec<CaptureSummary>,
    overlays: &mut Overlays,
    progress: &impl Fn(&str),
) -> Result<Vec<PistonRobotReport>> {
    let spec: binpick_grasp::piston::PistonSpec =
        toml::from_str(SAMPLE_PISTON).map_err(|e| CellError::config(format!("the sample piston: {e}")))?;
    let first = BeltWorld::new(&spec, o.pistons, o.facing_forward, o.seed)?;
    // The belt frame is the piston cell's world; the robot stands where it stands by the bin.
    let t_base_cam = sim_t_world_base().inverse() * first.t_belt_cam();
    let config = write_piston_demo_config(
        &o.out.join("piston-cell"),
        pose_to_rows(&t_base_cam),
        o.pistons,
        o.facing_forward,
        o.seed,
    )?;
    let world = Arc::new(Mutex::new(first));
    let cell = Arc::new(Cell::new(&config, Some(Source::Belt(Arc::clone(&world))))?);
    let collected = watched(&cell, watchers);
    let (addr, stop, serving) = start_server(&cell).await?;
    let mut client = Client::connect(&addr, o.encoding).await?;
    let mut belt_runs = Vec::new();
    for belt in 0..o.belts {
        if belt > 0 {
            let w = BeltWorld::new(&spec, o.pistons, o.facing_forward, o.seed + belt as u64)?;
            *world.lock().map_err(|_| CellError::Pipeline("the simulated belt was poisoned".into()))? = w;
        }
        let report = run_piston_cycles(&mut client, &world, &sim_t_world_base(), crate::piston::MAX_ROUNDS).await?;
        record_captures(&cell, &collected, ("belt", belt), captures, overlays)?;
        progress(&format!(
            "belt {belt}: {}/{} pistons picked in {} rounds ({:.1} s)",
            report.picked(),
            report.pistons_at_start,
            report.rounds,
            report.wall_s
        ));
        belt_runs.push(report);
    }
    drop(client);
    let _ = stop.send(());
    let _ = serving.await;
    Ok(belt_runs)
}

/// Writes a capture's overlay ([`crate::overlay::capture_overlay`]).
fn write_overlay(path: &Path, c: &CaptureRecord, cell: &Cell) -> Result<()> {
    let Some(img) = crate::overlay::capture_overlay(c, cell) else { return Ok(()) };
    binpick_io::image::write_rgb8(path, &img).map_err(|e| CellError::output("an overlay", e))
}
