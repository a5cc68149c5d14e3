//! The operator's view of a cell: a read-only web page and its JSON endpoints.
//!
//! A [`WebHub`] watches a [`Cell`] ([`Cell::watch`]); the cell tells it about each
//! capture, each request it answers and each capture that failed. The hub keeps what the page
//! shows — the latest capture (its overlay PNG, the located parts with their scores and pixels,
//! the grasp handed out), pick statistics, the stage times of the last captures, the robot's
//! stage in the pick cycle as the cell sees it from its requests, and the tail of the cell's
//! journal — and pushes every change to the watching browsers as server-sent events.
//!
//! [`WebServer`] serves it over HTTP/1.1 on its own port, `GET` (and `HEAD`) only:
//!
//! | path | what |
//! |---|---|
//! | `/` | the page (updates itself from `/events`) |
//! | `/api/state` | everything below in one object |
//! | `/api/capture` | the latest capture (`null` before the first) |
//! | `/api/stats` | attempts, successes, failures by cause, picks per hour |
//! | `/api/times` | stage times of the last 120 captures |
//! | `/api/journal` | the last 50 events (captures, objects handed out, pushes, reports) |
//! | `/capture.png` | the latest capture's overlay (404 before the first) |
//! | `/events` | server-sent events: `state` on connecting, then `capture`, `stats`, `journal` |
//!
//! Nothing it serves changes the cell. The robot never waits for it: the overlay is drawn on a
//! blocking thread after the capture has been answered, events go out through a bounded
//! broadcast channel (a browser that falls behind skips to the current state), every
//! connection has a deadline for its request head (8 KiB at most) and for each write, and
//! the web port has its own connection limit.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use binpick_core::Real;
use serde::{Deserialize, Serialize};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, watch};
use tracing::{debug, info};

use crate::error::{CellError, Result};
use crate::pipeline::StageTimes;
use crate::protocol::{Reply, Request};
use crate::server::{CaptureRecord, CaptureView, Cell, Watcher};

/// The longest request head accepted, bytes (a longer one is answered 431).
pub const MAX_HEAD_BYTES: usize = 8 * 1024;
/// How long a browser may take to send its request head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(5);
/// How long one write to a browser may take before the connection is dropped.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(5);
/// Connections the web port takes per watching browser: its event stream, and the picture
/// every browser asks for at once when a capture is announced.
pub const CONNECTIONS_PER_BROWSER: usize = 2;
/// Stage times kept.
pub const TIMES_KEPT: usize = 120;
/// Journal events kept.
pub const JOURNAL_KEPT: usize = 50;
/// Events a browser may fall behind before it is sent the whole state again.
const EVENTS_BUFFERED: usize = 64;
/// A comment line to every event stream this often, so proxies and browsers keep it open.
const KEEPALIVE: Duration = Duration::from_secs(15);

/// `[web]` of cell.toml: the operator's view. Absent: no web view.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WebConfig {
    /// Address and port of the page, e.g. `127.0.0.1:8080`.
    pub listen: String,
    /// Allow an address other than loopback (the page has no login: put it behind the
    /// plant's network rules). Default false.
    #[serde(default)]
    pub public: bool,
    /// Most browsers watching at once (the robot's own limit is separate). Default 32. A
    /// watching browser holds its event stream and opens a second connection for each capture's
    /// picture, so the port takes twice as many connections.
    #[serde(default = "default_web_clients")]
    pub max_clients: usize,
}

fn default_web_clients() -> usize {
    32
}

impl WebConfig {
    /// The view on `listen` with the defaults.
    pub fn on(listen: &str) -> WebConfig {
        WebConfig { listen: listen.into(), public: false, max_clients: default_web_clients() }
    }

    /// Checks the values.
    ///
    /// # Errors
    /// [`CellError::Config`] naming the field.
    pub fn check(&self) -> Result<()> {
        let addr: SocketAddr = self.listen.parse().map_err(|_| {
            CellError::config(format!("web.listen = {:?}: not an address and port (e.g. 127.0.0.1:8080)", self.listen))
        })?;
        if !addr.ip().is_loopback() && !self.public {
            return Err(CellError::config(format!(
                "web.listen = {}: not a loopback address; the page has no login, so set web.public = true to serve it beyond this machine",
                self.listen
            )));
        }
        if !(1..=1000).contains(&self.max_clients) {
            return Err(CellError::config(format!("web.max_clients = {}: must be 1 to 1000", self.max_clients)));
        }
        Ok(())
    }
}

