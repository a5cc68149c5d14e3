//! `binpick demo`, `binpick serve`, `binpick robot-sim`.

use std::sync::{Arc, Mutex};

use anyhow::Context;
use binpick_cell::client::{Client, Encoding};
use binpick_cell::config::CellConfig;
use binpick_cell::demo::{run_demo as demo, sample_gripper, DemoOptions, DemoPart};
use binpick_cell::recording::Recording;
use binpick_cell::robot::{run_pick_cycles, RobotOptions};
use binpick_cell::server::{Cell, Server, Watcher};
use binpick_cell::source::{sim_t_base_cam, sim_t_world_base, sim_world, write_sim_calibration};
use binpick_cell::web::{WebConfig, WebHub, WebServer};
use binpick_cell::CellError;
use binpick_grasp::GripperFile;

use crate::cli::{DemoArgs, RobotSimArgs, ServeArgs};
use crate::{bad_input, emit};

/// The cell's log to stderr: `RUST_LOG` picks the level (default: info for the cell).
fn init_logging(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ =
        // Colours only for a terminal: a log file gets plain text.
        tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(std::io::stderr)
            .with_target(false)
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .try_init();
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().context("starting the async runtime")
}

/// A configuration error is the user's; the rest are failures.
fn cell_error(e: CellError) -> anyhow::Error {
    match e {
        _ if e.is_bad_input() => bad_input(e),
        other => anyhow::Error::new(other),
    }
}

/// `binpick demo`.
pub fn run_demo(a: &DemoArgs) -> anyhow::Result<()> {
    init_logging("warn");
    let o = DemoOptions {
        bins: a.bins,
        count: a.count,
        seed: a.seed,
        out: a.out.clone(),
        encoding: if a.json_lines { Encoding::Json } else { Encoding::Frames },
        overlays: a.overlays,
        belts: a.belts,
        pistons: a.pistons,
        facing_forward: a.facing_forward,
        part: match (&a.part, &a.grasps) {
            (Some(mesh), Some(grasps)) => Some(DemoPart {
                mesh: mesh.clone(),
                mesh_unit: a.mesh_unit,
                grasps: grasps.clone(),
                gripper: a.gripper.clone(),
            }),
            _ => None,
        },
        pile: a.pile,
        web: (!a.no_web).then(|| binpick_cell::web::WebConfig::on(&a.web)),
        web_linger_s: a.web_linger,
        rerun: a.rerun.clone(),
    };
    if let Some(w) = &o.web {
        w.check().map_err(|e| bad_input(anyhow::anyhow!("--web: {}", e.message())))?;
    }
    if !(a.web_linger >= 0.0 && a.web_linger <= 3600.0) {
        return Err(bad_input(anyhow::anyhow!("--web-linger {}: must be 0 to 3600 s", a.web_linger)));
    }
    if o.bins > 100 || o.belts > 100 || o.bins + o.belts == 0 {
        return Err(bad_input(anyhow::anyhow!("--bins {} --belts {}: 0 to 100 each, not both 0", o.bins, o.belts)));
    }
    if !(1..=60).contains(&o.count) {
        return Err(bad_input(anyhow::anyhow!("--count {}: must be 1 to 60", o.count)));
    }
    if !(1..=12).contains(&o.pistons) || o.facing_forward > o.pistons {
        return Err(bad_input(anyhow::anyhow!(
            "--pistons {} --facing-forward {}: 1 to 12 pistons, at most all lying",
            o.pistons,
            o.facing_forward
        )));
    }
    eprintln!(
        "binpick demo: {} bin(s) of {} {} and {} belt(s) of {} pistons through the cell on loopback; report in {}",
        o.bins,
        o.count,
        a.part.as_ref().map_or("gears".to_string(), |p| p.display().to_string()),
        o.belts,
        o.pistons,
        o.out.display()
    );
    let report = runtime()?.block_on(demo(&o, |line| eprintln!("  {line}"))).map_err(cell_error)?;
    emit(&report.summary())?;
    emit(&format!("report: {}\n", o.out.join("summary.txt").display()))
}

