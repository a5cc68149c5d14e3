//! The cell and its TCP server.
//!
//! One port speaks both encodings of [`crate::protocol`]: a connection whose first byte is
//! `B` (the magic word's) speaks frames, any other speaks JSON lines. Each connection is its
//! own task: requests on one connection are answered in order, connections run side by side.
//! A capture runs on a blocking thread; a second capture while one runs is answered `busy`.
//! Every request has the configured time limit (`timeout`; the state is only changed by a
//! request that finishes in time); a client that sends nothing for the idle limit — or stops
//! in the middle of a frame — is disconnected. Malformed frames and lines are answered with
//! their status and the connection goes on. Shutdown stops accepting, lets every connection
//! finish the request it is on, and closes them.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use binpick_core::{pose_to_rows, Pose};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, Semaphore};
use tokio::task::JoinSet;
use tracing::{debug, info, warn};

use crate::config::{CellConfig, PlanConfig, SourceConfig};
use crate::error::{CellError, Result};
use crate::pipeline::{perceive, DepthScan, LoadedGripper, LoadedKind, LoadedPart, Perception, StageTimes};
use crate::piston::{perceive_pistons, piston_records, BeltWorld, PistonPerception};
use crate::protocol::{error_frame, FrameReader, JsonRequest, JsonResponse, MessageType, Reply, Request, Status};
use crate::source::{sim_world, BeltImage, FolderSource, Source};
use crate::state::{CellState, ObjectRecord, Refusal};
use binpick_vision::EllipseDetector;

/// The longest JSON line accepted, bytes.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// One capture as the cell saw it (for reports and overlays).
#[derive(Debug, Clone)]
pub struct CaptureRecord {
    /// Its id.
    pub capture: i32,
    /// What was seen and planned.
    pub view: CaptureView,
    /// The part and gripper it was planned for.
    pub selected: (usize, usize),
    /// When the capture ended (its reply was ready), milliseconds since the Unix epoch.
    pub ended_unix_ms: u64,
    /// Its overlay as PNG, drawn for the first watcher that asks.
    overlay: OverlayPng,
}

#[derive(Clone, Default)]
struct OverlayPng(std::sync::OnceLock<Option<Arc<Vec<u8>>>>);

impl std::fmt::Debug for OverlayPng {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.get().is_some() { "OverlayPng(drawn)" } else { "OverlayPng(not yet)" })
    }
}

impl CaptureRecord {
    /// The capture's overlay ([`crate::overlay::capture_overlay`]) as PNG
    /// ([`crate::overlay::fast_png`]): drawn once, however many watchers ask for it.
    pub fn overlay_png(&self, cell: &Cell) -> Option<Arc<Vec<u8>>> {
        self.overlay
            .0
            .get_or_init(|| {
                crate::overlay::capture_overlay(self, cell).and_then(|img| crate::overlay::fast_png(&img)).map(Arc::new)
            })
            .clone()
    }

    /// The journal's line for it: `capture 3 (sim look 3): 8 found, 7 planned, 412 ms`.
    pub fn journal_line(&self) -> String {
        let (found, planned) = self.view.counts();
        format!(
            "capture {} ({}): {found} found, {planned} planned, {:.0} ms",
            self.capture,
            self.view.name(),
            self.view.times().total_ms
        )
    }
}

/// What an answered request tells whoever follows the cell: the robot's stage in the pick
/// cycle (`perceive`, `next_object`, `execute`, `verify`) and the journal's line for it (none
/// for a capture, whose line is [`CaptureRecord::journal_line`]). `None` for the requests that
/// tell nothing (ping, status, select, a grasp or object refused).
pub fn request_event(request: &Request, reply: &Reply) -> Option<(&'static str, Option<String>)> {
    Some(match (request, reply) {
        (Request::NextObject, Reply::Object { object, score, .. }) => {
            ("next_object", Some(format!("object {object} handed out (score {score:.2})")))
        }
        (Request::Grasp { object }, Reply::Grasp { opening, .. }) => {
            ("execute", Some(format!("grasp of object {object} handed out (opening {:.1} mm)", opening * 1e3)))
        }
        (Request::Push { object }, _) => ("execute", Some(format!("push of object {object} handed out"))),
        (Request::Report { object, success }, _) => {
            ("verify", Some(format!("object {object}: {}", if *success { "picked" } else { "pick failed" })))
        }
        (Request::Capture, _) => ("perceive", None),
        _ => return None,
    })
}

