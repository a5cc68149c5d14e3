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
use image::Rgb;
use serde::Serialize;

use crate::client::{Client, Encoding};
use crate::config::CellConfig;
use crate::error::{CellError, Result};
use crate::pipeline::StageTimes;
use crate::robot::{run_pick_cycles, RobotOptions, RobotReport};
use crate::server::{CaptureRecord, Cell, Server};
use crate::source::{sim_t_base_cam, sim_t_world_base, sim_world, Source};

/// binpick's sample parallel-jaw gripper.
pub const SAMPLE_GRIPPER: &str = include_str!("../../../samples/gripper.toml");
/// binpick's sample key grasp frames of the built-in gear.
pub const SAMPLE_GEAR_GRASPS: &str = include_str!("../../../samples/gear.grasps.toml");

/// binpick's sample gripper, parsed.
///
/// # Errors
/// None in practice (the sample is checked by the tests).
pub fn sample_gripper() -> Result<binpick_grasp::Gripper> {
    let file: binpick_grasp::GripperFile =
        toml::from_str(SAMPLE_GRIPPER).map_err(|e| CellError::Config(format!("the sample gripper: {e}")))?;
    file.into_gripper().map_err(|e| CellError::Config(format!("the sample gripper: {e}")))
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
    /// Overlay PNGs written (per capture, from the first).
    pub overlays: usize,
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
        }
    }
}

/// One capture in the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaptureSummary {
    /// The bin.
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
}

impl DemoReport {
    /// Attempts and successful picks over all bins.
    pub fn picks(&self) -> (usize, usize) {
        let attempts = self.runs.iter().map(|r| r.attempts.len()).sum();
        (attempts, self.runs.iter().map(RobotReport::picked).sum())
    }

    /// The text summary.
    pub fn summary(&self) -> String {
        let (attempts, picked) = self.picks();
        let parts: usize = self.runs.iter().map(|r| r.parts_at_start).sum();
        let left: usize = self.runs.iter().map(|r| r.parts_left).sum();
        let mut s = String::new();
        let _ = writeln!(
            s,
            "binpick demo: {} bin(s) of {} gears (seed {}), robot speaking {}",
            self.bins, self.count, self.seed, self.encoding
        );
        let _ = writeln!(
            s,
            "picks: {picked} of {attempts} attempts succeeded ({:.1} %); {} of {parts} parts out of the bins, {left} left",
            100.0 * picked as Real / attempts.max(1) as Real,
            parts - left
        );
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
        let col = |f: fn(&StageTimes) -> Real| -> Vec<Real> { self.captures.iter().map(|c| f(&c.times)).collect() };
        let _ = writeln!(s, "cell compute per capture (ms, median / max over {} captures):", self.captures.len());
        for (name, v) in [
            ("scan", col(|t| t.scan_ms)),
            ("locate", col(|t| t.locate_ms)),
            ("grasp plan", col(|t| t.plan_ms)),
            ("total", col(|t| t.total_ms)),
        ] {
            let _ = writeln!(s, "  {name:<11} {:8.1} / {:8.1}", median(&v), v.iter().copied().fold(0.0, Real::max));
        }
        let rt: Vec<&crate::robot::RoundTrips> =
            self.runs.iter().flat_map(|r| r.attempts.iter().map(|a| &a.round_trips)).collect();
        let _ = writeln!(s, "protocol round trips on loopback (ms, median / max):");
        for (name, v) in [
            ("capture", rt.iter().map(|r| r.capture_ms).collect::<Vec<_>>()),
            ("next_object", rt.iter().map(|r| r.next_object_ms).collect()),
            ("grasp", rt.iter().map(|r| r.grasp_ms).collect()),
            ("report", rt.iter().map(|r| r.report_ms).collect()),
        ] {
            let _ = writeln!(s, "  {name:<11} {:8.3} / {:8.3}", median(&v), v.iter().copied().fold(0.0, Real::max));
        }
        s
    }
}

