//! Recordings of a cell's work for the rerun viewer (`.rrd` files, `rerun FILE` opens one).
//!
//! A [`Recording`] watches a [`Cell`] ([`Cell::watch`]) and writes every capture on three
//! timelines: `capture` (1, 2, ... over every cell it watches), `cell_capture` (the cell's own
//! capture id, the one the robot was told) and `time` (when it was written):
//!
//! | entity | what |
//! |---|---|
//! | `world` | the robot's base frame, z up |
//! | `world/camera` | the camera at `T_base_cam` |
//! | `world/camera/image` | its pinhole and the capture's overlay (the web view's picture) |
//! | `world/camera/scan` | a bin's depth scan as a cloud (at most 100 000 points) |
//! | `world/camera/located/{first,with_grasp,without_grasp}` | the part's mesh at every pose located, by what the plan made of it (green, blue, red as in the overlay) |
//! | `world/camera/labels` | each located part's rank and score |
//! | `world/camera/gripper` | the gripper at the grasp handed out next (its boxes and cylinders at the planned opening) |
//! | `world/camera/grasps` | the other grasps' approach axes |
//! | `world/camera/image/ellipses`, `world/camera/image/pistons` | a belt's ellipses and pistons (facing, plan) |
//! | `world/camera/belt/pistons` | the pistons on the belt, metres |
//! | `times/{scan,locate,plan,total}_ms`, `counts/{found,planned}` | the capture's stage times and counts |
//! | `journal` | captures, objects handed out, pushes, reports |
//!
//! The robot never waits for it: the cell hands each capture to a thread of the recording's
//! own through a short queue, and a capture that finds the queue full is left out of the
//! recording (counted, and said when it finishes). The file is written as `FILE.partial` and
//! renamed when [`Recording::finish`] has flushed it, so a recording that stopped half-way is
//! never taken for a whole one.
//!
//! Recordings need the `rerun` cargo feature (the rerun SDK is a large dependency); without
//! it [`Recording::create`] says how to get one.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::{CellError, Result};
use crate::server::{CaptureRecord, Cell, Watcher};
use crate::{Reply, Request};

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RecordingSummary {
    /// The file.
    pub path: PathBuf,
    /// Captures written.
    pub captures: usize,
    /// Captures left out (the queue was full).
    pub dropped: usize,
    /// The file's size, bytes.
    pub bytes: u64,
}

/// A recording being written (module docs).
#[derive(Debug)]
pub struct Recording {
    #[cfg(feature = "rerun")]
    inner: imp::Writer,
    #[cfg(not(feature = "rerun"))]
    never: std::convert::Infallible,
}

/// The checks on a recording's path that need no recorder: an `.rrd` file whose folder exists.
fn check_path(path: &Path) -> Result<()> {
    if path.extension().and_then(|e| e.to_str()) != Some("rrd") {
        return Err(CellError::config(format!("the recording `{}`: must be an .rrd file", path.display())));
    }
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(CellError::config(format!(
            "the recording `{}`: its folder `{}` does not exist",
            path.display(),
            dir.display()
        )));
    }
    if path.is_dir() {
        return Err(CellError::config(format!("the recording `{}`: is a folder", path.display())));
    }
    Ok(())
}

impl Recording {
    /// Starts a recording into `path` (written as `path.partial` until [`Recording::finish`]).
    ///
    /// # Errors
    /// [`CellError::Config`] for a path that is no `.rrd` file in an existing folder, or when
    /// binpick was built without the `rerun` feature; [`CellError::File`] when the file cannot
    /// be created.
    pub fn create(path: &Path) -> Result<Recording> {
        check_path(path)?;
        #[cfg(feature = "rerun")]
        {
            Ok(Recording { inner: imp::Writer::create(path)? })
        }
        #[cfg(not(feature = "rerun"))]
        {
            Err(CellError::config(format!(
                "the recording `{}`: this binpick was built without rerun recordings; build it with \
                 `cargo build --release -p binpick --features rerun`",
                path.display()
            )))
        }
    }

