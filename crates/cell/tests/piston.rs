//! The piston cell through the server: a simulated belt, pushes that stand lying pistons up,
//! stretch grasps, in the robot's base frame.

use std::sync::{Arc, Mutex};

use binpick_cell::client::{Client, Encoding};
use binpick_cell::demo::write_piston_demo_config;
use binpick_cell::piston::{BeltWorld, MAX_ROUNDS};
use binpick_cell::protocol::{Reply, Request, Status};
use binpick_cell::robot::run_piston_cycles;
use binpick_cell::server::{Cell, Server};
use binpick_cell::source::{sim_t_world_base, Source};
use binpick_grasp::piston::PistonSpec;

/// A piston cell on a simulated belt of 6 pistons (3 lying), its configuration changed by
/// `configure`, served on a free port: its address, the belt, and the server's stop.
async fn serve_with(
    dir: &std::path::Path,
    seed: u64,
    configure: impl FnOnce(&mut binpick_cell::config::CellConfig),
) -> (String, Arc<Mutex<BeltWorld>>, tokio::sync::oneshot::Sender<()>) {
    let world = BeltWorld::new(&PistonSpec::default(), 6, 3, seed).unwrap();
    let t_base_cam = sim_t_world_base().inverse() * world.t_belt_cam();
    let mut config = write_piston_demo_config(dir, binpick_core::pose_to_rows(&t_base_cam), 6, 3, seed).unwrap();
    configure(&mut config);
    let world = Arc::new(Mutex::new(world));
    let cell = Arc::new(Cell::new(&config, Some(Source::Belt(Arc::clone(&world)))).unwrap());
    let server = Server::bind(cell, "127.0.0.1:0").await.unwrap();
    let addr = server.local_addr().unwrap().to_string();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(server.run(async {
        let _ = rx.await;
    }));
    (addr, world, tx)
}