fn failure_text(f: &binpick_sim::bin_world::PickFailure) -> String {
    use binpick_sim::bin_world::PickFailure;
    match f {
        PickFailure::Collision { gripper_part, obstacle } => format!("{gripper_part} hit {obstacle}"),
        PickFailure::Empty => "closed on nothing".into(),
        PickFailure::Several { parts } => format!("{parts} parts between the jaws"),
    }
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
/// [`CellError::Io`] when the folder cannot be written.
pub fn write_demo_config(dir: &Path, t_base_cam: [[Real; 4]; 4], count: usize, seed: u64) -> Result<CellConfig> {
    let fail = |e: binpick_io::IoError| CellError::Config(e.to_string());
    binpick_io::write::create_dir_all(dir).map_err(fail)?;
    binpick_io::write::write_bytes(&dir.join("gripper.toml"), SAMPLE_GRIPPER.as_bytes()).map_err(fail)?;
    binpick_io::write::write_bytes(&dir.join("gear.grasps.toml"), SAMPLE_GEAR_GRASPS.as_bytes()).map_err(fail)?;
    let rows = |r: &[Real; 4]| format!("[{}, {}, {}, {}]", r[0], r[1], r[2], r[3]);
    let text = format!(
        "# The cell of `binpick demo`: the simulated bin as the source, the robot's base where binpick's\n\
         # simulated robot stands. `binpick serve --config` this file to run the same cell.\n\
         [server]\nlisten = \"127.0.0.1:0\"\nrequest_timeout_s = 30.0\nidle_timeout_s = 120.0\n\n\
         [source]\nkind = \"sim\"\ncount = {count}\nseed = {seed}\n\n\
         [camera]\nt_base_cam = [\n    {},\n    {},\n    {},\n    {},\n]\n\n\
         [plan]\napproach = 0.1\nmax_parts = 16\n\n\
         [[parts]]\nname = \"gear\"\nmesh = \"builtin:gear\"\ngrasps = \"gear.grasps.toml\"\n\n\
         [[grippers]]\nname = \"parallel jaw\"\nfile = \"gripper.toml\"\n",
        rows(&t_base_cam[0]),
        rows(&t_base_cam[1]),
        rows(&t_base_cam[2]),
        rows(&t_base_cam[3]),
    );
    let path = dir.join("cell.toml");
    binpick_io::write::write_bytes(&path, text.as_bytes()).map_err(fail)?;
    CellConfig::read(&path)
}

/// Runs the demo (module docs); `progress` hears about every bin as it finishes.
///
/// # Errors
/// [`CellError`] when the report folder cannot be written or the cell fails.
pub async fn run_demo(o: &DemoOptions, progress: impl Fn(usize, &RobotReport)) -> Result<DemoReport> {
    if !(1..=100).contains(&o.bins) {
        return Err(CellError::Config(format!("bins = {}: must be 1 to 100", o.bins)));
    }
    if !(1..=60).contains(&o.count) {
        return Err(CellError::Config(format!("count = {}: must be 1 to 60", o.count)));
    }
    let cell_dir = o.out.join("cell");
    // The bin's camera is the same for every bin: T_base_cam from the first.
    let mesh = binpick_sim::shapes::gear(&Default::default()).map_err(|e| CellError::Config(e.to_string()))?;
    let first = sim_world(&mesh, o.count, o.seed)?;
    let config = write_demo_config(&cell_dir, pose_to_rows(&sim_t_base_cam(&first)), o.count, o.seed)?;
    let world = Arc::new(Mutex::new(first));
    let cell = Arc::new(Cell::new(&config, Some(Source::Sim(Arc::clone(&world))))?);
    let gripper = cell.grippers()[0].gripper.clone();
    let server = Server::bind(Arc::clone(&cell), "127.0.0.1:0").await?;
    let addr = server.local_addr()?.to_string();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let serving = tokio::spawn(server.run(async {
        let _ = stop_rx.await;
    }));
    let overlay_dir = o.out.join("overlays");
    if o.overlays > 0 {
        binpick_io::write::create_dir_all(&overlay_dir).map_err(|e| CellError::Config(e.to_string()))?;
    }
    let mut captures = Vec::new();
    let mut runs = Vec::new();
    let mut client = Client::connect(&addr, o.encoding).await?;
    for bin in 0..o.bins {
        if bin > 0 {
            let w = sim_world(&mesh, o.count, o.seed + bin as u64)?;
            *world.lock().map_err(|_| CellError::Pipeline("the simulated bin was poisoned".into()))? = w;
        }
        let observed = Arc::new(Mutex::new(Vec::<CaptureRecord>::new()));
        cell.set_observer(Some(Box::new({
            let observed = Arc::clone(&observed);
            move |c: &CaptureRecord| {
                if let Ok(mut v) = observed.lock() {
                    v.push(c.clone());
                }
            }
        })));
        let report =
            run_pick_cycles(&mut client, &world, &gripper, &sim_t_world_base(), &RobotOptions::default()).await?;
        cell.set_observer(None);
        let records = std::mem::take(&mut *observed.lock().map_err(|_| CellError::Pipeline("poisoned".into()))?);
        for c in &records {
            captures.push(CaptureSummary {
                bin,
                capture: c.capture,
                found: c.perception.objects.len(),
                pickable: c.perception.objects.iter().filter(|p| p.grasp.is_some()).count(),
                times: c.perception.times,
            });
            if captures.len() <= o.overlays {
                let path = overlay_dir.join(format!("bin{bin:02}_capture{:03}.png", c.capture));
                write_overlay(&path, c, &cell)?;
            }
        }
        progress(bin, &report);
        runs.push(report);
    }
    drop(client);
    let _ = stop_tx.send(());
    let _ = serving.await;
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
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| CellError::Pipeline(e.to_string()))?;
    let fail = |e: binpick_io::IoError| CellError::Config(e.to_string());
    binpick_io::write::write_bytes(&o.out.join("report.json"), json.as_bytes()).map_err(fail)?;
    binpick_io::write::write_bytes(&o.out.join("summary.txt"), report.summary().as_bytes()).map_err(fail)?;
    Ok(report)
}