/// A located part (or a piston) of the latest capture, as the page draws it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectView {
    /// Rank in the capture (0: handed out first).
    pub rank: usize,
    /// Localisation score in [0, 1] (pistons: 1).
    pub score: Real,
    /// Its centre in the image, pixels (none when it projects outside).
    pub pixel: Option<[Real; 2]>,
    /// Whether it has a plan (a feasible grasp, or a push and a grasp).
    pub planned: bool,
    /// The plan's finger opening (or the pins' spread), metres.
    pub opening: Option<Real>,
    /// A piston's facing (`up`, `forward`) and plan (`grasp`, `push`, `blocked`); empty for
    /// a bin part.
    pub note: String,
}

/// The latest capture, as the page shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaptureSnapshot {
    /// The capture's id.
    pub capture: i32,
    /// `bin` or `belt`.
    pub cell: &'static str,
    /// Where the scan came from.
    pub source: String,
    /// The part and gripper it was planned for.
    pub part: String,
    /// The gripper.
    pub gripper: String,
    /// When it ended (the robot's reply was ready), milliseconds since the Unix epoch: the page
    /// measures how long it took to show it from this.
    pub unix_ms: u64,
    /// Stage times.
    pub times: StageTimes,
    /// Objects found.
    pub found: usize,
    /// Of which planned.
    pub pickable: usize,
    /// The image's size, pixels.
    pub width: u32,
    /// The image's height, pixels.
    pub height: u32,
    /// The objects, best first.
    pub objects: Vec<ObjectView>,
}

/// Pick statistics since the cell started.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Stats {
    /// Captures made.
    pub captures: u64,
    /// Captures that found nothing to pick.
    pub empty_captures: u64,
    /// Captures that failed (no scan, the pipeline's error).
    pub capture_errors: u64,
    /// Objects handed out.
    pub handed: u64,
    /// Pushes handed out.
    pub pushes: u64,
    /// Picks reported (attempts).
    pub attempts: u64,
    /// Of which successful.
    pub successes: u64,
    /// Of which failed.
    pub failures: u64,
    /// Failures by cause: `reported` (the robot reported a failed pick), `capture` (a capture
    /// that failed: no scan, the pipeline's error). The protocol's report carries success
    /// only; where in the pick it failed (approach, closing, lift, hold) is the robot's to log.
    pub failures_by_cause: std::collections::BTreeMap<&'static str, u64>,
    /// Successful picks per hour over the last hour (over the uptime while shorter).
    pub picks_per_hour: Real,
    /// Seconds since the hub started.
    pub uptime_s: Real,
    /// The robot's stage in the pick cycle as the cell sees it from its last request:
    /// `idle`, `perceive` (capturing), `next_object`, `execute` (a grasp or push handed out:
    /// the robot is moving), `verify` (reported).
    pub stage: &'static str,
    /// Seconds in that stage.
    pub stage_s: Real,
}

/// One capture's stage times.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimesPoint {
    /// The capture's id.
    pub capture: i32,
    /// Its stage times.
    pub times: StageTimes,
}

/// One event of the journal's tail.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JournalLine {
    /// When, milliseconds since the Unix epoch.
    pub unix_ms: u64,
    /// What happened.
    pub text: String,
}

/// Everything the page shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WebState {
    /// The latest capture.
    pub capture: Option<CaptureSnapshot>,
    /// Statistics.
    pub stats: Stats,
    /// Stage times of the last captures, oldest first.
    pub times: Vec<TimesPoint>,
    /// The journal's tail, oldest first.
    pub journal: Vec<JournalLine>,
}

#[derive(Debug, Default)]
struct HubState {
    capture: Option<CaptureSnapshot>,
    overlay: Option<(i32, Arc<Vec<u8>>)>,
    stats: Stats,
    stage_since: Option<Instant>,
    times: VecDeque<TimesPoint>,
    journal: VecDeque<JournalLine>,
    successes: VecDeque<Instant>,
}

/// What the page shows, kept up to date by the cell (module docs).
#[derive(Debug)]
pub struct WebHub {
    state: Mutex<HubState>,
    events: broadcast::Sender<Arc<str>>,
    started: Instant,
}

impl Default for WebHub {
    fn default() -> Self {
        WebHub::new()
    }
}

/// Now, milliseconds since the Unix epoch (0 on a clock before it).
pub(crate) fn unix_ms() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

