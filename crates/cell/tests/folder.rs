//! A cell that reads scans from a folder, and the simulated robot that puts them there.

use std::sync::{Arc, Mutex};

use binpick_cell::client::{Client, Encoding};
use binpick_cell::config::SourceConfig;
use binpick_cell::demo::{sample_gripper, write_demo_config};
use binpick_cell::protocol::{Request, Status};
use binpick_cell::robot::{run_pick_cycles, RobotOptions};
use binpick_cell::server::{Cell, Server};
use binpick_cell::source::{sim_t_base_cam, sim_t_world_base, sim_world, write_sim_calibration, FolderSource};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robot_drops_looks_into_the_folder_and_the_cell_picks_them_up() {
    let dir = tempfile::tempdir().unwrap();
    let scans = dir.path().join("scans");
    std::fs::create_dir_all(&scans).unwrap();
    let mesh = binpick_sim::shapes::gear(&Default::default()).unwrap();
    let world = Mutex::new(sim_world(&mesh, 4, 12).unwrap());
    write_sim_calibration(&scans, &world.lock().unwrap(), 1e-4).unwrap();
    let t_base_cam = binpick_core::pose_to_rows(&sim_t_base_cam(&world.lock().unwrap()));
    let mut config = write_demo_config(dir.path(), t_base_cam, 4, 12, None).unwrap();
    config.source = SourceConfig::Folder { dir: scans.clone(), camera: None, bin: Some(scans.join("bin.toml")) };
    let cell = Arc::new(Cell::new(&config, None).unwrap());
    let server = Server::bind(cell, "127.0.0.1:0").await.unwrap();
    let addr = server.local_addr().unwrap().to_string();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(server.run(async {
        let _ = rx.await;
    }));
    let mut robot = Client::connect(&addr, Encoding::Frames).await.unwrap();
    // Nothing in the folder yet: nothing to pick, and the cell says why.
    match robot.call(Request::Capture).await {
        Err(e) => {
            assert_eq!(e.status(), Some(Status::NoObject));
            assert!(e.to_string().contains("NoObject"), "{e}");
        }
        Ok(r) => panic!("{r:?}"),
    }
    let o = RobotOptions { scans: Some(scans.clone()), ..Default::default() };
    let report =
        run_pick_cycles(&mut robot, &world, &sample_gripper().unwrap(), &sim_t_world_base(), &o).await.unwrap();
    assert!(report.picked() >= 3, "{report:?}");
    assert_eq!(world.lock().unwrap().remaining(), 4 - report.picked());
    // One look per capture, the newest read each time.
    let looks = std::fs::read_dir(&scans)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "png"))
        .count();
    assert_eq!(looks, report.attempts.len() + 1);
    let src = FolderSource::new(&scans, None, None).unwrap();
    assert_eq!(src.newest().unwrap().file_name().unwrap(), format!("look_{looks:04}.png").as_str());
    // An 8-bit PNG, and a depth PNG of the wrong size, are refused with their names.
    image::GrayImage::new(8, 8).save(scans.join("look_9998.png")).unwrap();
    let e = src.capture().unwrap_err().message();
    assert!(e.contains("look_9998.png") && e.contains("16-bit"), "{e}");
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(8, 8).save(scans.join("look_9999.png")).unwrap();
    let e = src.capture().unwrap_err().message();
    assert!(e.contains("look_9999.png") && e.contains("8x8"), "{e}");
    let _ = tx.send(());
    task.await.unwrap().unwrap();
}

#[test]
fn a_folder_source_makes_its_folder_and_names_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let scans = dir.path().join("new/scans");
    let src = FolderSource::new(&scans, None, None).unwrap();
    assert!(scans.is_dir());
    let e = src.capture().unwrap_err().message();
    assert!(e.contains("no depth image (.png, .tif) or cloud (.pcd) yet"), "{e}");
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(8, 8).save(scans.join("a.png")).unwrap();
    let e = src.capture().unwrap_err().message();
    assert!(e.contains("camera.json"), "{e}");
    let file = dir.path().join("file");
    std::fs::write(&file, b"x").unwrap();
    assert!(FolderSource::new(&file.join("sub"), None, None).is_err());
}