/// What a capture saw and planned.
#[derive(Debug, Clone)]
pub enum CaptureView {
    /// A bin: the depth scan, the located parts and their grasps.
    Bin {
        /// The scan.
        scan: DepthScan,
        /// What was found and planned.
        perception: Perception,
    },
    /// A belt: the image, the pistons and their plans.
    Belt {
        /// The image.
        look: BeltImage,
        /// What was found and planned.
        perception: PistonPerception,
    },
}

impl CaptureView {
    /// Where it came from.
    pub fn name(&self) -> String {
        match self {
            CaptureView::Bin { scan, .. } => scan.name.clone(),
            CaptureView::Belt { .. } => "belt camera".into(),
        }
    }

    /// Its stage times (a belt: detection as `locate_ms`).
    pub fn times(&self) -> StageTimes {
        match self {
            CaptureView::Bin { perception, .. } => perception.times,
            CaptureView::Belt { perception, .. } => StageTimes {
                scan_ms: 0.0,
                locate_ms: perception.detect_s * 1e3,
                plan_ms: perception.plan_s * 1e3,
                total_ms: (perception.detect_s + perception.plan_s) * 1e3,
            },
        }
    }

    /// Objects found, and of them with a plan.
    pub fn counts(&self) -> (usize, usize) {
        match self {
            CaptureView::Bin { perception, .. } => {
                (perception.objects.len(), perception.objects.iter().filter(|o| o.grasp.is_some()).count())
            }
            CaptureView::Belt { perception, .. } => {
                (perception.pistons.len(), perception.pistons.iter().filter(|p| p.action.is_some()).count())
            }
        }
    }
}

/// Something that follows the cell's work as it happens: the operator's web view
/// ([`crate::web::WebHub`]), a recording for a 3-D viewer. The cell tells each watcher about
/// every capture, every capture that failed and every request it answered; a watcher keeps
/// the robot waiting only as long as its method takes, so heavy work (drawing, encoding,
/// writing) goes to a thread of its own.
pub trait Watcher: Send + Sync {
    /// Capture `record` was committed; its answer goes out next.
    fn capture_done(self: Arc<Self>, cell: Arc<Cell>, record: Arc<CaptureRecord>);

    /// A capture failed (`why`).
    fn capture_failed(&self, _why: &str) {}

    /// The cell answered `request` with `reply` (captures come through
    /// [`Watcher::capture_done`]).
    fn request_done(&self, _request: &Request, _reply: &Reply) {}
}

#[derive(Default)]
struct Watchers(Vec<Arc<dyn Watcher>>);

impl std::fmt::Debug for Watchers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Watchers({})", self.0.len())
    }
}

/// The cell: parts, grippers, the source, the calibration and the state.
#[derive(Debug)]
pub struct Cell {
    parts: Vec<LoadedPart>,
    grippers: Vec<LoadedGripper>,
    source: Source,
    t_base_cam: Pose,
    plan: PlanConfig,
    /// `[locate]`, `[grasp]` and `[push]` of cell.toml.
    locate: binpick_locate::LocateOptions,
    grasp: binpick_grasp::PlanOptions,
    push: binpick_grasp::piston::PushOptions,
    state: Mutex<CellState>,
    capture_lock: tokio::sync::Mutex<()>,
    looks: AtomicU64,
    last: Mutex<Option<Arc<CaptureRecord>>>,
    /// Who follows its work (a web view, a recording).
    watchers: Mutex<Watchers>,
    /// The piston cell's ellipse detector, kept between captures with its buffers.
    detector: Mutex<EllipseDetector>,
    request_timeout: Duration,
    idle_timeout: Duration,
    max_clients: usize,
}

