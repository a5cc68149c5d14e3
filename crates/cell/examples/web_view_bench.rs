//! What the operator's web view costs the robot, and how soon the page hears of a capture.
//!
//! `cargo run --release -p binpick-cell --example web_view_bench -- [CAPTURES] [WATCHERS]`
//! (defaults 20 and 20): two cells on simulated bins of 13 gears (the demo's), one without a
//! web view and one with it and WATCHERS browsers on its event stream, each reading every
//! event and then, all at once, the capture's picture (`/capture.png`), as the page does,
//! answer CAPTURES captures each, in turn. Prints the capture's round trip
//! (median, max) both ways, and the time from the robot's answer until the last watcher has
//! the capture's event and until the last has its picture.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use binpick_cell::client::{Client, Encoding};
use binpick_cell::demo::write_demo_config;
use binpick_cell::server::{Cell, Server, Watcher};
use binpick_cell::source::{sim_t_base_cam, sim_world, Source};
use binpick_cell::web::{WebConfig, WebHub, WebServer};
use binpick_cell::{Reply, Request};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// One capture: its id and round trip, ms.
async fn round_trip(robot: &mut Client) -> (i32, f64) {
    let t = Instant::now();
    let Ok(Reply::Captured { capture, .. }) = robot.call(Request::Capture).await else { panic!("capture") };
    (capture, t.elapsed().as_secs_f64() * 1e3)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Fetches `/capture.png` on a connection of its own; its size, bytes.
async fn picture(addr: String) -> usize {
    let mut s = TcpStream::connect(&addr).await.expect("picture");
    s.write_all(b"GET /capture.png HTTP/1.1\r\n\r\n").await.expect("picture");
    let mut body = Vec::new();
    s.read_to_end(&mut body).await.expect("picture");
    body.len()
}

/// Reads the event stream until a `capture` event for `capture` has arrived.
async fn wait_capture(s: &mut TcpStream, pending: &mut String, capture: i32) {
    let needle = format!("event: capture\ndata: {{\"capture\":{capture},");
    let mut buf = vec![0u8; 1 << 16];
    while !pending.contains(&needle) {
        let n = s.read(&mut buf).await.expect("event stream");
        assert!(n > 0, "the event stream ended");
        pending.push_str(&String::from_utf8_lossy(&buf[..n]));
    }
    pending.clear();
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    let captures: usize = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(20);
    let watchers: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(20);
    let dir = tempfile_dir();
    let mesh = binpick_sim::shapes::gear(&Default::default()).expect("gear");
    // Two cells on the same bin, one with the web view and one without, their captures taken in
    // turn: the machine's speed, which drifts by a third between runs here, is the same for both.
    let mut cells = Vec::new();
    for _ in 0..2 {
        let world = sim_world(&mesh, 13, 1).expect("bin");
        let config =
            write_demo_config(&dir, binpick_core::pose_to_rows(&sim_t_base_cam(&world)), 13, 1, None).expect("config");
        let cell = Arc::new(Cell::new(&config, Some(Source::Sim(Arc::new(Mutex::new(world))))).expect("cell"));
        let server = Server::bind(Arc::clone(&cell), "127.0.0.1:0").await.expect("bind");
        let addr = server.local_addr().expect("addr").to_string();
        tokio::spawn(server.run(std::future::pending()));
        let robot = Client::connect(&addr, Encoding::Frames).await.expect("connect");
        cells.push((cell, robot));
    }
    let (mut plain, mut viewed) = (cells.remove(0), cells.remove(0));
    let cell = Arc::clone(&viewed.0);
    let robot = &mut viewed.1;

    let hub = Arc::new(WebHub::new());
    cell.watch(Arc::clone(&hub) as Arc<dyn Watcher>);
    let web = WebServer::bind(Arc::clone(&hub), &WebConfig::on("127.0.0.1:0")).await.expect("web");
    let web_addr = web.local_addr().expect("addr").to_string();
    tokio::spawn(web.run(std::future::pending()));
    let mut streams = Vec::new();
    for _ in 0..watchers {
        let mut s = TcpStream::connect(&web_addr).await.expect("watcher");
        s.write_all(b"GET /events HTTP/1.1\r\n\r\n").await.expect("watcher");
        streams.push((s, String::new()));
    }
    while hub.watchers() < watchers {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    // Warm up both.
    round_trip(&mut plain.1).await;
    round_trip(robot).await;
    let (mut without, mut with, mut seen, mut png) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..captures {
        without.push(round_trip(&mut plain.1).await.1);
        let (capture, ms) = round_trip(robot).await;
        let answered = Instant::now();
        with.push(ms);
        for (s, pending) in &mut streams {
            wait_capture(s, pending, capture).await;
        }
        seen.push(answered.elapsed().as_secs_f64() * 1e3);
        // Then every watcher asks for the picture at once, as the page does.
        let fetches: Vec<_> = (0..watchers).map(|_| tokio::spawn(picture(web_addr.clone()))).collect();
        for f in fetches {
            assert!(f.await.expect("picture") > 1000, "a picture");
        }
        // The overlay is drawn after the answer; a robot moves before its next capture.
        while hub.overlay().map(|(c, _)| c) != Some(capture) {
            tokio::time::sleep(Duration::from_micros(200)).await;
        }
        png.push(answered.elapsed().as_secs_f64() * 1e3);
    }
    // The web view's own work in a capture's path: handing the record to the hub.
    let record = Arc::new(cell.last_capture().expect("a capture"));
    let mut handoff = Vec::new();
    for _ in 0..200 {
        let t = Instant::now();
        Watcher::capture_done(Arc::clone(&hub), Arc::clone(&cell), Arc::clone(&record));
        handoff.push(t.elapsed().as_secs_f64() * 1e6);
        for (s, pending) in &mut streams {
            wait_capture(s, pending, record.capture).await;
        }
    }
    println!("the hand-off to the web view in a capture's path: median {:.1} µs", median(&mut handoff));
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    println!(
        "capture round trip, {captures} captures of 13 gears: without a web view median {:.1} ms (max {:.1}); with it and {watchers} watchers median {:.1} ms (max {:.1})",
        median(&mut without.clone()),
        max(&without),
        median(&mut with.clone()),
        max(&with)
    );
    println!(
        "from the robot's answer until every watcher had the capture's event: median {:.1} ms, max {:.1} ms; and its picture: median {:.1} ms, max {:.1} ms",
        median(&mut seen.clone()),
        max(&seen),
        median(&mut png.clone()),
        max(&png)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn tempfile_dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("binpick-web-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}
