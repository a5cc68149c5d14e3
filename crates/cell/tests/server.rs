//! The cell's server against simulated bins: pick cycles in both encodings, malformed input,
//! slow and vanishing clients, busy and timed-out requests, a restart, and load.

mod common;

use std::time::{Duration, Instant};

use binpick_cell::client::{Client, ClientError, Encoding};
use binpick_cell::demo::sample_gripper;
use binpick_cell::protocol::{Frame, MessageType, Reply, Request, Status, RESPONSE_BIT};
use binpick_cell::robot::{run_pick_cycles, RobotOptions};
use binpick_cell::source::sim_t_world_base;

fn refused(r: Result<Reply, ClientError>) -> Status {
    match r {
        Err(e) => e.status().unwrap_or_else(|| panic!("not a refusal: {e}")),
        Ok(r) => panic!("answered {r:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pick_cycles_in_both_encodings_empty_the_bins() {
    let dir = tempfile::tempdir().unwrap();
    let gripper = sample_gripper().unwrap();
    for (encoding, seed) in [(Encoding::Frames, 21), (Encoding::Json, 22)] {
        let cell = common::start(dir.path(), 5, seed, |_| {}).await;
        let mut robot = Client::connect(&cell.addr, encoding).await.unwrap();
        let report = run_pick_cycles(&mut robot, &cell.world, &gripper, &sim_t_world_base(), &RobotOptions::default())
            .await
            .unwrap();
        // Ground truth: the simulator's bin, not the robot's word.
        let left = cell.world.lock().unwrap().remaining();
        assert_eq!(report.parts_left, left);
        assert!(left <= 1, "{encoding:?}: {left} of 5 gears left: {report:?}");
        assert_eq!(report.picked(), 5 - left);
        // Every pick was reported once, and the cell counted them.
        let mut ids: Vec<i32> = report.attempts.iter().map(|a| a.object).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), report.attempts.len());
        let mut pc = Client::connect(&cell.addr, Encoding::Json).await.unwrap();
        let Reply::State { succeeded, failed, .. } = pc.call(Request::Status).await.unwrap() else { panic!() };
        assert_eq!(succeeded as usize, report.picked());
        assert_eq!((succeeded + failed) as usize, report.attempts.len());
        // The cycle ran on the automaton: perceive ... verify, and back.
        assert!(report.trace.iter().any(|s| s.from == "verify" && s.to == "perceive"));
        let last = cell.cell.last_capture().expect("a capture");
        assert!(last.view.times().total_ms > 0.0);
        cell.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_frames_are_answered_with_their_status_and_the_connection_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let cell = common::start(dir.path(), 1, 3, |_| {}).await;
    let mut c = Client::connect(&cell.addr, Encoding::Frames).await.unwrap();
    let ping = Request::Ping { token: 41 }.to_frame(1);
    // Garbage first (it must start with the magic word's first byte to be taken for frames).
    c.send_raw(b"BPK? not a frame").await.unwrap();
    c.send_raw(&ping.encode()).await.unwrap();
    // The skipped bytes are reported once, however they arrived, then the ping is answered.
    let mut statuses = Vec::new();
    let f = loop {
        let f = c.read_frame().await.unwrap();
        if f.status == Status::Ok as i32 {
            break f;
        }
        statuses.push(f.status);
    };
    assert_eq!(f.payload[0], 41);
    assert_eq!(statuses, vec![Status::BadMagic as i32]);
    // Unknown type, a response sent as a request, a report with a result of 2.
    for (frame, want) in [
        (Frame::new(99, 7, Status::Ok, &[]), Status::UnknownType),
        (Frame::new(MessageType::Ping as i32 | RESPONSE_BIT, 8, Status::Ok, &[]), Status::UnknownType),
        (Frame::new(MessageType::Report as i32, 9, Status::Ok, &[0, 2]), Status::BadPayload),
        (Frame::new(MessageType::Grasp as i32, 10, Status::Ok, &[12345]), Status::BadPayload),
        (Frame::new(MessageType::Select as i32, 11, Status::Ok, &[3, 0]), Status::BadPayload),
        (Frame::new(MessageType::NextObject as i32, 12, Status::Ok, &[]), Status::NoObject),
    ] {
        c.send_raw(&frame.encode()).await.unwrap();
        let f = c.read_frame().await.unwrap();
        assert_eq!((f.seq, f.status), (frame.seq, want as i32), "{frame:?}");
    }
    // A frame of 20 words, one claiming 2^30 words, a corrupted checksum: each reported, and
    // the ping after them answered.
    let mut long = ping.encode().to_vec();
    long[4..8].copy_from_slice(&20i32.to_be_bytes());
    long.extend_from_slice(&[0u8; 16]);
    let mut huge = ping.encode().to_vec();
    huge[4..8].copy_from_slice(&(1i32 << 30).to_be_bytes());
    let mut corrupt = ping.encode();
    corrupt[20] ^= 0x40;
    for (bytes, want) in [(long, Status::BadLength), (huge, Status::BadLength), (corrupt.to_vec(), Status::BadChecksum)]
    {
        c.send_raw(&bytes).await.unwrap();
        c.send_raw(&ping.encode()).await.unwrap();
        let mut statuses = Vec::new();
        loop {
            let f = c.read_frame().await.unwrap();
            statuses.push(f.status);
            if f.status == Status::Ok as i32 {
                assert_eq!(f.payload[0], 41);
                break;
            }
        }
        assert_eq!(statuses, vec![want as i32, Status::Ok as i32], "{want:?}: one error per damaged frame");
    }
    // Still serving: a normal call on the same connection.
    assert_eq!(c.call(Request::Ping { token: 5 }).await.unwrap(), Reply::Pong { token: 5 });
    cell.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_json_lines_are_answered_and_the_connection_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let cell = common::start(dir.path(), 1, 3, |_| {}).await;
    let mut c = Client::connect(&cell.addr, Encoding::Json).await.unwrap();
    let long = format!("{{\"id\": 1, \"cmd\": \"ping\", \"pad\": \"{}\"}}\n", "x".repeat(70_000));
    for (line, want) in [
        ("this is not json\n".to_string(), "bad_payload"),
        ("{\"id\": 4, \"cmd\": \"fly\"}\n".into(), "unknown_type"),
        ("{\"id\": 5}\n".into(), "unknown_type"),
        ("{\"id\": 6, \"cmd\": \"grasp\"}\n".into(), "bad_payload"),
        ("{\"id\": 7, \"cmd\": \"report\", \"object\": 3, \"success\": \"yes\"}\n".into(), "bad_payload"),
        ("{\"id\": 8, \"cmd\": \"grasp\", \"object\": 3}\n".into(), "bad_payload"),
        (long, "bad_length"),
    ] {
        c.send_raw(line.as_bytes()).await.unwrap();
        let answer: serde_json::Value = serde_json::from_str(&c.read_line().await.unwrap()).unwrap();
        assert_eq!(answer["status"], want, "{}: {answer}", &line[..line.len().min(60)]);
        assert!(answer["error"].as_str().is_some_and(|e| !e.is_empty()));
    }
    assert_eq!(c.call(Request::Ping { token: 9 }).await.unwrap(), Reply::Pong { token: 9 });
    cell.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_client_blocks_no_one_and_is_dropped_after_the_idle_limit() {
    let dir = tempfile::tempdir().unwrap();
    let cell = common::start(dir.path(), 1, 3, |c| c.server.idle_timeout_s = 3.0).await;
    let mut stalled = Client::connect(&cell.addr, Encoding::Frames).await.unwrap();
    stalled.send_raw(&Request::Status.to_frame(1).encode()[..30]).await.unwrap();
    let mut other = Client::connect(&cell.addr, Encoding::Frames).await.unwrap();
    let t = Instant::now();
    assert_eq!(other.call(Request::Ping { token: 1 }).await.unwrap(), Reply::Pong { token: 1 });
    assert!(t.elapsed() < Duration::from_secs(2), "the other client waited {:?}", t.elapsed());
    // The stalled one is closed by the server.
    let r = tokio::time::timeout(Duration::from_secs(10), stalled.read_frame()).await.expect("closed in time");
    assert!(matches!(r, Err(ClientError::Io(_))), "{r:?}");
    cell.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_leaves_mid_cycle_leaves_a_consistent_cell() {
    let dir = tempfile::tempdir().unwrap();
    let cell = common::start(dir.path(), 4, 8, |_| {}).await;
    let mut a = Client::connect(&cell.addr, Encoding::Frames).await.unwrap();
    let Reply::Captured { pickable, .. } = a.call(Request::Capture).await.unwrap() else { panic!() };
    assert!(pickable >= 2, "{pickable}");
    let Reply::Object { object, .. } = a.call(Request::NextObject).await.unwrap() else { panic!() };
    drop(a);
    let mut b = Client::connect(&cell.addr, Encoding::Json).await.unwrap();
    let Reply::State { waiting, .. } = b.call(Request::Status).await.unwrap() else { panic!() };
    assert_eq!(waiting, pickable - 1);
    // Its object can be grasped and reported by whoever finishes the cycle, once.
    assert!(matches!(b.call(Request::Grasp { object }).await.unwrap(), Reply::Grasp { object: o, .. } if o == object));
    assert_eq!(b.call(Request::Report { object, success: true }).await.unwrap(), Reply::Done);
    assert_eq!(refused(b.call(Request::Report { object, success: false }).await), Status::AlreadyReported);
    assert_eq!(refused(b.call(Request::Grasp { object }).await), Status::AlreadyReported);
    let Reply::State { succeeded, failed, .. } = b.call(Request::Status).await.unwrap() else { panic!() };
    assert_eq!((succeeded, failed), (1, 0));
    // The next object is another one.
    let Reply::Object { object: next, .. } = b.call(Request::NextObject).await.unwrap() else { panic!() };
    assert_ne!(next, object);
    cell.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_capture_while_one_runs_is_busy_and_one_past_the_limit_times_out_without_a_trace() {
    let dir = tempfile::tempdir().unwrap();
    let cell = common::start(dir.path(), 6, 4, |_| {}).await;
    let addr = cell.addr.clone();
    let first = tokio::spawn(async move {
        let mut a = Client::connect(&addr, Encoding::Frames).await.unwrap();
        a.call(Request::Capture).await
    });
    tokio::time::sleep(Duration::from_millis(30)).await;
    let mut b = Client::connect(&cell.addr, Encoding::Frames).await.unwrap();
    assert_eq!(refused(b.call(Request::Capture).await), Status::Busy);
    assert!(matches!(first.await.unwrap(), Ok(Reply::Captured { .. })));
    cell.stop().await;
    // A limit no capture can meet.
    let cell = common::start(dir.path(), 6, 4, |c| c.server.request_timeout_s = 0.001).await;
    let mut c = Client::connect(&cell.addr, Encoding::Json).await.unwrap();
    assert_eq!(refused(c.call(Request::Capture).await), Status::Timeout);
    let Reply::State { state, waiting, .. } = c.call(Request::Status).await.unwrap() else { panic!() };
    assert_eq!((state, waiting), (0, 0), "a timed-out capture changed the state");
    assert_eq!(refused(c.call(Request::NextObject).await), Status::NoObject);
    cell.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_cell_remembers_what_it_handed_out_and_what_was_reported() {
    let dir = tempfile::tempdir().unwrap();
    let journal = dir.path().join("state/picks.jsonl");
    let j = journal.clone();
    let cell = common::start(dir.path(), 5, 6, move |c| c.server.journal = Some(j)).await;
    let mut c = Client::connect(&cell.addr, Encoding::Frames).await.unwrap();
    c.call(Request::Capture).await.unwrap();
    let Reply::Object { object: a, .. } = c.call(Request::NextObject).await.unwrap() else { panic!() };
    let Reply::Object { object: b, .. } = c.call(Request::NextObject).await.unwrap() else { panic!() };
    let Reply::Grasp { pose: grasp_b, .. } = c.call(Request::Grasp { object: b }).await.unwrap() else { panic!() };
    c.call(Request::Report { object: a, success: true }).await.unwrap();
    let world = std::sync::Arc::clone(&cell.world);
    cell.stop().await;
    // The same cell again, on the same bin, after a restart.
    let mut config = common::config(dir.path(), &world.lock().unwrap(), 5, 6);
    config.server.journal = Some(journal);
    let cell = common::serve(config, world).await;
    let mut c = Client::connect(&cell.addr, Encoding::Json).await.unwrap();
    let Reply::State { succeeded, .. } = c.call(Request::Status).await.unwrap() else { panic!() };
    assert_eq!(succeeded, 1);
    assert_eq!(refused(c.call(Request::Report { object: a, success: true }).await), Status::AlreadyReported);
    let Reply::Grasp { pose, .. } = c.call(Request::Grasp { object: b }).await.unwrap() else { panic!() };
    // The frame carried it in fixed point (1 µm), the journal in full.
    for (r, s) in pose.iter().zip(&grasp_b) {
        for (x, y) in r.iter().zip(s) {
            assert!((x - y).abs() < 2e-6, "{pose:?} vs {grasp_b:?}");
        }
    }
    c.call(Request::Report { object: b, success: false }).await.unwrap();
    let Reply::Captured { .. } = c.call(Request::Capture).await.unwrap() else { panic!() };
    let Reply::Object { object: n, .. } = c.call(Request::NextObject).await.unwrap() else { panic!() };
    assert!(n > b, "ids go on after a restart: {n} after {b}");
    let Reply::State { succeeded, failed, .. } = c.call(Request::Status).await.unwrap() else { panic!() };
    assert_eq!((succeeded, failed), (1, 1));
    cell.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_clients_with_two_hundred_requests_each_get_every_answer_right() {
    let dir = tempfile::tempdir().unwrap();
    let cell = common::start(dir.path(), 13, 1, |_| {}).await;
    let mut c = Client::connect(&cell.addr, Encoding::Frames).await.unwrap();
    let Reply::Captured { pickable, .. } = c.call(Request::Capture).await.unwrap() else { panic!() };
    let mut tasks = Vec::new();
    for k in 0..50 {
        let addr = cell.addr.clone();
        tasks.push(tokio::spawn(async move {
            let enc = if k % 2 == 0 { Encoding::Frames } else { Encoding::Json };
            let mut c = Client::connect(&addr, enc).await.unwrap();
            let mut handed = Vec::new();
            for i in 0..200 {
                match i % 4 {
                    0 => {
                        let token = k * 1000 + i;
                        assert_eq!(c.call(Request::Ping { token }).await.unwrap(), Reply::Pong { token });
                    }
                    1 => assert!(matches!(c.call(Request::Status).await.unwrap(), Reply::State { .. })),
                    2 => match c.call(Request::NextObject).await {
                        Ok(Reply::Object { object, .. }) => handed.push(object),
                        r => assert_eq!(refused(r), Status::NoObject),
                    },
                    _ => assert_eq!(refused(c.call(Request::Grasp { object: -1 - k }).await), Status::BadPayload),
                }
            }
            handed
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.unwrap());
    }
    // Every object was handed out exactly once.
    all.sort_unstable();
    let n = all.len();
    all.dedup();
    assert_eq!((all.len(), n), (pickable as usize, pickable as usize));
    cell.stop().await;
}
