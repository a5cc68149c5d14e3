//! The operator's web view: its endpoints against what the cell answered the robot, bad
//! requests, slow browsers and many watchers beside a robot at work.

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use binpick_cell::client::{Client, Encoding};
use binpick_cell::web::{WebConfig, WebHub, WebServer, HEAD_TIMEOUT};
use binpick_cell::{Reply, Request};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// A web view of `cell` on a free loopback port.
async fn web_view(cell: &binpick_cell::server::Cell) -> (String, Arc<WebHub>, tokio::sync::oneshot::Sender<()>) {
    let hub = Arc::new(WebHub::new());
    cell.watch(Arc::clone(&hub) as Arc<dyn binpick_cell::server::Watcher>);
    let server = WebServer::bind(Arc::clone(&hub), &WebConfig::on("127.0.0.1:0")).await.unwrap();
    let addr = server.local_addr().unwrap().to_string();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(server.run(async {
        let _ = rx.await;
    }));
    (addr, hub, tx)
}

/// Now, milliseconds since the Unix epoch.
fn unix_ms() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_millis() as u64
}

/// Sends `raw` and reads the answer to its end: status line, head, body.
async fn raw(addr: &str, raw: &[u8]) -> (String, String, Vec<u8>) {
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(raw).await.unwrap();
    let mut buf = Vec::new();
    tokio::time::timeout(Duration::from_secs(20), s.read_to_end(&mut buf)).await.unwrap().unwrap();
    let split = buf.windows(4).position(|w| w == b"\r\n\r\n").expect("a response head");
    let head = String::from_utf8(buf[..split].to_vec()).unwrap();
    let status = head.lines().next().unwrap().to_string();
    (status, head, buf[split + 4..].to_vec())
}

async fn get(addr: &str, path: &str) -> (String, String, Vec<u8>) {
    raw(addr, format!("GET {path} HTTP/1.1\r\nHost: binpick\r\n\r\n").as_bytes()).await
}

async fn get_json(addr: &str, path: &str) -> serde_json::Value {
    let (status, _, body) = get(addr, path).await;
    assert!(status.contains("200"), "{path}: {status}");
    serde_json::from_slice(&body).unwrap()
}