    /// Writes what is queued, closes the file and gives it its name.
    ///
    /// # Errors
    /// [`CellError::File`] when the file cannot be flushed or renamed.
    pub fn finish(&self) -> Result<RecordingSummary> {
        #[cfg(feature = "rerun")]
        {
            self.inner.finish()
        }
        #[cfg(not(feature = "rerun"))]
        {
            match self.never {}
        }
    }
}

impl Watcher for Recording {
    fn capture_done(self: Arc<Self>, cell: Arc<Cell>, record: Arc<CaptureRecord>) {
        #[cfg(feature = "rerun")]
        self.inner.capture(cell, record);
        #[cfg(not(feature = "rerun"))]
        {
            let _ = (cell, record);
            match self.never {}
        }
    }

    fn capture_failed(&self, why: &str) {
        #[cfg(feature = "rerun")]
        self.inner.line(format!("capture failed: {why}"), true);
        #[cfg(not(feature = "rerun"))]
        {
            let _ = why;
            match self.never {}
        }
    }

    fn request_done(&self, request: &Request, reply: &Reply) {
        #[cfg(feature = "rerun")]
        if let Some((_, Some(text))) = crate::server::request_event(request, reply) {
            self.inner.line(text, matches!(request, Request::Report { success: false, .. }));
        }
        #[cfg(not(feature = "rerun"))]
        {
            let _ = (request, reply);
            match self.never {}
        }
    }
}

#[cfg(feature = "rerun")]
mod imp {
    use std::path::{Path, PathBuf};
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
    use std::sync::{Arc, Mutex};
    use std::thread::JoinHandle;

    use binpick_core::{Pose, Real};
    use binpick_grasp::Shape;
    use rerun::RecordingStream;
    use tracing::warn;

    use super::RecordingSummary;
    use crate::error::{CellError, Result};
    use crate::overlay::{rank_colour, GRIPPER_COLOUR};
    use crate::server::{CaptureRecord, CaptureView, Cell};

    /// Captures waiting for the writer before the next one is left out.
    const QUEUE: usize = 8;
    /// The most scan points a capture's cloud keeps.
    const MAX_CLOUD: usize = 100_000;

    /// What a bin capture logs and a belt capture does not, and the other way round.
    const BIN_ENTITIES: &[&str] = &[
        "world/camera/scan",
        "world/camera/located",
        "world/camera/labels",
        "world/camera/gripper",
        "world/camera/grasps",
    ];
    const BELT_ENTITIES: &[&str] = &["world/camera/image/ellipses", "world/camera/image/pistons", "world/camera/belt"];

    enum Msg {
        Capture(Arc<Cell>, Arc<CaptureRecord>),
        /// A journal line, whether it is a warning, and when it happened.
        Line(String, bool, std::time::SystemTime),
    }

    /// The queue, the writing thread and the counts.
    pub(super) struct Writer {
        path: PathBuf,
        partial: PathBuf,
        queue: Mutex<Option<SyncSender<Msg>>>,
        thread: Mutex<Option<JoinHandle<std::result::Result<usize, String>>>>,
        dropped: AtomicUsize,
    }