async fn serve(dir: &std::path::Path, seed: u64) -> (String, Arc<Mutex<BeltWorld>>, tokio::sync::oneshot::Sender<()>) {
    serve_with(dir, seed, |_| {}).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robot_pushes_lying_pistons_up_and_picks_every_one() {
    let dir = tempfile::tempdir().unwrap();
    for (seed, enc) in [(1000, Encoding::Frames), (1001, Encoding::Json)] {
        let (addr, world, stop) = serve(dir.path(), seed).await;
        let mut robot = Client::connect(&addr, enc).await.unwrap();
        let report = run_piston_cycles(&mut robot, &world, &sim_t_world_base(), MAX_ROUNDS).await.unwrap();
        // Ground truth: the simulated belt.
        let left = world.lock().unwrap().remaining();
        assert_eq!(left, report.pistons_left);
        assert!(left <= 1, "seed {seed}: {left} of 6 left: {report:?}");
        assert_eq!(report.picked(), 6 - left);
        let pushed: Vec<_> = report.attempts.iter().filter(|a| a.pushed).collect();
        assert!(pushed.len() >= 3, "{report:?}");
        assert!(pushed.iter().filter(|a| a.success).count() >= 2);
        assert!(report.trace.iter().any(|s| s.to == "push"));
        let _ = stop.send(());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lying_piston_is_pushed_before_it_is_grasped() {
    let dir = tempfile::tempdir().unwrap();
    let (addr, _world, stop) = serve(dir.path(), 1002).await;
    let mut c = Client::connect(&addr, Encoding::Frames).await.unwrap();
    let Reply::Captured { pickable, .. } = c.call(Request::Capture).await.unwrap() else { panic!() };
    assert!(pickable >= 5, "{pickable}");
    // Standing pistons come first; the lying ones after.
    let (mut standing, mut lying) = (Vec::new(), Vec::new());
    while let Ok(Reply::Object { object, .. }) = c.call(Request::NextObject).await {
        match c.call(Request::Grasp { object }).await {
            Ok(Reply::Grasp { opening, force, approach, .. }) => {
                assert!(lying.is_empty(), "a standing piston after a lying one");
                assert!(opening > 0.02 && force > 0.0 && approach > 0.0, "{opening} {force} {approach}");
                standing.push(object);
            }
            Err(e) => {
                assert_eq!(e.status(), Some(Status::NeedsPush));
                lying.push(object);
            }
            Ok(r) => panic!("{r:?}"),
        }
    }
    assert_eq!(standing.len(), 3);
    assert_eq!(lying.len(), 3);
    let e = c.call(Request::Push { object: standing[0] }).await.unwrap_err();
    assert_eq!(e.status(), Some(Status::BadPayload));
    let Reply::Push { force, stroke, pose, .. } = c.call(Request::Push { object: lying[0] }).await.unwrap() else {
        panic!()
    };
    // The window's middle for binpick's default piston, a stroke of a few centimetres, the
    // pins pointing down in the base frame.
    assert!(force > 1.0 && force < 2.5, "{force}");
    assert!(stroke > 0.01 && stroke < 0.2, "{stroke}");
    let down = binpick_core::pose_from_rows(&pose).unwrap().rotation * binpick_core::Vector3::z();
    assert!(down.z < -0.999, "{down:?}");
    assert!(matches!(c.call(Request::Grasp { object: lying[0] }).await.unwrap(), Reply::Grasp { .. }));
    let _ = stop.send(());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_piston_cell_reads_belt_images_from_a_folder() {
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join("belt");
    std::fs::create_dir_all(&images).unwrap();
    let o = binpick_sim::conveyor::ConveyorOptions::new(6, 3, 1003);
    let scene = binpick_sim::conveyor::make_conveyor_scene(&o).unwrap();
    binpick_io::json::write_camera(&images.join("camera.json"), &scene.camera, None).unwrap();
    binpick_io::image::write_gray8(&images.join("belt_0001.png"), &scene.image).unwrap();
    let mut config =
        write_piston_demo_config(dir.path(), binpick_core::pose_to_rows(&binpick_core::Pose::identity()), 6, 3, 0)
            .unwrap();
    config.source =
        binpick_cell::config::SourceConfig::BeltFolder { dir: images, camera: None, belt_distance: o.camera_height };
    config.check().unwrap();
    let cell = Arc::new(Cell::new(&config, None).unwrap());
    let server = Server::bind(cell, "127.0.0.1:0").await.unwrap();
    let addr = server.local_addr().unwrap().to_string();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(server.run(async {
        let _ = rx.await;
    }));
    let mut c = Client::connect(&addr, Encoding::Json).await.unwrap();
    let Reply::Captured { found, pickable, .. } = c.call(Request::Capture).await.unwrap() else { panic!() };
    assert_eq!(found, 6);
    assert!(pickable >= 5, "{pickable}");
    // With T_base_cam the identity, poses are in the camera frame: a piston's place lies the
    // belt distance below the camera.
    let Reply::Object { pose, .. } = c.call(Request::NextObject).await.unwrap() else { panic!() };
    assert!((pose[2][3] - o.camera_height).abs() < 1e-6, "{pose:?}");
    let _ = tx.send(());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_piston_cells_detector_takes_its_options_from_the_configuration() {
    let dir = tempfile::tempdir().unwrap();
    for (min_axis, expect_found) in [(6.0, true), (400.0, false)] {
        // `[detect] min_axis`: no rim of these pistons is 400 px across.
        let (addr, _world, tx) = serve_with(dir.path(), 1004, |config| {
            config.detect.min_axis = min_axis;
            config.detect.small_axis = min_axis;
        })
        .await;
        let mut c = Client::connect(&addr, Encoding::Json).await.unwrap();
        let Reply::Captured { found, .. } = c.call(Request::Capture).await.unwrap() else { panic!() };
        assert_eq!(found, if expect_found { 6 } else { 0 }, "min_axis {min_axis}");
        let _ = tx.send(());
    }
}