impl Cell {
    /// The cell of a configuration with its source (a folder source is opened, a simulated one
    /// made with the first part, unless `source` gives one).
    ///
    /// # Errors
    /// [`CellError::Config`] for files that are missing or wrong.
    pub fn new(config: &CellConfig, source: Option<Source>) -> Result<Cell> {
        config.check()?;
        let (parts, grippers) = crate::pipeline::load(config)?;
        let source = match (source, &config.source) {
            (Some(s), _) => s,
            (None, SourceConfig::Folder { dir, camera, bin }) => {
                Source::Folder(Box::new(FolderSource::new(dir, camera.as_deref(), bin.as_deref())?))
            }
            (None, SourceConfig::Sim { count, seed }) => {
                let part = parts[0].bin().ok_or_else(|| CellError::config("parts[0] is no bin part"))?;
                Source::Sim(Arc::new(Mutex::new(sim_world(&part.mesh, *count, *seed)?)))
            }
            (None, SourceConfig::BeltFolder { dir, camera, belt_distance }) => {
                Source::BeltFolder(Box::new(FolderSource::new(dir, camera.as_deref(), None)?), *belt_distance)
            }
            (None, SourceConfig::SimBelt { pistons, facing_forward, seed }) => {
                let spec = parts[0].piston().ok_or_else(|| CellError::config("parts[0] is no piston"))?;
                Source::Belt(Arc::new(Mutex::new(BeltWorld::new(spec, *pistons, *facing_forward, *seed)?)))
            }
        };
        let state = CellState::open(config.server.journal.as_deref())?;
        Ok(Cell {
            parts,
            grippers,
            source,
            t_base_cam: config.t_base_cam()?,
            plan: config.plan.clone(),
            locate: config.locate,
            grasp: config.grasp,
            push: config.push,
            state: Mutex::new(state),
            capture_lock: tokio::sync::Mutex::new(()),
            looks: AtomicU64::new(0),
            last: Mutex::new(None),
            watchers: Mutex::new(Watchers::default()),
            detector: Mutex::new(
                EllipseDetector::new(config.detect)
                    .map_err(|e| CellError::config(format!("the ellipse detector: {e}")))?,
            ),
            request_timeout: Duration::from_secs_f64(config.server.request_timeout_s),
            idle_timeout: Duration::from_secs_f64(config.server.idle_timeout_s),
            max_clients: config.server.max_clients,
        })
    }

    /// The parts.
    pub fn parts(&self) -> &[LoadedPart] {
        &self.parts
    }

    /// The grippers.
    pub fn grippers(&self) -> &[LoadedGripper] {
        &self.grippers
    }

    /// `T_base_cam`.
    pub fn t_base_cam(&self) -> Pose {
        self.t_base_cam
    }

    /// The last capture.
    pub fn last_capture(&self) -> Option<CaptureRecord> {
        self.last.lock().ok().and_then(|l| l.as_deref().cloned())
    }

    /// Lets `watcher` hear about every capture and answer from now on. Without one the cell
    /// does no work for watchers.
    pub fn watch(&self, watcher: Arc<dyn Watcher>) {
        if let Ok(mut w) = self.watchers.lock() {
            w.0.push(watcher);
        }
    }

    fn watchers(&self) -> Vec<Arc<dyn Watcher>> {
        self.watchers.lock().map(|w| w.0.clone()).unwrap_or_default()
    }