/// Polls `path` until `ok` holds (the overlay is drawn after the robot has its answer).
async fn until(addr: &str, path: &str, ok: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    let start = Instant::now();
    loop {
        let v = get_json(addr, path).await;
        if ok(&v) {
            return v;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "{path} never became what was expected: {v}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_and_its_endpoints_show_what_the_robot_was_told() {
    let dir = tempfile::tempdir().unwrap();
    let running = common::start(dir.path(), 8, 21, |_| {}).await;
    let (web, _hub, stop) = web_view(&running.cell).await;

    let (status, head, body) = get(&web, "/").await;
    assert!(status.contains("200") && head.contains("text/html"), "{status}\n{head}");
    assert!(String::from_utf8(body).unwrap().contains("EventSource(\"/events\")"));
    assert_eq!(get_json(&web, "/api/capture").await, serde_json::Value::Null);
    assert!(get(&web, "/capture.png").await.0.contains("404"));

    let mut robot = Client::connect(&running.addr, Encoding::Json).await.unwrap();
    let asked = unix_ms();
    let Reply::Captured { found, pickable, capture } = robot.call(Request::Capture).await.unwrap() else { panic!() };
    let answered = unix_ms();
    let c = until(&web, "/api/capture", |v| v["capture"] == capture).await;
    // The time the page measures its delay from is the capture's end, not when the view drew it.
    let ended = c["unix_ms"].as_u64().unwrap();
    assert!(asked <= ended && ended <= answered, "{asked} {ended} {answered}");
    assert_eq!(c["found"], found);
    assert_eq!(c["pickable"], pickable);
    assert_eq!(c["cell"], "bin");
    let (w, h) = (c["width"].as_f64().unwrap(), c["height"].as_f64().unwrap());
    let objects = c["objects"].as_array().unwrap();
    assert_eq!(objects.len(), found as usize);
    assert_eq!(objects.iter().filter(|o| o["planned"] == true).count(), pickable as usize);
    for o in objects {
        let p = o["pixel"].as_array().unwrap();
        let (u, v) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        assert!(u >= 0.0 && v >= 0.0 && u < w && v < h, "{o}");
        assert!((0.0..=1.0).contains(&o["score"].as_f64().unwrap()));
    }

    // The overlay is a picture of the scan's size.
    let (status, head, png) = get(&web, "/capture.png").await;
    assert!(status.contains("200") && head.contains("image/png"), "{status}");
    let img = image::load_from_memory(&png).unwrap();
    assert_eq!((img.width() as f64, img.height() as f64), (w, h));

    // A pick: the object handed out is the first of the page's, and the statistics count it.
    let Reply::Object { object, score, .. } = robot.call(Request::NextObject).await.unwrap() else { panic!() };
    assert!((objects[0]["score"].as_f64().unwrap() - score).abs() < 1e-9);
    robot.call(Request::Grasp { object }).await.unwrap();
    robot.call(Request::Report { object, success: true }).await.unwrap();
    let s = get_json(&web, "/api/stats").await;
    assert_eq!((s["captures"].as_u64(), s["handed"].as_u64()), (Some(1), Some(1)));
    assert_eq!((s["attempts"].as_u64(), s["successes"].as_u64(), s["failures"].as_u64()), (Some(1), Some(1), Some(0)));
    assert_eq!(s["stage"], "verify");
    let journal = get_json(&web, "/api/journal").await;
    let texts: Vec<&str> = journal.as_array().unwrap().iter().map(|l| l["text"].as_str().unwrap()).collect();
    assert_eq!(texts.len(), 4, "{texts:?}");
    assert!(
        texts[0].starts_with(&format!("capture {capture}")) && texts[3] == format!("object {object}: picked"),
        "{texts:?}"
    );
    let times = get_json(&web, "/api/times").await;
    assert_eq!(times.as_array().unwrap().len(), 1);
    let state = get_json(&web, "/api/state").await;
    assert_eq!(state["capture"]["capture"], capture);

    // The journal keeps the robot's order, though a capture's overlay is drawn after its answer.
    let Reply::Captured { capture: second, .. } = robot.call(Request::Capture).await.unwrap() else { panic!() };
    let Reply::Object { object: next, .. } = robot.call(Request::NextObject).await.unwrap() else { panic!() };
    until(&web, "/api/capture", |v| v["capture"] == second).await;
    let journal = get_json(&web, "/api/journal").await;
    let texts: Vec<&str> = journal.as_array().unwrap().iter().map(|l| l["text"].as_str().unwrap()).collect();
    assert!(
        texts[texts.len() - 2].starts_with(&format!("capture {second}"))
            && texts[texts.len() - 1].starts_with(&format!("object {next} handed out")),
        "{texts:?}"
    );

    let _ = stop.send(());
    running.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_and_slow_browsers_are_turned_away_and_the_robot_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let running = common::start(dir.path(), 6, 22, |_| {}).await;
    let (web, hub, stop) = web_view(&running.cell).await;

    assert!(get(&web, "/nowhere").await.0.contains("404"));
    assert!(get(&web, "/api/../etc/passwd").await.0.contains("404"));
    assert!(raw(&web, b"POST /api/state HTTP/1.1\r\nContent-Length: 2\r\n\r\n{}").await.0.contains("405"));
    assert!(raw(&web, b"DELETE / HTTP/1.1\r\n\r\n").await.0.contains("405"));
    assert!(raw(&web, b"\x16\x03\x01\x02\x00\x01\r\n\r\n").await.0.contains("400"));
    let huge = format!("GET / HTTP/1.1\r\nX-Pad: {}\r\n\r\n", "a".repeat(20_000));
    assert!(raw(&web, huge.as_bytes()).await.0.contains("431"));
    // HEAD has the head only.
    let (status, head, body) = raw(&web, b"HEAD /api/stats HTTP/1.1\r\n\r\n").await;
    assert!(status.contains("200") && head.contains("Content-Length") && body.is_empty());

    // Browsers that never finish their request: a new one every 300 ms (some 17 at once, under
    // the view's 32) for as long as the robot's capture runs, so that some are always waiting on
    // their deadline whatever the capture costs on this machine. A cell that served the robot
    // only between browsers would never answer it.
    let stalled = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let roller = {
        let (web, stalled) = (web.clone(), Arc::clone(&stalled));
        tokio::spawn(async move {
            let mut slow = Vec::new();
            while !stalled.load(std::sync::atomic::Ordering::SeqCst) {
                let mut s = TcpStream::connect(&web).await.unwrap();
                s.write_all(b"GET / HTTP/1.1\r\nHost:").await.unwrap();
                slow.push(s);
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
            slow
        })
    };
    tokio::time::sleep(Duration::from_millis(500)).await;
    // The robot's work is not held up by them, nor is a browser that asks properly.
    let mut robot = Client::connect(&running.addr, Encoding::Frames).await.unwrap();
    let answer = tokio::time::timeout(Duration::from_secs(120), robot.call(Request::Capture)).await;
    stalled.store(true, std::sync::atomic::Ordering::SeqCst);
    let slow = roller.await.unwrap();
    let Ok(Ok(Reply::Captured { capture, .. })) = answer else {
        panic!("the capture was not answered while slow browsers were waiting")
    };
    assert!(slow.len() >= 3, "only {} slow browsers were waiting", slow.len());
    until(&web, "/api/capture", |v| v["capture"] == capture).await;
    // The slow ones are closed at the deadline.
    for mut s in slow {
        let mut b = [0u8; 16];
        let n = tokio::time::timeout(HEAD_TIMEOUT + Duration::from_secs(5), s.read(&mut b)).await.unwrap().unwrap_or(0);
        assert_eq!(n, 0, "a slow browser got an answer");
    }
    assert_eq!(hub.state().stats.captures, 1);
    let _ = stop.send(());
    running.stop().await;
}

/// Reads server-sent events from `s` until one named `event` arrives; its data.
async fn next_event(s: &mut TcpStream, pending: &mut String, event: &str) -> serde_json::Value {
    let mut buf = [0u8; 65536];
    loop {
        while let Some(end) = pending.find("\n\n") {
            let block: String = pending.drain(..end + 2).collect();
            let mut name = "message";
            let mut data = String::new();
            for line in block.lines() {
                if let Some(n) = line.strip_prefix("event: ") {
                    name = n;
                } else if let Some(d) = line.strip_prefix("data: ") {
                    data.push_str(d);
                }
            }
            if name == event {
                return serde_json::from_str(&data).unwrap();
            }
        }
        let n = tokio::time::timeout(Duration::from_secs(30), s.read(&mut buf)).await.unwrap().unwrap();
        assert!(n > 0, "the event stream ended");
        pending.push_str(std::str::from_utf8(&buf[..n]).unwrap());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_watchers_see_each_capture_and_its_picture_and_the_robot_is_answered_as_before() {
    let dir = tempfile::tempdir().unwrap();
    let running = common::start(dir.path(), 6, 23, |_| {}).await;
    let (web, hub, stop) = web_view(&running.cell).await;
    let mut watchers = Vec::new();
    for _ in 0..20 {
        let mut s = TcpStream::connect(&web).await.unwrap();
        s.write_all(b"GET /events HTTP/1.1\r\nAccept: text/event-stream\r\n\r\n").await.unwrap();
        let mut pending = String::new();
        let state = next_event(&mut s, &mut pending, "state").await;
        assert_eq!(state["capture"], serde_json::Value::Null);
        watchers.push((s, pending));
    }
    assert_eq!(hub.watchers(), 20);
    let mut robot = Client::connect(&running.addr, Encoding::Json).await.unwrap();
    for round in 1..=2 {
        let Reply::Captured { capture, found, .. } = robot.call(Request::Capture).await.unwrap() else { panic!() };
        let answered = Instant::now();
        for (s, pending) in &mut watchers {
            let c = next_event(s, pending, "capture").await;
            assert_eq!((c["capture"].as_i64(), c["found"].as_i64()), (Some(capture as i64), Some(found as i64)));
        }
        eprintln!(
            "round {round}: every watcher had capture {capture} {:.0} ms after the robot's answer",
            answered.elapsed().as_secs_f64() * 1e3
        );
        // Then each asks for the picture at once, as the page does, its event stream still open.
        let pictures: Vec<_> = (0..watchers.len())
            .map(|_| {
                let web = web.clone();
                tokio::spawn(async move { get(&web, "/capture.png").await })
            })
            .collect();
        for p in pictures {
            let (status, head, png) = p.await.unwrap();
            assert!(status.contains("200") && head.contains("image/png") && !png.is_empty(), "{status}");
        }
    }
    drop(watchers);
    let _ = stop.send(());
    running.stop().await;
}