/// A server-sent event.
fn sse(event: &str, data: &impl Serialize) -> Arc<str> {
    let json = serde_json::to_string(data).unwrap_or_else(|_| "null".into());
    format!("event: {event}\ndata: {json}\n\n").into()
}

impl WebHub {
    /// An empty hub.
    pub fn new() -> WebHub {
        let (events, _) = broadcast::channel(EVENTS_BUFFERED);
        let stats = Stats { stage: "idle", ..Default::default() };
        WebHub { state: Mutex::new(HubState { stats, ..Default::default() }), events, started: Instant::now() }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HubState> {
        // A panic while holding it can only have left counters half-updated: keep serving.
        self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Everything the page shows, now.
    pub fn state(&self) -> WebState {
        let s = self.lock();
        WebState {
            capture: s.capture.clone(),
            stats: self.stats_of(&s),
            times: s.times.iter().copied().collect(),
            journal: s.journal.iter().cloned().collect(),
        }
    }

    /// The latest capture's overlay PNG and its capture id.
    pub fn overlay(&self) -> Option<(i32, Arc<Vec<u8>>)> {
        self.lock().overlay.clone()
    }

    /// Browsers watching the event stream.
    pub fn watchers(&self) -> usize {
        self.events.receiver_count()
    }

    fn stats_of(&self, s: &HubState) -> Stats {
        let mut st = s.stats.clone();
        let up = self.started.elapsed();
        st.uptime_s = up.as_secs_f64();
        let hour = Duration::from_secs(3600);
        let recent = s.successes.iter().filter(|t| t.elapsed() <= hour).count() as Real;
        st.picks_per_hour = if up >= hour { recent } else { recent * 3600.0 / up.as_secs_f64().max(1.0) };
        st.stage_s = s.stage_since.map_or(0.0, |t| t.elapsed().as_secs_f64());
        st
    }

    fn journal(s: &mut HubState, text: String) -> JournalLine {
        let line = JournalLine { unix_ms: unix_ms(), text };
        if s.journal.len() == JOURNAL_KEPT {
            s.journal.pop_front();
        }
        s.journal.push_back(line.clone());
        line
    }

    fn send(&self, event: Arc<str>) {
        // No watcher is not an error.
        let _ = self.events.send(event);
    }

    fn cause(s: &mut HubState, cause: &'static str) {
        *s.stats.failures_by_cause.entry(cause).or_default() += 1;
    }

    fn publish_capture(&self, cell: &Cell, record: &CaptureRecord) {
        let t0 = Instant::now();
        let png = record.overlay_png(cell);
        let view = capture_view(record, cell);
        debug!(capture = record.capture, ms = t0.elapsed().as_secs_f64() * 1e3, "web view drawn");
        let (capture_event, stats_event) = {
            let mut s = self.lock();
            s.stats.captures += 1;
            if view.pickable == 0 {
                s.stats.empty_captures += 1;
            }
            if s.times.len() == TIMES_KEPT {
                s.times.pop_front();
            }
            s.times.push_back(TimesPoint { capture: view.capture, times: view.times });
            if let Some(png) = png {
                s.overlay = Some((view.capture, png));
            }
            s.capture = Some(view.clone());
            (sse("capture", &view), sse("stats", &self.stats_of(&s)))
        };
        self.send(capture_event);
        self.send(stats_event);
    }
}

/// The cell tells the hub what it did.
impl Watcher for WebHub {
    /// Journals the capture (now, so that the journal keeps the robot's order: the requests that
    /// follow may be answered before the overlay is drawn), then draws the overlay and tells the
    /// browsers, on a blocking thread.
    fn capture_done(self: Arc<Self>, cell: Arc<Cell>, record: Arc<CaptureRecord>) {
        let line = {
            let mut s = self.lock();
            Self::journal(&mut s, record.journal_line())
        };
        self.send(sse("journal", &line));
        tokio::task::spawn_blocking(move || self.publish_capture(&cell, &record));
    }

    fn capture_failed(&self, why: &str) {
        let (stats, line) = {
            let mut s = self.lock();
            s.stats.capture_errors += 1;
            Self::cause(&mut s, "capture");
            let line = Self::journal(&mut s, format!("capture failed: {why}"));
            (sse("stats", &self.stats_of(&s)), sse("journal", &line))
        };
        self.send(stats);
        self.send(line);
    }

    fn request_done(&self, request: &Request, reply: &Reply) {
        let Some((stage, text)) = crate::server::request_event(request, reply) else { return };
        let (stats, line) = {
            let mut s = self.lock();
            if s.stats.stage != stage {
                s.stats.stage = stage;
                s.stage_since = Some(Instant::now());
            }
            match request {
                Request::NextObject => s.stats.handed += 1,
                Request::Push { .. } => s.stats.pushes += 1,
                Request::Report { success, .. } => {
                    s.stats.attempts += 1;
                    if *success {
                        s.stats.successes += 1;
                        let now = Instant::now();
                        s.successes.push_back(now);
                        while s.successes.front().is_some_and(|t| now.duration_since(*t) > Duration::from_secs(3600)) {
                            s.successes.pop_front();
                        }
                    } else {
                        s.stats.failures += 1;
                        Self::cause(&mut s, "reported");
                    }
                }
                _ => {}
            }
            let line = text.map(|t| Self::journal(&mut s, t));
            (sse("stats", &self.stats_of(&s)), line.map(|l| sse("journal", &l)))
        };
        self.send(stats);
        if let Some(l) = line {
            self.send(l);
        }
    }
}

/// The page's view of a capture.
fn capture_view(record: &CaptureRecord, cell: &Cell) -> CaptureSnapshot {
    let (found, pickable) = record.view.counts();
    let part = cell.parts().get(record.selected.0).map_or_else(String::new, |p| p.name.clone());
    let gripper = cell.grippers().get(record.selected.1).map_or_else(String::new, |g| g.name.clone());
    let (cell_kind, width, height, objects) = match &record.view {
        CaptureView::Bin { scan, perception } => {
            let centre = cell.parts().get(record.selected.0).and_then(|p| p.bin()).map(|b| b.model.centre());
            let objects = perception
                .objects
                .iter()
                .enumerate()
                .map(|(rank, o)| ObjectView {
                    rank,
                    score: o.score,
                    pixel: centre
                        .and_then(|c| scan.camera.project(&(o.t_cam_part * c)))
                        .filter(|q| q.x.is_finite() && q.y.is_finite())
                        .map(|q| [q.x, q.y]),
                    planned: o.grasp.is_some(),
                    opening: o.grasp.map(|g| g.opening),
                    note: String::new(),
                })
                .collect();
            ("bin", scan.depth.width(), scan.depth.height(), objects)
        }
        CaptureView::Belt { look, perception } => {
            let objects = perception
                .pistons
                .iter()
                .enumerate()
                .map(|(rank, p)| {
                    let plan = match (&p.action, p.blocked) {
                        (_, true) => "blocked",
                        (Some(binpick_grasp::piston::PistonAction::PushThenStretchGrasp { .. }), _) => "push",
                        (Some(_), _) => "grasp",
                        (None, _) => "no plan",
                    };
                    ObjectView {
                        rank,
                        score: 1.0,
                        pixel: Some(p.pixel),
                        planned: p.action.is_some(),
                        opening: None,
                        note: format!("{} · {plan}", p.facing),
                    }
                })
                .collect();
            ("belt", look.image.width(), look.image.height(), objects)
        }
    };
    CaptureSnapshot {
        capture: record.capture,
        cell: cell_kind,
        source: record.view.name(),
        part,
        gripper,
        unix_ms: record.ended_unix_ms,
        times: record.view.times(),
        found,
        pickable,
        width,
        height,
        objects,
    }
}

/// The web page's server.
#[derive(Debug)]
pub struct WebServer {
    listener: TcpListener,
    hub: Arc<WebHub>,
    max_clients: usize,
}

/// The page.
const INDEX_HTML: &str = include_str!("web/index.html");

impl WebServer {
    /// Binds to the configured address (checked first).
    ///
    /// # Errors
    /// [`CellError::Config`] for a bad `[web]` or an address that cannot be bound.
    pub async fn bind(hub: Arc<WebHub>, config: &WebConfig) -> Result<WebServer> {
        config.check()?;
        let listener = TcpListener::bind(&config.listen)
            .await
            .map_err(|e| CellError::config(format!("web view: cannot listen on {}: {e}", config.listen)))?;
        Ok(WebServer { listener, hub, max_clients: config.max_clients })
    }

    /// The address it listens on.
    ///
    /// # Errors
    /// The socket's.
    pub fn local_addr(&self) -> Result<SocketAddr> {
        Ok(self.listener.local_addr()?)
    }

    /// Serves until `shutdown` completes; open event streams are then closed.
    ///
    /// # Errors
    /// None in practice: failed accepts are logged and serving goes on.
    pub async fn run(self, shutdown: impl std::future::Future<Output = ()>) -> Result<()> {
        info!(addr = %self.local_addr()?, "web view");
        let hub = Arc::clone(&self.hub);
        crate::server::accept_loop(
            &self.listener,
            CONNECTIONS_PER_BROWSER * self.max_clients,
            shutdown,
            "web view",
            move |stream, peer, stop| {
                let hub = Arc::clone(&hub);
                async move {
                    if let Err(e) = serve_browser(hub, stream, stop).await {
                        debug!(%peer, error = %e, "web view: connection ended");
                    }
                }
            },
        )
        .await;
        Ok(())
    }
}

/// A request head: method and path (without its query).
fn parse_head(head: &[u8]) -> Option<(String, String)> {
    let text = std::str::from_utf8(head).ok()?;
    let line = text.lines().next()?;
    let mut parts = line.split(' ');
    let (method, target, version) = (parts.next()?, parts.next()?, parts.next()?);
    if !version.starts_with("HTTP/1.") || parts.next().is_some() {
        return None;
    }
    let path = target.split(['?', '#']).next().unwrap_or("/");
    Some((method.to_string(), path.to_string()))
}

async fn write_all(stream: &mut TcpStream, bytes: &[u8]) -> std::io::Result<()> {
    match tokio::time::timeout(WRITE_TIMEOUT, stream.write_all(bytes)).await {
        Ok(r) => r,
        Err(_) => Err(std::io::Error::new(std::io::ErrorKind::TimedOut, "the browser does not read")),
    }
}

async fn respond(
    stream: &mut TcpStream,
    status: &str,
    content_type: &str,
    body: &[u8],
    head_only: bool,
) -> std::io::Result<()> {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nCache-Control: no-store\r\n\
         X-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        body.len()
    );
    write_all(stream, head.as_bytes()).await?;
    if !head_only {
        write_all(stream, body).await?;
    }
    stream.flush().await
}

fn json(value: &impl Serialize) -> Vec<u8> {
    serde_json::to_vec(value).unwrap_or_else(|_| b"null".to_vec())
}

/// One browser connection: one request, then close (an event stream stays until the browser
/// leaves or the server stops).
async fn serve_browser(hub: Arc<WebHub>, mut stream: TcpStream, stop: watch::Receiver<bool>) -> std::io::Result<()> {
    let _ = stream.set_nodelay(true);
    let r = answer_browser(&hub, &mut stream, stop).await;
    // Closing with unread bytes (a body, the rest of an oversized head) would reset the
    // connection before the browser reads the answer: finish writing, then drain a little.
    let _ = stream.shutdown().await;
    let mut sink = [0u8; 4096];
    let deadline = tokio::time::Instant::now() + Duration::from_millis(500);
    let mut drained = 0;
    while drained < 256 * 1024 {
        match tokio::time::timeout_at(deadline, stream.read(&mut sink)).await {
            Ok(Ok(n)) if n > 0 => drained += n,
            _ => break,
        }
    }
    r
}

async fn answer_browser(
    hub: &Arc<WebHub>,
    stream: &mut TcpStream,
    mut stop: watch::Receiver<bool>,
) -> std::io::Result<()> {
    let mut head = Vec::with_capacity(1024);
    let mut buf = [0u8; 2048];
    let deadline = tokio::time::Instant::now() + HEAD_TIMEOUT;
    let complete = loop {
        if head.windows(4).any(|w| w == b"\r\n\r\n") {
            break true;
        }
        if head.len() > MAX_HEAD_BYTES {
            break false;
        }
        match tokio::time::timeout_at(deadline, stream.read(&mut buf)).await {
            Ok(Ok(0)) => return Ok(()),
            Ok(Ok(n)) => head.extend_from_slice(&buf[..n]),
            Ok(Err(e)) => return Err(e),
            // Too slow: nothing is owed to a browser that does not finish asking.
            Err(_) => return Ok(()),
        }
    };
    if !complete {
        return respond(
            stream,
            "431 Request Header Fields Too Large",
            "text/plain",
            b"request head too large\n",
            false,
        )
        .await;
    }
    let Some((method, path)) = parse_head(&head) else {
        return respond(stream, "400 Bad Request", "text/plain", b"not an HTTP/1.x request\n", false).await;
    };
    let head_only = method == "HEAD";
    if method != "GET" && !head_only {
        return respond(
            stream,
            "405 Method Not Allowed",
            "text/plain",
            b"the web view is read-only: GET only\n",
            false,
        )
        .await;
    }
    let text = "application/json";
    match path.as_str() {
        "/" | "/index.html" => {
            respond(stream, "200 OK", "text/html; charset=utf-8", INDEX_HTML.as_bytes(), head_only).await
        }
        "/api/state" => respond(stream, "200 OK", text, &json(&hub.state()), head_only).await,
        "/api/capture" => respond(stream, "200 OK", text, &json(&hub.state().capture), head_only).await,
        "/api/stats" => respond(stream, "200 OK", text, &json(&hub.state().stats), head_only).await,
        "/api/times" => respond(stream, "200 OK", text, &json(&hub.state().times), head_only).await,
        "/api/journal" => respond(stream, "200 OK", text, &json(&hub.state().journal), head_only).await,
        "/capture.png" => match hub.overlay() {
            Some((_, png)) => respond(stream, "200 OK", "image/png", &png, head_only).await,
            None => respond(stream, "404 Not Found", "text/plain", b"no capture yet\n", head_only).await,
        },
        "/events" if !head_only => {
            let mut rx = hub.events.subscribe();
            let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\n\
                        X-Content-Type-Options: nosniff\r\nConnection: keep-alive\r\n\r\n";
            write_all(stream, head.as_bytes()).await?;
            write_all(stream, sse("state", &hub.state()).as_bytes()).await?;
            let mut keepalive = tokio::time::interval(KEEPALIVE);
            keepalive.tick().await;
            loop {
                tokio::select! {
                    _ = stop.changed() => return Ok(()),
                    _ = keepalive.tick() => write_all(stream, b": keepalive\n\n").await?,
                    event = rx.recv() => match event {
                        Ok(e) => write_all(stream, e.as_bytes()).await?,
                        // Fallen behind: the whole state instead of the missed events.
                        Err(broadcast::error::RecvError::Lagged(_)) => {
                            write_all(stream, sse("state", &hub.state()).as_bytes()).await?;
                        }
                        Err(broadcast::error::RecvError::Closed) => return Ok(()),
                    },
                }
            }
        }
        _ => respond(stream, "404 Not Found", "text/plain", b"no such page\n", head_only).await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_heads_give_method_and_path_without_the_query() {
        assert_eq!(
            parse_head(b"GET /capture.png?c=3 HTTP/1.1\r\nHost: x\r\n\r\n"),
            Some(("GET".into(), "/capture.png".into()))
        );
        assert_eq!(parse_head(b"HEAD / HTTP/1.0\r\n\r\n"), Some(("HEAD".into(), "/".into())));
        assert_eq!(parse_head(b"GET /\r\n\r\n"), None);
        assert_eq!(parse_head(b"GET / SPDY/3\r\n\r\n"), None);
        assert_eq!(parse_head(&[0xff, 0xfe, b'\r', b'\n']), None);
    }

    #[test]
    fn the_view_is_loopback_unless_made_public() {
        assert!(WebConfig::on("127.0.0.1:8080").check().is_ok());
        assert!(WebConfig::on("[::1]:0").check().is_ok());
        let e = WebConfig::on("0.0.0.0:8080").check().unwrap_err().message();
        assert!(e.contains("web.public"), "{e}");
        assert!(WebConfig { public: true, ..WebConfig::on("0.0.0.0:8080") }.check().is_ok());
        assert!(WebConfig::on("localhost").check().unwrap_err().message().contains("web.listen"));
        assert!(WebConfig { max_clients: 0, ..WebConfig::on("127.0.0.1:1") }.check().is_err());
    }

    #[test]
    fn reports_count_attempts_successes_and_failures_by_cause() {
        let hub = WebHub::new();
        hub.request_done(&Request::Report { object: 1, success: true }, &Reply::Done);
        hub.request_done(&Request::Report { object: 2, success: false }, &Reply::Done);
        hub.capture_failed("no scan");
        let s = hub.state();
        assert_eq!((s.stats.attempts, s.stats.successes, s.stats.failures), (2, 1, 1));
        assert_eq!(s.stats.failures_by_cause.get("reported"), Some(&1));
        assert_eq!(s.stats.failures_by_cause.get("capture"), Some(&1));
        assert_eq!(s.stats.stage, "verify");
        assert!(s.stats.picks_per_hour > 0.0);
        assert_eq!(s.journal.len(), 3);
        assert!(s.journal[1].text.contains("pick failed"), "{:?}", s.journal);
    }
}