    fn state(&self) -> std::result::Result<std::sync::MutexGuard<'_, CellState>, Refusal> {
        self.state.lock().map_err(|_| (Status::Internal, "the cell's state lock was poisoned".into()))
    }

    /// Answers a request.
    ///
    /// # Errors
    /// The status to answer with and why.
    pub async fn handle(self: &Arc<Self>, request: Request) -> std::result::Result<Reply, Refusal> {
        let reply = self.answer_request(request).await;
        if let Ok(reply) = &reply {
            for w in self.watchers() {
                w.request_done(&request, reply);
            }
        }
        reply
    }

    async fn answer_request(self: &Arc<Self>, request: Request) -> std::result::Result<Reply, Refusal> {
        match request {
            Request::Ping { token } => Ok(Reply::Pong { token }),
            Request::Status => Ok(self.state()?.status()),
            Request::Capture => self.capture().await,
            Request::NextObject => {
                let o = self.state()?.next_object()?;
                Ok(Reply::Object { object: o.id, pose: o.pose, score: o.score, kind: o.kind })
            }
            Request::Grasp { object } => self.state()?.grasp(object, self.plan.approach),
            Request::Push { object } => self.state()?.push(object),
            Request::Report { object, success } => {
                self.state()?.report(object, success)?;
                info!(object, success, "pick reported");
                Ok(Reply::Done)
            }
            Request::Select { part, gripper } => {
                let (p, g) = (usize::try_from(part), usize::try_from(gripper));
                match (p, g) {
                    (Ok(p), Ok(g)) if p < self.parts.len() && g < self.grippers.len() => {
                        self.state()?.selected = (p, g);
                        info!(part = %self.parts[p].name, gripper = %self.grippers[g].name, "selected");
                        Ok(Reply::Done)
                    }
                    _ => Err((
                        Status::BadPayload,
                        format!(
                            "part {part} / gripper {gripper}: the cell has parts 0..{} and grippers 0..{}",
                            self.parts.len(),
                            self.grippers.len()
                        ),
                    )),
                }
            }
        }
    }

    async fn capture(self: &Arc<Self>) -> std::result::Result<Reply, Refusal> {
        let Ok(_guard) = self.capture_lock.try_lock() else {
            return Err((Status::Busy, "another capture is in progress".into()));
        };
        let selected = self.state()?.selected;
        let seed = self.looks.fetch_add(1, Ordering::Relaxed);
        let cell = Arc::clone(self);
        let work = tokio::task::spawn_blocking(move || -> Result<CaptureView> {
            let (p, g) = selected;
            match &cell.parts[p].kind {
                LoadedKind::Bin(part) => {
                    let scan = cell.source.capture()?;
                    let locate = binpick_locate::LocateOptions { max_parts: cell.plan.max_parts, seed, ..cell.locate };
                    let perception = perceive(&scan, part, g, &cell.grippers[g].gripper, &locate, &cell.grasp)?;
                    Ok(CaptureView::Bin { scan, perception })
                }
                LoadedKind::Piston(spec) => {
                    let look = cell.source.capture_belt()?;
                    let mut detector = cell
                        .detector
                        .lock()
                        .map_err(|_| CellError::Pipeline("the ellipse detector's lock was poisoned".into()))?;
                    let perception =
                        perceive_pistons(&look.image, &mut detector, &look.camera, &look.t_belt_cam, spec, &cell.push)?;
                    Ok(CaptureView::Belt { look, perception })
                }
            }
        });
        let view = match work.await {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => {
                let status = if matches!(e, CellError::Source { .. }) { Status::NoObject } else { Status::Internal };
                for w in self.watchers() {
                    w.capture_failed(&e.message());
                }
                return Err((status, e.message()));
            }
            Err(e) => return Err((Status::Internal, format!("the capture task failed: {e}"))),
        };
        let records: Vec<ObjectRecord> = match &view {
            CaptureView::Bin { perception, .. } => {
                let to_base = |p: &Pose| pose_to_rows(&(self.t_base_cam * p));
                perception
                    .objects
                    .iter()
                    .filter_map(|o| {
                        let g = o.grasp?;
                        Some(ObjectRecord {
                            id: 0,
                            capture: 0,
                            pose: to_base(&o.t_cam_part),
                            score: o.score,
                            grasp: Some(to_base(&g.pose)),
                            opening: g.opening,
                            force: 0.0,
                            approach: None,
                            push: None,
                            pushed: false,
                            kind: 0,
                        })
                    })
                    .collect()
            }
            CaptureView::Belt { look, perception } => {
                let t_base_belt = self.t_base_cam * look.t_belt_cam.inverse();
                piston_records(&perception.pistons, &t_base_belt)
            }
        };
        let (found, pickable) = (view.counts().0 as i32, records.len() as i32);
        let capture = self.state()?.commit_capture(records);
        let t = view.times();
        info!(
            capture,
            source = %view.name(),
            found,
            pickable,
            scan_ms = format!("{:.1}", t.scan_ms),
            locate_ms = format!("{:.1}", t.locate_ms),
            plan_ms = format!("{:.1}", t.plan_ms),
            "captured"
        );
        let ended_unix_ms = crate::web::unix_ms();
        let record = Arc::new(CaptureRecord { capture, view, selected, ended_unix_ms, overlay: OverlayPng::default() });
        for w in self.watchers() {
            w.capture_done(Arc::clone(self), Arc::clone(&record));
        }
        if let Ok(mut last) = self.last.lock() {
            *last = Some(record);
        }
        Ok(Reply::Captured { found, pickable, capture })
    }
}

