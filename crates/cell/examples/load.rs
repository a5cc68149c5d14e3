//! Round trips and load on loopback: N clients × M requests against a cell on a simulated bin.
//!
//! `cargo run --release -p binpick-cell --example load -- [CLIENTS 50] [REQUESTS 200]`
//!
//! First one client alone (ping, status, next object, grasp, report: the cycle's cheap
//! requests, the round trip a robot waits for), then all clients at once, half speaking
//! frames and half JSON lines; prints medians, 99th percentiles and failures.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use binpick_cell::client::{Client, Encoding};
use binpick_cell::demo::write_demo_config;
use binpick_cell::protocol::{Reply, Request, Status};
use binpick_cell::server::{Cell, Server};
use binpick_cell::source::{sim_t_base_cam, sim_world, Source};

fn stats(name: &str, v: &mut [f64]) {
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    println!("  {name:<28} n {:6}  median {:7.3} ms  p99 {:7.3} ms  max {:7.3} ms", v.len(), q(0.5), q(0.99), q(1.0));
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    let clients: usize = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(50);
    let requests: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(200);
    let dir = tempfile::tempdir().unwrap();
    let mesh = binpick_sim::shapes::gear(&Default::default()).unwrap();
    let world = sim_world(&mesh, 13, 1).unwrap();
    let config =
        write_demo_config(dir.path(), binpick_core::pose_to_rows(&sim_t_base_cam(&world)), 13, 1, None).unwrap();
    let cell = Arc::new(Cell::new(&config, Some(Source::Sim(Arc::new(Mutex::new(world))))).unwrap());
    let server = Server::bind(cell, "127.0.0.1:0").await.unwrap();
    let addr = server.local_addr().unwrap().to_string();
    tokio::spawn(server.run(std::future::pending()));
    println!("one client, {requests} rounds of each request:");
    for enc in [Encoding::Frames, Encoding::Json] {
        let mut c = Client::connect(&addr, enc).await.unwrap();
        let t = Instant::now();
        let Ok(Reply::Captured { pickable, .. }) = c.call(Request::Capture).await else { panic!("capture") };
        println!("  {enc:?}: capture (locate + plan) {:.1} ms, {pickable} objects", t.elapsed().as_secs_f64() * 1e3);
        let mut by: [(&str, Vec<f64>); 5] =
            [("ping", vec![]), ("status", vec![]), ("next_object", vec![]), ("grasp", vec![]), ("report", vec![])];
        for i in 0..requests {
            let t = Instant::now();
            c.call(Request::Ping { token: i as i32 }).await.unwrap();
            by[0].1.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            c.call(Request::Status).await.unwrap();
            by[1].1.push(t.elapsed().as_secs_f64() * 1e3);
            if i < pickable as usize {
                let t = Instant::now();
                let Ok(Reply::Object { object, .. }) = c.call(Request::NextObject).await else { panic!() };
                by[2].1.push(t.elapsed().as_secs_f64() * 1e3);
                let t = Instant::now();
                c.call(Request::Grasp { object }).await.unwrap();
                by[3].1.push(t.elapsed().as_secs_f64() * 1e3);
                let t = Instant::now();
                c.call(Request::Report { object, success: true }).await.unwrap();
                by[4].1.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
        for (name, v) in &mut by {
            stats(&format!("{enc:?} {name}"), v);
        }
    }
    println!("{clients} clients x {requests} requests at once (ping, status, next_object, bad grasp):");
    let t = Instant::now();
    let mut tasks = Vec::new();
    for k in 0..clients {
        let addr = addr.clone();
        tasks.push(tokio::spawn(async move {
            let enc = if k % 2 == 0 { Encoding::Frames } else { Encoding::Json };
            let mut c = Client::connect(&addr, enc).await.unwrap();
            let (mut rtt, mut failures) = (Vec::with_capacity(requests), 0usize);
            for i in 0..requests {
                let req = match i % 4 {
                    0 => Request::Ping { token: i as i32 },
                    1 => Request::Status,
                    2 => Request::NextObject,
                    _ => Request::Grasp { object: -1 },
                };
                let s = Instant::now();
                let r = c.call(req).await;
                rtt.push(s.elapsed().as_secs_f64() * 1e3);
                let ok = match (i % 4, &r) {
                    (0, Ok(Reply::Pong { token })) => *token == i as i32,
                    (1, Ok(Reply::State { .. })) => true,
                    (2, Err(e)) => e.status() == Some(Status::NoObject),
                    (3, Err(e)) => e.status() == Some(Status::BadPayload),
                    _ => false,
                };
                failures += !ok as usize;
            }
            (rtt, failures)
        }));
    }
    let (mut all, mut failures) = (Vec::new(), 0);
    for task in tasks {
        let (r, f) = task.await.unwrap();
        all.extend(r);
        failures += f;
    }
    let wall = t.elapsed().as_secs_f64();
    stats("all requests", &mut all);
    println!(
        "  {} requests in {wall:.2} s ({:.0} per second), {failures} failures",
        all.len(),
        all.len() as f64 / wall
    );
}
