//! Recordings for the rerun viewer written by a served cell (only with the `rerun` feature;
//! `scripts/rerun_check.py` reads one back with rerun's own reader).
#![cfg(feature = "rerun")]

mod common;

use std::sync::Arc;

use binpick_cell::client::{Client, Encoding};
use binpick_cell::recording::Recording;
use binpick_cell::server::Watcher;
use binpick_cell::{Reply, Request};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recording_holds_every_capture_and_gets_its_name_when_finished() {
    let dir = tempfile::tempdir().unwrap();
    let running = common::start(dir.path(), 6, 21, |_| {}).await;
    let path = dir.path().join("cell.rrd");
    let rec = Arc::new(Recording::create(&path).unwrap());
    running.cell.watch(Arc::clone(&rec) as Arc<dyn Watcher>);
    // Written as .partial until finished.
    assert!(dir.path().join("cell.rrd.partial").is_file() && !path.exists());
    let mut robot = Client::connect(&running.addr, Encoding::Frames).await.unwrap();
    for _ in 0..2 {
        let Reply::Captured { .. } = robot.call(Request::Capture).await.unwrap() else { panic!("no capture") };
    }
    let summary = rec.finish().unwrap();
    assert_eq!((summary.captures, summary.dropped), (2, 0), "{summary:?}");
    assert!(path.is_file() && !dir.path().join("cell.rrd.partial").exists());
    // Two clouds of a 640 x 480 scan and two meshes: far more than a header.
    assert!(summary.bytes > 100_000, "{summary:?}");
    assert!(rec.finish().is_err(), "finished once");

    // A recording dropped unfinished leaves nothing that looks like one.
    let lost = dir.path().join("lost.rrd");
    drop(Recording::create(&lost).unwrap());
    assert!(!lost.exists() && !dir.path().join("lost.rrd.partial").exists());
}