/// A bound server.
#[derive(Debug)]
pub struct Server {
    listener: TcpListener,
    cell: Arc<Cell>,
}

impl Server {
    /// Binds to `addr` (`127.0.0.1:0` for any free port).
    ///
    /// # Errors
    /// [`CellError::Io`] when the address cannot be bound.
    pub async fn bind(cell: Arc<Cell>, addr: &str) -> Result<Server> {
        let listener =
            TcpListener::bind(addr).await.map_err(|e| CellError::config(format!("cannot listen on {addr}: {e}")))?;
        Ok(Server { listener, cell })
    }

    /// The address it listens on.
    ///
    /// # Errors
    /// The socket's.
    pub fn local_addr(&self) -> Result<SocketAddr> {
        Ok(self.listener.local_addr()?)
    }

    /// Serves until `shutdown` completes, then lets the connections finish their request.
    ///
    /// # Errors
    /// None in practice: failed accepts are logged and serving goes on.
    pub async fn run(self, shutdown: impl std::future::Future<Output = ()>) -> Result<()> {
        info!(addr = %self.local_addr()?, "serving");
        let cell = Arc::clone(&self.cell);
        let left = accept_loop(&self.listener, self.cell.max_clients, shutdown, "robot", move |stream, peer, stop| {
            let cell = Arc::clone(&cell);
            async move {
                let _ = stream.set_nodelay(true);
                info!(%peer, "client connected");
                match serve_connection(cell, stream, stop).await {
                    Ok(why) => info!(%peer, why, "client disconnected"),
                    Err(e) => info!(%peer, error = %e, "client dropped"),
                }
            }
        })
        .await;
        info!(connections = left, "stopped");
        Ok(())
    }
}

/// Accepts connections on `listener` until `shutdown` completes, each served by `serve` on its
/// own task with a receiver that turns true when the server stops; at most `max_clients` at
/// once (one more is closed at once and logged as `what`'s). Returns how many were still open
/// at shutdown, after waiting for them to finish.
pub(crate) async fn accept_loop<F, Fut>(
    listener: &TcpListener,
    max_clients: usize,
    shutdown: impl std::future::Future<Output = ()>,
    what: &'static str,
    serve: F,
) -> usize
where
    F: Fn(TcpStream, SocketAddr, watch::Receiver<bool>) -> Fut,
    Fut: std::future::Future<Output = ()> + Send + 'static,
{
    let (stop_tx, stop_rx) = watch::channel(false);
    let slots = Arc::new(Semaphore::new(max_clients));
    let mut tasks = JoinSet::new();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            () = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok((stream, peer)) => {
                    let Ok(permit) = Arc::clone(&slots).try_acquire_owned() else {
                        warn!(%peer, max = max_clients, what, "too many clients: connection closed");
                        drop(stream);
                        continue;
                    };
                    let work = serve(stream, peer, stop_rx.clone());
                    tasks.spawn(async move {
                        let _permit = permit;
                        work.await;
                    });
                }
                Err(e) => warn!(error = %e, what, "accept failed"),
            },
            Some(_) = tasks.join_next(), if !tasks.is_empty() => {}
        }
    }
    let open = tasks.len();
    info!(connections = open, what, "shutting down");
    let _ = stop_tx.send(true);
    while tasks.join_next().await.is_some() {}
    open
}