/// The depth image in grey, each located part's visible model points in a colour (the first,
/// the one handed out next, in green) with its rank, and the gripper of the first grasp.
fn write_overlay(path: &Path, c: &CaptureRecord, cell: &Cell) -> Result<()> {
    let cam = &c.scan.camera;
    let mut img = binpick_io::draw::depth_picture(&c.scan.depth);
    let part = &cell.parts()[c.selected.0];
    let gripper = &cell.grippers()[c.selected.1].gripper;
    let project = |p: &binpick_core::Point3| cam.project(p).map(|q| (q.x, q.y));
    for (k, o) in c.perception.objects.iter().enumerate() {
        let colour = match (k, o.grasp.is_some()) {
            (0, true) => Rgb([40, 230, 40]),
            (_, true) => Rgb([60, 140, 255]),
            _ => Rgb([240, 60, 40]),
        };
        for (p, n) in part.model.points().iter().zip(part.model.normals()) {
            let q = o.t_cam_part * p;
            if (o.t_cam_part.rotation * n).dot(&q.coords) < 0.0 {
                if let Some((u, v)) = project(&q) {
                    binpick_io::draw::put(&mut img, u, v, colour);
                }
            }
        }
        if let Some((u, v)) = project(&(o.t_cam_part * part.model.centre())) {
            binpick_io::draw::draw_number(&mut img, u + 4.0, v + 4.0, k, Rgb([255, 255, 255]));
        }
    }
    if let Some(g) = c.perception.objects.first().and_then(|o| o.grasp) {
        for (a, b) in gripper.outline(&g.pose, g.opening) {
            if let (Some(p), Some(q)) = (project(&a), project(&b)) {
                binpick_io::draw::line(&mut img, p, q, Rgb([255, 220, 0]));
            }
        }
    }
    binpick_io::image::write_rgb8(path, &img).map_err(|e| CellError::Config(e.to_string()))
}