#[test]
fn the_sample_cell_configuration_reads_and_runs() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/cell.toml");
    let mut config = binpick_cell::config::CellConfig::read(&path).unwrap();
    assert!(matches!(config.source, SourceConfig::Folder { .. }));
    assert_eq!(config.server.listen, "127.0.0.1:5150");
    // Its T_base_cam is the simulated robot's.
    let mesh = binpick_sim::shapes::gear(&Default::default()).unwrap();
    let world = sim_world(&mesh, 1, 0).unwrap();
    let want = sim_t_base_cam(&world);
    let got = config.t_base_cam().unwrap();
    assert!((want.translation.vector - got.translation.vector).norm() < 1e-12);
    assert!((want.rotation.inverse() * got.rotation).angle() < 1e-12);
    // Parts and sources of the wrong kind for each other are refused with the field named.
    let mut wrong = config.clone();
    wrong.parts[0].kind = binpick_cell::config::PartKind::Piston;
    assert!(wrong.check().unwrap_err().message().contains("parts[0]"));
    wrong.parts[0].mesh = None;
    wrong.parts[0].grasps = None;
    assert!(wrong.check().unwrap_err().message().contains("piston"));
    let mut wrong = config.clone();
    wrong.source = SourceConfig::SimBelt { pistons: 6, facing_forward: 3, seed: 0 };
    assert!(wrong.check().unwrap_err().message().contains("bin part"));
    wrong.source = SourceConfig::SimBelt { pistons: 6, facing_forward: 7, seed: 0 };
    assert!(wrong.check().unwrap_err().message().contains("facing_forward"));
    // Served from a temporary folder, it starts.
    let dir = tempfile::tempdir().unwrap();
    config.source = SourceConfig::Folder { dir: dir.path().join("scans"), camera: None, bin: None };
    config.server.journal = Some(dir.path().join("picks.jsonl"));
    let cell = Cell::new(&config, None).unwrap();
    assert_eq!(cell.parts()[0].name, "gear");
    assert_eq!(cell.grippers()[0].name, "parallel jaw");
}

#[test]
fn a_pcd_cloud_in_the_folder_is_the_scan_its_camera_saw() {
    // A simulated look saved as PCL would save it (unorganised, ascii and compressed): the
    // capture is the depth image the camera file's intrinsics see, pixel for pixel.
    let dir = tempfile::tempdir().unwrap();
    let scans = dir.path().join("scans");
    std::fs::create_dir_all(&scans).unwrap();
    let mesh = binpick_sim::shapes::gear(&Default::default()).unwrap();
    let mut world = sim_world(&mesh, 3, 5).unwrap();
    write_sim_calibration(&scans, &world, 1e-4).unwrap();
    let scene = world.capture().unwrap();
    let cloud = scene.frame.depth.to_cloud(&binpick_core::RayTable::new(&scene.camera)).unwrap();
    let loose = binpick_core::PointCloud::new(cloud.points().to_vec());
    let src = FolderSource::new(&scans, None, None).unwrap();
    for (name, enc) in
        [("a.pcd", binpick_io::pcd::PcdEncoding::Ascii), ("b.pcd", binpick_io::pcd::PcdEncoding::BinaryCompressed)]
    {
        binpick_io::pcd::write_pcd(&scans.join(name), &loose, enc).unwrap();
        let got = src.capture().unwrap();
        assert_eq!(got.name, name);
        assert_eq!(got.depth.valid_count(), scene.frame.depth.valid_count());
        let worst =
            got.depth.data().iter().zip(scene.frame.depth.data()).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-5, "{name}: {worst} m");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

#[test]
fn stage_sections_of_cell_toml_set_the_stages_options_and_are_checked() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/cell.toml");
    let sample = std::fs::read_to_string(&path).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let write = |extra: &str| {
        let p = dir.path().join("cell.toml");
        std::fs::write(&p, format!("{sample}\n{extra}\n")).unwrap();
        for f in ["gear.grasps.toml", "gripper.toml"] {
            std::fs::copy(path.with_file_name(f), dir.path().join(f)).unwrap();
        }
        binpick_cell::config::CellConfig::read(&p).map_err(|e| e.message())
    };
    // Absent sections keep the libraries' defaults.
    let plain = write("").unwrap();
    assert_eq!(plain.locate, binpick_locate::LocateOptions::default());
    assert_eq!(plain.detect, binpick_vision::DetectOptions::default());
    // Set fields change, the others keep their defaults, nested sections included.
    let c = write(
        "[locate]\nmode = \"tripole\"\nrounds = 3\n[locate.icp]\niterations = 9\n[grasp]\npixel = 0.001\n\
         [detect]\nmin_axis = 3.0\n[detect.edges]\nhigh_sigmas = 5.0\n[push]\nlift = 0.2\n",
    )
    .unwrap();
    assert_eq!(c.locate.mode, binpick_locate::SearchMode::Tripole);
    assert_eq!((c.locate.rounds, c.locate.icp.iterations), (3, 9));
    assert_eq!(c.locate.dipoles, binpick_locate::LocateOptions::default().dipoles);
    assert_eq!(c.grasp.pixel, 0.001);
    assert_eq!((c.detect.min_axis, c.detect.edges.high_sigmas), (3.0, 5.0));
    assert_eq!(c.detect.max_residual, binpick_vision::DetectOptions::default().max_residual);
    assert_eq!(c.push.lift, 0.2);
    // A typo, a value out of range, and the two fields the cell sets itself are refused by name.
    for (extra, names) in [
        ("[locate]\nround = 3\n", "round"),
        ("[locate]\nmin_quality = 1.5\n", "min_quality"),
        ("[locate]\nmax_parts = 3\n", "plan.max_parts"),
        ("[locate]\nseed = 3\n", "locate.seed"),
        ("[grasp]\npixel = 0.5\n", "pixel"),
        ("[detect]\nbeta = 2.0\n", "beta"),
        ("[push]\nlift = -1.0\n", "lift"),
    ] {
        let e = write(extra).unwrap_err();
        assert!(e.contains(names), "{extra}: {e}");
    }
}