/// Serves one connection until it closes, idles out or the server stops; returns why.
async fn serve_connection(
    cell: Arc<Cell>,
    mut stream: TcpStream,
    mut stop: watch::Receiver<bool>,
) -> std::io::Result<&'static str> {
    let mut frames = None::<FrameReader>;
    let mut decided = false;
    let mut lines = LineReader::default();
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        let n = tokio::select! {
            r = tokio::time::timeout(cell.idle_timeout, stream.read(&mut buf)) => match r {
                Err(_) => return Ok("idle"),
                Ok(r) => r?,
            },
            _ = stop.changed() => return Ok("server shutting down"),
        };
        if n == 0 {
            return Ok("closed by the client");
        }
        let bytes = &buf[..n];
        if !decided {
            // The connection's first byte decides its encoding, once.
            decided = true;
            if bytes[0] == b'B' {
                frames = Some(FrameReader::new());
            }
        }
        let mut out: Vec<u8> = Vec::new();
        if let Some(reader) = &mut frames {
            reader.push(bytes);
            while let Some(next) = reader.next_frame() {
                let frame = match next {
                    Ok(f) => f,
                    Err(e) => {
                        warn!(error = %e, "bad frame");
                        out.extend_from_slice(&error_frame(0, 0, e.status()).encode());
                        continue;
                    }
                };
                let response = match Request::from_frame(&frame) {
                    Err(status) => {
                        warn!(kind = frame.kind, ?status, "refused frame");
                        error_frame(frame.kind, frame.seq, status)
                    }
                    Ok(request) => {
                        let kind = request.kind();
                        match answer(&cell, request).await {
                            Ok(reply) => reply.to_frame(kind, frame.seq).unwrap_or_else(|e| {
                                warn!(error = e, "reply does not fit a frame");
                                error_frame(frame.kind, frame.seq, Status::Internal)
                            }),
                            Err((status, _)) => error_frame(frame.kind, frame.seq, status),
                        }
                    }
                };
                out.extend_from_slice(&response.encode());
            }
        } else {
            lines.push(bytes);
            while let Some(line) = lines.next_line() {
                let response = match line {
                    Err(too_long) => refusal(0, Status::BadLength, too_long),
                    Ok(text) => match parse_json(&text) {
                        Err((id, status, why)) => refusal(id, status, why),
                        Ok(r) => match answer(&cell, r.request).await {
                            Ok(reply) => JsonResponse { id: r.id, status: Status::Ok, error: None, reply: Some(reply) },
                            Err((status, why)) => refusal(r.id, status, why),
                        },
                    },
                };
                let mut text = serde_json::to_string(&response).unwrap_or_else(|_| "{}".into());
                text.push('\n');
                out.extend_from_slice(text.as_bytes());
            }
        }
        if !out.is_empty() {
            match tokio::time::timeout(cell.idle_timeout, stream.write_all(&out)).await {
                Err(_) => return Ok("not reading its answers"),
                Ok(r) => r?,
            }
        }
    }
}

fn refusal(id: i64, status: Status, why: String) -> JsonResponse {
    JsonResponse { id, status, error: Some(why), reply: None }
}