    impl std::fmt::Debug for Writer {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "Recording({})", self.path.display())
        }
    }

    fn file_error(what: String, e: impl std::fmt::Display) -> CellError {
        CellError::file(what, std::io::Error::other(e.to_string()))
    }

    impl Writer {
        pub(super) fn create(path: &Path) -> Result<Writer> {
            let mut partial = path.as_os_str().to_owned();
            partial.push(".partial");
            let partial = PathBuf::from(partial);
            let rec = rerun::RecordingStreamBuilder::new("binpick")
                .save(&partial)
                .map_err(|e| file_error(format!("creating the recording `{}`", partial.display()), e))?;
            let (tx, rx) = sync_channel(QUEUE);
            let thread = std::thread::Builder::new()
                .name("binpick-recording".into())
                .spawn(move || write_all(&rec, &rx))
                .map_err(|e| CellError::file("starting the recording's thread".to_string(), e))?;
            Ok(Writer {
                path: path.to_path_buf(),
                partial,
                queue: Mutex::new(Some(tx)),
                thread: Mutex::new(Some(thread)),
                dropped: AtomicUsize::new(0),
            })
        }

        fn send(&self, msg: Msg) {
            let Ok(q) = self.queue.lock() else { return };
            let Some(tx) = q.as_ref() else { return };
            match tx.try_send(msg) {
                Ok(()) => {}
                Err(TrySendError::Full(Msg::Capture(_, r))) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                    warn!(capture = r.capture, "the recording fell behind: capture left out");
                }
                Err(_) => {}
            }
        }

        pub(super) fn capture(&self, cell: Arc<Cell>, record: Arc<CaptureRecord>) {
            self.send(Msg::Capture(cell, record));
        }

        pub(super) fn line(&self, text: String, warn: bool) {
            self.send(Msg::Line(text, warn, std::time::SystemTime::now()));
        }

        pub(super) fn finish(&self) -> Result<RecordingSummary> {
            // Closing the queue ends the thread once it has written what is queued.
            drop(self.queue.lock().ok().and_then(|mut q| q.take()));
            let thread = self.thread.lock().ok().and_then(|mut t| t.take());
            let Some(thread) = thread else {
                return Err(CellError::Pipeline(format!(
                    "the recording `{}` was finished already",
                    self.path.display()
                )));
            };
            let captures = thread
                .join()
                .map_err(|_| CellError::Pipeline("the recording's thread panicked".into()))?
                .map_err(|e| file_error(format!("writing the recording `{}`", self.partial.display()), e))?;
            std::fs::rename(&self.partial, &self.path).map_err(|e| {
                CellError::file(format!("renaming `{}` to `{}`", self.partial.display(), self.path.display()), e)
            })?;
            let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
            Ok(RecordingSummary {
                path: self.path.clone(),
                captures,
                dropped: self.dropped.load(Ordering::Relaxed),
                bytes,
            })
        }
    }

    impl Drop for Writer {
        /// A recording never finished is not left looking like one: its partial file goes.
        fn drop(&mut self) {
            let queue = self.queue.get_mut().ok().and_then(Option::take);
            if queue.is_some() {
                drop(queue);
                if let Some(t) = self.thread.get_mut().ok().and_then(Option::take) {
                    let _ = t.join();
                }
                let _ = std::fs::remove_file(&self.partial);
            }
        }
    }

    /// The writing thread: every message until the queue closes; the captures written.
    fn write_all(rec: &RecordingStream, rx: &Receiver<Msg>) -> std::result::Result<usize, String> {
        let e = |e: rerun::RecordingStreamError| e.to_string();
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP()).map_err(e)?;
        let (mut captures, mut last_kind) = (0, None);
        while let Ok(msg) = rx.recv() {
            // The time each happened, not when the writer got to it.
            match msg {
                Msg::Capture(cell, record) => {
                    let ended = std::time::Duration::from_millis(record.ended_unix_ms);
                    rec.set_time("time", std::time::UNIX_EPOCH + ended);
                    // One timeline over every cell watched (each cell numbers its own
                    // captures from 1), and the cell's own number beside it.
                    captures += 1;
                    rec.set_time_sequence("capture", captures as i64);
                    rec.set_time_sequence("cell_capture", i64::from(record.capture));
                    let kind = matches!(record.view, CaptureView::Bin { .. });
                    // A bin's entities are not a belt's: those of the other kind go.
                    if last_kind.is_some_and(|k| k != kind) {
                        for path in if kind { BELT_ENTITIES } else { BIN_ENTITIES } {
                            rec.log(*path, &rerun::Clear::recursive()).map_err(e)?;
                        }
                    }
                    last_kind = Some(kind);
                    log_capture(rec, &cell, &record).map_err(e)?;
                }
                Msg::Line(text, warn, at) => {
                    rec.set_time("time", at);
                    let level = if warn { rerun::TextLogLevel::WARN } else { rerun::TextLogLevel::INFO };
                    rec.log("journal", &rerun::TextLog::new(text).with_level(level)).map_err(e)?;
                }
            }
        }
        rec.flush_blocking().map_err(|e| e.to_string())?;
        Ok(captures)
    }

    type Logged = std::result::Result<(), rerun::RecordingStreamError>;

    fn f3(p: &binpick_core::Point3) -> [f32; 3] {
        [p.x as f32, p.y as f32, p.z as f32]
    }

    fn v3(v: &binpick_core::Vector3) -> [f32; 3] {
        [v.x as f32, v.y as f32, v.z as f32]
    }

    fn quat(p: &Pose) -> rerun::Quaternion {
        let q = p.rotation.quaternion();
        rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32])
    }

    fn transform(p: &Pose) -> rerun::Transform3D {
        rerun::Transform3D::from_translation_rotation(v3(&p.translation.vector), quat(p))
    }

    fn log_capture(rec: &RecordingStream, cell: &Cell, c: &CaptureRecord) -> Logged {
        rec.log("world/camera", &transform(&cell.t_base_cam()))?;
        let camera = match &c.view {
            CaptureView::Bin { scan, .. } => &scan.camera,
            CaptureView::Belt { look, .. } => &look.camera,
        };
        // Rerun's pixel (0, 0) is the first pixel's corner; binpick's is its centre.
        rec.log(
            "world/camera/image",
            &rerun::Pinhole::from_focal_length_and_resolution(
                [camera.fx as f32, camera.fy as f32],
                [camera.width as f32, camera.height as f32],
            )
            .with_principal_point([camera.cx as f32 + 0.5, camera.cy as f32 + 0.5]),
        )?;
        if let Some(png) = c.overlay_png(cell) {
            rec.log("world/camera/image", &rerun::EncodedImage::from_file_contents(png.to_vec()))?;
        }
        match &c.view {
            CaptureView::Bin { scan, perception } => log_bin(rec, cell, c, scan, perception)?,
            CaptureView::Belt { look, perception } => log_belt(rec, look, perception)?,
        }
        let t = c.view.times();
        for (name, v) in
            [("scan_ms", t.scan_ms), ("locate_ms", t.locate_ms), ("plan_ms", t.plan_ms), ("total_ms", t.total_ms)]
        {
            rec.log(format!("times/{name}"), &rerun::Scalars::single(v))?;
        }
        let (found, planned) = c.view.counts();
        rec.log("counts/found", &rerun::Scalars::single(found as f64))?;
        rec.log("counts/planned", &rerun::Scalars::single(planned as f64))?;
        rec.log("journal", &rerun::TextLog::new(c.journal_line()))
    }

    /// The scan's valid pixels in the camera frame, every `step`-th row and column so that
    /// at most [`MAX_CLOUD`] remain.
    fn scan_cloud(scan: &crate::pipeline::DepthScan) -> Vec<[f32; 3]> {
        let (w, h) = (scan.depth.width(), scan.depth.height());
        let valid = scan.depth.data().iter().filter(|d| d.is_finite() && **d > 0.0).count();
        let step = ((valid as Real / MAX_CLOUD as Real).sqrt().ceil() as u32).max(1);
        let mut out = Vec::with_capacity(valid / (step * step) as usize + 1);
        for v in (0..h).step_by(step as usize) {
            for u in (0..w).step_by(step as usize) {
                let Some(d) = scan.depth.get(u, v).filter(|d| d.is_finite() && *d > 0.0) else { continue };
                if let Some(p) = scan.camera.unproject(&binpick_core::Point2::new(u as Real, v as Real), d) {
                    out.push(f3(&p));
                }
            }
        }
        out
    }

    /// A belt's pistons: standing up, lying.
    const UP: [u8; 3] = [40, 230, 40];
    const LYING: [u8; 3] = [60, 140, 255];
    /// A belt's ellipses.
    const ELLIPSE: [u8; 3] = [255, 220, 0];

    fn log_bin(
        rec: &RecordingStream,
        cell: &Cell,
        c: &CaptureRecord,
        scan: &crate::pipeline::DepthScan,
        perception: &crate::pipeline::Perception,
    ) -> Logged {
        rec.log("world/camera/scan", &rerun::Points3D::new(scan_cloud(scan)).with_colors([[170u8, 170, 170]]))?;
        let part = cell.parts().get(c.selected.0).and_then(|p| p.bin());
        let objects = &perception.objects;
        // Grouped as the overlay colours them: the one handed out next, others with a grasp,
        // without one (each group by a rank and grasp of its colour).
        let groups = [("first", 0, true), ("with_grasp", 1, true), ("without_grasp", 0, false)];
        for (name, rank, grasp) in groups {
            let colour = rank_colour(rank, grasp);
            let poses: Vec<&Pose> = objects
                .iter()
                .enumerate()
                .filter(|(k, o)| rank_colour(*k, o.grasp.is_some()) == colour)
                .map(|(_, o)| &o.t_cam_part)
                .collect();
            let path = format!("world/camera/located/{name}");
            match part.filter(|_| !poses.is_empty()) {
                Some(part) => {
                    let mesh = &part.mesh;
                    rec.log(
                        path.as_str(),
                        &rerun::Mesh3D::new(mesh.vertices().iter().map(f3))
                            .with_triangle_indices(mesh.faces().iter().copied())
                            .with_albedo_factor(rerun::Rgba32::from_rgb(colour[0], colour[1], colour[2])),
                    )?;
                    rec.log(
                        path.as_str(),
                        &rerun::InstancePoses3D::new()
                            .with_translations(poses.iter().map(|p| v3(&p.translation.vector)))
                            .with_quaternions(poses.iter().map(|p| quat(p))),
                    )?;
                }
                // Nothing in the group this time: an empty mesh shows nothing.
                None => {
                    rec.log(path.as_str(), &rerun::Mesh3D::new(Vec::<[f32; 3]>::new()))?;
                    rec.log(path.as_str(), &rerun::InstancePoses3D::new().with_translations(Vec::<[f32; 3]>::new()))?;
                }
            }
        }
        let centre = part.map_or(binpick_core::Point3::origin(), |p| p.model.centre());
        rec.log(
            "world/camera/labels",
            &rerun::Points3D::new(objects.iter().map(|o| f3(&(o.t_cam_part * centre))))
                .with_labels(objects.iter().enumerate().map(|(k, o)| format!("{k}: {:.2}", o.score)))
                .with_colors(objects.iter().enumerate().map(|(k, o)| rank_colour(k, o.grasp.is_some()))),
        )?;
        let gripper = cell.grippers().get(c.selected.1).map(|g| &g.gripper);
        log_gripper(rec, gripper, objects.first().and_then(|o| o.grasp.as_ref()))?;
        let others: Vec<&Pose> = objects.iter().skip(1).filter_map(|o| o.grasp.as_ref()).map(|g| &g.pose).collect();
        // Each other grasp's tool z (its approach), 3 cm, ending at the TCP.
        rec.log(
            "world/camera/grasps",
            &rerun::Arrows3D::from_vectors(
                others.iter().map(|p| v3(&(p.rotation * binpick_core::Vector3::z() * 0.03))),
            )
            .with_origins(others.iter().map(|p| f3(&(*p * binpick_core::Point3::new(0.0, 0.0, -0.03)))))
            .with_colors([rank_colour(1, true)]),
        )
    }

    /// The gripper's boxes and cylinders at the grasp's pose and opening (empty without one).
    fn log_gripper(
        rec: &RecordingStream,
        gripper: Option<&binpick_grasp::Gripper>,
        grasp: Option<&binpick_grasp::Grasp>,
    ) -> Logged {
        let (mut boxes, mut cylinders) = (Vec::new(), Vec::new());
        if let (Some(g), Some(grasp)) = (gripper, grasp) {
            rec.log("world/camera/gripper", &transform(&grasp.pose))?;
            for part in &g.parts {
                let pose = part.pose_at(grasp.opening);
                match part.shape {
                    Shape::Cuboid { half } => boxes.push((pose, v3(&half))),
                    Shape::Cylinder { radius, half_height } => {
                        cylinders.push((pose, [radius as f32, 2.0 * half_height as f32]))
                    }
                }
            }
        }
        let centre = |p: &Pose| v3(&p.translation.vector);
        rec.log(
            "world/camera/gripper/boxes",
            &rerun::Boxes3D::from_centers_and_half_sizes(
                boxes.iter().map(|(p, _)| centre(p)),
                boxes.iter().map(|(_, h)| *h),
            )
            .with_quaternions(boxes.iter().map(|(p, _)| quat(p)))
            .with_colors([GRIPPER_COLOUR])
            .with_fill_mode(rerun::FillMode::Solid),
        )?;
        rec.log(
            "world/camera/gripper/cylinders",
            &rerun::Cylinders3D::from_lengths_and_radii(
                cylinders.iter().map(|(_, c)| c[1]),
                cylinders.iter().map(|(_, c)| c[0]),
            )
            .with_centers(cylinders.iter().map(|(p, _)| centre(p)))
            .with_quaternions(cylinders.iter().map(|(p, _)| quat(p)))
            .with_colors([GRIPPER_COLOUR])
            .with_fill_mode(rerun::FillMode::Solid),
        )
    }

    /// Points along an ellipse, in rerun's pixel coordinates.
    fn ellipse_strip(e: &binpick_core::Ellipse) -> Vec<[f32; 2]> {
        let (s, c) = e.angle.sin_cos();
        (0..=48)
            .map(|k| {
                let t = std::f64::consts::TAU * k as Real / 48.0;
                let (x, y) = (e.a * t.cos(), e.b * t.sin());
                [(e.cx + c * x - s * y + 0.5) as f32, (e.cy + s * x + c * y + 0.5) as f32]
            })
            .collect()
    }

    fn log_belt(
        rec: &RecordingStream,
        look: &crate::source::BeltImage,
        perception: &crate::piston::PistonPerception,
    ) -> Logged {
        rec.log(
            "world/camera/image/ellipses",
            &rerun::LineStrips2D::new(perception.ellipses.iter().map(ellipse_strip)).with_colors([ELLIPSE]),
        )?;
        let pistons = &perception.pistons;
        let label = |p: &crate::piston::PlannedPiston| {
            let plan = match (&p.action, p.blocked) {
                (_, true) => "push blocked".to_string(),
                (Some(binpick_grasp::piston::PistonAction::StretchGrasp { .. }), false) => "stretch grasp".to_string(),
                (Some(binpick_grasp::piston::PistonAction::PushThenStretchGrasp { .. }), false) => {
                    "push, then stretch grasp".to_string()
                }
                (None, false) => p.no_plan.clone().unwrap_or_else(|| "no plan".into()),
            };
            format!("{}: {plan}", p.facing)
        };
        let colour = |p: &crate::piston::PlannedPiston| if p.facing == "up" { UP } else { LYING };
        rec.log(
            "world/camera/image/pistons",
            &rerun::Points2D::new(pistons.iter().map(|p| [p.pixel[0] as f32 + 0.5, p.pixel[1] as f32 + 0.5]))
                .with_labels(pistons.iter().map(label))
                .with_colors(pistons.iter().map(colour)),
        )?;
        rec.log("world/camera/belt", &transform(&look.t_belt_cam.inverse()))?;
        rec.log(
            "world/camera/belt/pistons",
            &rerun::Points3D::new(pistons.iter().map(|p| [p.position[0] as f32, p.position[1] as f32, 0.0]))
                .with_labels(pistons.iter().map(label))
                .with_colors(pistons.iter().map(colour))
                .with_radii([0.01f32]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_checked_before_anything_is_written() {
        let dir = tempfile::tempdir().unwrap();
        for (path, says) in [
            (dir.path().join("a.txt"), ".rrd"),
            (PathBuf::from("/nonexistent/a.rrd"), "/nonexistent"),
            (dir.path().join("no/such/a.rrd"), "does not exist"),
        ] {
            let e = Recording::create(&path).unwrap_err();
            assert!(e.is_bad_input() && e.message().contains(says), "{path:?}: {}", e.message());
        }
        let folder = dir.path().join("x.rrd");
        std::fs::create_dir(&folder).unwrap();
        assert!(Recording::create(&folder).unwrap_err().message().contains("folder"));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "nothing written");
    }

    #[test]
    #[cfg(not(feature = "rerun"))]
    fn without_the_feature_a_recording_is_refused_with_how_to_get_one() {
        let dir = tempfile::tempdir().unwrap();
        let e = Recording::create(&dir.path().join("a.rrd")).unwrap_err();
        assert!(e.is_bad_input() && e.message().contains("--features rerun"), "{}", e.message());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