/// `binpick serve`.
pub fn run_serve(a: &ServeArgs) -> anyhow::Result<()> {
    init_logging("info");
    let config = CellConfig::read(&a.config).map_err(cell_error)?;
    let listen = a.listen.clone().unwrap_or_else(|| config.server.listen.clone());
    let rt = runtime()?;
    let web = match (&a.web, &config.web) {
        (Some(addr), c) => Some(WebConfig { listen: addr.clone(), ..c.clone().unwrap_or_else(|| WebConfig::on(addr)) }),
        (None, c) => c.clone(),
    };
    if let Some(w) = &web {
        w.check().map_err(|e| bad_input(anyhow::anyhow!("--web: {}", e.message())))?;
    }
    let recording = a.rerun.as_deref().map(Recording::create).transpose().map_err(cell_error)?.map(Arc::new);
    rt.block_on(async {
        let cell = Arc::new(Cell::new(&config, None).map_err(cell_error)?);
        if let (Some(r), Some(path)) = (&recording, &a.rerun) {
            cell.watch(Arc::clone(r) as Arc<dyn Watcher>);
            eprintln!("binpick serve: recording every capture for the rerun viewer into {}", path.display());
        }
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let web_task = match &web {
            Some(w) => {
                let hub = Arc::new(WebHub::new());
                cell.watch(Arc::clone(&hub) as Arc<dyn Watcher>);
                let server = WebServer::bind(hub, w).await.map_err(cell_error)?;
                eprintln!("binpick serve: web view on http://{}/", server.local_addr().map_err(cell_error)?);
                let mut stop = stop_rx.clone();
                Some(tokio::spawn(server.run(async move {
                    let _ = stop.changed().await;
                })))
            }
            None => None,
        };
        let server = Server::bind(cell, &listen).await.map_err(cell_error)?;
        eprintln!("binpick serve: listening on {} (Ctrl-C stops)", server.local_addr().map_err(cell_error)?);
        let served = server
            .run(async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await
            .map_err(cell_error);
        let _ = stop_tx.send(true);
        if let Some(t) = web_task {
            let _ = t.await;
        }
        if let Some(r) = &recording {
            let r = r.finish().map_err(cell_error)?;
            eprintln!(
                "binpick serve: recording {} ({} captures, {:.1} MB)",
                r.path.display(),
                r.captures,
                r.bytes as f64 / 1e6
            );
        }
        served
    })
}

/// `binpick robot-sim`.
pub fn run_robot_sim(a: &RobotSimArgs) -> anyhow::Result<()> {
    init_logging("warn");
    if !(1..=60).contains(&a.count) {
        return Err(bad_input(anyhow::anyhow!("--count {}: must be 1 to 60", a.count)));
    }
    if !a.scans.is_dir() {
        return Err(bad_input(anyhow::anyhow!("--scans {}: no such folder", a.scans.display())));
    }
    let gripper = match &a.gripper {
        Some(p) => {
            let file: GripperFile = binpick_io::config::read_toml(p).map_err(bad_input)?;
            file.into_gripper().map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", p.display())))?
        }
        None => sample_gripper().map_err(cell_error)?,
    };
    let mesh = binpick_sim::shapes::gear(&Default::default()).context("the built-in gear")?;
    let world = sim_world(&mesh, a.count, a.seed).map_err(cell_error)?;
    // The camera the cell must be calibrated for, and where the robot stands.
    write_sim_calibration(&a.scans, &world, RobotOptions::default().depth_unit_m).map_err(cell_error)?;
    eprintln!(
        "binpick robot-sim: {} gears; camera.json and bin.toml in {}; the cell's camera.t_base_cam must be {:?}",
        a.count,
        a.scans.display(),
        binpick_core::pose_to_rows(&sim_t_base_cam(&world))
    );
    let world = Mutex::new(world);
    let encoding = if a.json_lines { Encoding::Json } else { Encoding::Frames };
    let report = runtime()?.block_on(async {
        let mut client =
            Client::connect(&a.connect, encoding).await.with_context(|| format!("connecting to {}", a.connect))?;
        let o = RobotOptions { scans: Some(a.scans.clone()), ..Default::default() };
        run_pick_cycles(&mut client, &world, &gripper, &sim_t_world_base(), &o).await.map_err(anyhow::Error::new)
    })?;
    if a.json {
        return emit(&format!("{}\n", serde_json::to_string_pretty(&report)?));
    }
    emit(&format!(
        "{}/{} picked in {} attempts, {} left, {:?}, {:.1} s\n",
        report.picked(),
        report.parts_at_start,
        report.attempts.len(),
        report.parts_left,
        report.ending,
        report.wall_s
    ))
}