/// A request within the cell's time limit.
async fn answer(cell: &Arc<Cell>, request: Request) -> std::result::Result<Reply, Refusal> {
    debug!(?request, "request");
    match tokio::time::timeout(cell.request_timeout, cell.handle(request)).await {
        Ok(r) => {
            if let Err((status, why)) = &r {
                debug!(?status, why, "refused");
            }
            r
        }
        Err(_) => {
            warn!(?request, limit_s = cell.request_timeout.as_secs_f64(), "request timed out");
            Err((Status::Timeout, format!("took longer than {:.1} s", cell.request_timeout.as_secs_f64())))
        }
    }
}

/// A JSON line as a request; else its id (when it has one), the status and why.
fn parse_json(text: &str) -> std::result::Result<JsonRequest, (i64, Status, String)> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| (0, Status::BadPayload, format!("not JSON: {e}")))?;
    let id = value.get("id").and_then(|v| v.as_i64()).unwrap_or(0);
    let Some(cmd) = value.get("cmd").and_then(|c| c.as_str()).map(str::to_owned) else {
        return Err((id, Status::UnknownType, "no \"cmd\"".into()));
    };
    if serde_json::from_value::<MessageType>(serde_json::Value::String(cmd.clone())).is_err() {
        return Err((id, Status::UnknownType, format!("unknown cmd `{cmd}`")));
    }
    serde_json::from_value(value).map_err(|e| (id, Status::BadPayload, format!("{cmd}: {e}")))
}

/// Cuts `\n`-terminated lines; a line longer than [`MAX_LINE_BYTES`] is reported and skipped.
#[derive(Debug, Default)]
struct LineReader {
    buf: Vec<u8>,
    skipping: bool,
}

impl LineReader {
    fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    fn next_line(&mut self) -> Option<std::result::Result<String, String>> {
        loop {
            match self.buf.iter().position(|&b| b == b'\n') {
                Some(k) => {
                    let line: Vec<u8> = self.buf.drain(..=k).collect();
                    if std::mem::take(&mut self.skipping) {
                        continue;
                    }
                    if k > MAX_LINE_BYTES {
                        return Some(Err(format!("a line longer than {MAX_LINE_BYTES} bytes")));
                    }
                    let text = String::from_utf8_lossy(&line[..k]).trim().to_string();
                    if text.is_empty() {
                        continue;
                    }
                    return Some(Ok(text));
                }
                None if self.buf.len() > MAX_LINE_BYTES => {
                    self.buf.clear();
                    if !self.skipping {
                        self.skipping = true;
                        return Some(Err(format!("a line longer than {MAX_LINE_BYTES} bytes")));
                    }
                    return None;
                }
                None => return None,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn read(chunks: &mut dyn Iterator<Item = &[u8]>) -> Vec<std::result::Result<String, String>> {
        let mut r = LineReader::default();
        let mut out = Vec::new();
        for c in chunks {
            r.push(c);
            while let Some(l) = r.next_line() {
                out.push(l);
            }
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// Lines, empty lines and over-long lines come out the same however they are split.
        #[test]
        fn lines_depend_on_the_bytes_not_on_their_split(
            pieces in proptest::collection::vec((0u8..4, 0usize..200), 1..10),
            cuts in proptest::collection::vec(1usize..30_000, 1..10),
        ) {
            let mut bytes = Vec::new();
            for (kind, n) in &pieces {
                match kind {
                    0 => bytes.extend_from_slice(format!("{{\"id\": {n}, \"cmd\": \"ping\"}}\n").as_bytes()),
                    1 => bytes.extend_from_slice(b"\n  \r\n"),
                    2 => {
                        bytes.extend(std::iter::repeat_n(b'x', MAX_LINE_BYTES + n * 97));
                        bytes.push(b'\n');
                    }
                    _ => bytes.extend_from_slice(format!("Bogus line {n}\n").as_bytes()),
                }
            }
            let whole = read(&mut std::iter::once(&bytes[..]));
            prop_assert_eq!(whole, read(&mut crate::protocol::split_at_cuts(&bytes, &cuts).into_iter()));
        }
    }
}
