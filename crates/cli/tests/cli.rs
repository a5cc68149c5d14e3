//! The `binpick` binary as a user runs it: outputs, JSON shapes and exit codes.

use std::path::{Path, PathBuf};
use std::process::Command;

fn binpick() -> Command {
    Command::new(env!("CARGO_BIN_EXE_binpick"))
}

fn samples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples")
}

#[test]
fn version_and_help_exit_zero() {
    let out = binpick().arg("--version").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("binpick "));
    assert!(binpick().arg("--help").output().unwrap().status.success());
}

#[test]
fn info_on_the_shipped_samples() {
    let s = samples();
    let out = binpick()
        .args(["info", "--json"])
        .arg(s.join("scan/depth.png"))
        .arg(s.join("scan/cloud.ply"))
        .arg(s.join("part.stl"))
        .arg(s.join("scan/camera.json"))
        .arg(s.join("scan/truth.json"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let files = v["files"].as_array().unwrap();
    assert_eq!(files[0]["kind"], "depth");
    // The unit comes from the scene's camera.json (0.1 mm), so depths are in metres.
    assert_eq!(files[0]["depth_unit_m"], 0.0001);
    let range = files[0]["range_m"].as_array().unwrap();
    assert!(range[0].as_f64().unwrap() > 0.8 && range[1].as_f64().unwrap() < 1.2);
    assert_eq!(files[1]["kind"], "cloud");
    assert_eq!(files[1]["normals"], true);
    assert_eq!(files[2]["kind"], "mesh");
    assert_eq!(files[2]["faces"], 12);
    // The part is a 120 x 80 x 50 mm box: its diameter is the space diagonal.
    let diag = (0.12f64.powi(2) + 0.08f64.powi(2) + 0.05f64.powi(2)).sqrt();
    assert!((files[2]["diameter"].as_f64().unwrap() - diag).abs() < 1e-6);
    assert_eq!(files[3]["kind"], "camera");
    assert_eq!(files[4]["kind"], "poses");
}

#[test]
fn bad_input_exits_two_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let garbage = dir.path().join("broken.ply");
    std::fs::write(&garbage, b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n").unwrap();
    for args in [
        vec!["info".to_string(), "/nonexistent/scan.png".into()],
        vec!["info".into(), garbage.to_string_lossy().into()],
        vec![
            "info".into(),
            "--depth-unit".into(),
            "NaN".into(),
            samples().join("scan/depth.png").to_string_lossy().into(),
        ],
        vec![
            "info".into(),
            "--depth-unit".into(),
            "-1".into(),
            samples().join("scan/depth.png").to_string_lossy().into(),
        ],
        vec!["info".into()],
        vec!["no-such-command".into()],
    ] {
        let out = binpick().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{err}");
    }
    let out = binpick().arg("info").arg(&garbage).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("broken.ply"));
}

#[test]
fn sim_bin_writes_a_scene_folder_that_info_reads() {
    let dir = tempfile::tempdir().unwrap();
    let out = binpick()
        .args(["sim", "bin", "--part", "piston", "--count", "4", "--seed", "9", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["depth.png", "intensity.png", "image.png", "camera.json", "cloud.ply", "truth.json", "part.stl"] {
        assert!(dir.path().join(f).exists(), "{f} missing");
    }
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("truth.json")).unwrap()).unwrap();
    assert_eq!(truth["instances"].as_array().unwrap().len(), 4);
    let info = binpick().args(["info", "--json"]).arg(dir.path().join("depth.png")).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["files"][0]["depth_unit_m"], 0.0001);
    // Bad parameters exit 2 and write nothing.
    let empty = tempfile::tempdir().unwrap();
    for args in [
        vec!["--part", "piston", "--count", "0"],
        vec!["--part", "/no/such/part.stl"],
        vec!["--part", "piston", "--scenes", "0"],
    ] {
        let out = binpick().args(["sim", "bin"]).args(&args).arg("--out").arg(empty.path()).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
    }
    assert_eq!(std::fs::read_dir(empty.path()).unwrap().count(), 0);
}

#[test]
fn sim_conveyor_writes_images_with_ground_truth_ellipses() {
    let dir = tempfile::tempdir().unwrap();
    let out = binpick()
        .args(["sim", "conveyor", "--pistons", "4", "--facing-forward", "2", "--scenes", "2", "--seed", "5", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for s in ["scene-0000", "scene-0001"] {
        let t: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join(s).join("truth.json")).unwrap()).unwrap();
        let pistons = t["pistons"].as_array().unwrap();
        assert_eq!(pistons.len(), 4);
        let forward = pistons.iter().filter(|p| p["facing"] == "forward").count();
        assert_eq!(forward, 2);
        // Every circular edge is listed with its occluded fraction; those seen from above are
        // in plain view (but for a piston at the image's border): outer and cavity rims facing
        // up, the pin hole facing forwards.
        for p in pistons {
            let seen: &[&str] = if p["facing"] == "up" { &["outer_rim", "cavity_rim"] } else { &["pin_hole"] };
            for kind in seen {
                let e = p["ellipses"].as_array().unwrap().iter().find(|e| e["kind"] == *kind).unwrap();
                assert!(e["occluded_fraction"].as_f64().unwrap() < 0.2, "{e}");
            }
        }
    }
    let bad = binpick()
        .args(["sim", "conveyor", "--pistons", "2", "--facing-forward", "3", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

#[test]
fn sim_puzzle_writes_an_rgb_table() {
    let dir = tempfile::tempdir().unwrap();
    let out = binpick().args(["sim", "puzzle", "--pieces", "4", "--out"]).arg(dir.path()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let info = binpick().args(["info", "--json"]).arg(dir.path().join("image.png")).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["files"][0]["channels"], 3);
    let bad = binpick().args(["sim", "puzzle", "--pieces", "0", "--out"]).arg(dir.path()).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

#[test]
fn detect_finds_the_simulated_pistons() {
    let dir = tempfile::tempdir().unwrap();
    let out = binpick()
        .args(["sim", "conveyor", "--pistons", "6", "--facing-forward", "2", "--seed", "11", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let image = dir.path().join("image.png");
    let overlay = dir.path().join("overlay.png");
    let out = binpick()
        .args(["detect", "ellipses", "--json", "--timings", "--overlay"])
        .arg(&overlay)
        .arg(&image)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("total"));
    let list: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let list = list.as_array().unwrap();
    // Four standing pistons with two rims each and two pin holes, at least.
    assert!(list.len() >= 10, "{} ellipses", list.len());
    for e in list {
        for k in ["cx", "cy", "a", "b", "angle", "score"] {
            assert!(e[k].is_f64(), "{e}");
        }
    }
    assert_eq!(binpick_io::image::read_rgb8(&overlay).unwrap().width(), 1024);
    let out = binpick()
        .args(["detect", "pistons", "--json", "--camera"])
        .arg(dir.path().join("camera.json"))
        .arg("--piston")
        .arg(dir.path().join("piston.toml"))
        .arg(&image)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let pistons: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pistons = pistons.as_array().unwrap();
    assert_eq!(pistons.len(), 6, "{pistons:?}");
    assert_eq!(pistons.iter().filter(|p| p["facing"] == "up").count(), 4);
    assert!(pistons.iter().filter(|p| p["facing"] == "forward").all(|p| p["axis_angle"].is_f64()));
}

#[test]
fn no_grouping_leaves_a_rim_cut_in_four_unfound() {
    // A dark disc crossed by two bright bars 5 px wide through its centre: four arcs of under a
    // quarter of the rim each, whose ends the bars and the rounded corners keep 8-10 px apart;
    // grouping joins them, no single curve passes. At 25 px radius the gap is a quarter of an
    // arc's length. Nothing else is found: at 35 px an arc closed by the bars' edges made a
    // chance ellipse of 21 x 10 px on the rim's own pixels.
    let dir = tempfile::tempdir().unwrap();
    for radius in [25.0, 30.0, 35.0, 40.0] {
        let path = dir.path().join(format!("cross{radius}.png"));
        let image = image::GrayImage::from_fn(240, 200, |x, y| {
            let (dx, dy) = (x as f64 - 120.3, y as f64 - 100.6);
            let bar = dx.abs() < 2.5 || dy.abs() < 2.5;
            image::Luma([if dx.hypot(dy) <= radius && !bar { 40 } else { 210 }])
        });
        binpick_io::image::write_gray8(&path, &image).unwrap();
        let found = |extra: &[&str]| {
            let out = binpick().args(["detect", "ellipses", "--json"]).args(extra).arg(&path).output().unwrap();
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let list: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            let near = |e: &serde_json::Value| {
                let (cx, cy, a) = (e["cx"].as_f64().unwrap(), e["cy"].as_f64().unwrap(), e["a"].as_f64().unwrap());
                (cx - 120.3).hypot(cy - 100.6) < 1.0 && (a - radius).abs() < 1.5
            };
            let all = list.as_array().unwrap();
            (all.iter().filter(|e| near(e)).count(), all.len())
        };
        assert_eq!(found(&[]), (1, 1), "radius {radius}");
        assert_eq!(found(&["--no-grouping"]).0, 0, "radius {radius}");
    }
}

#[test]
fn detect_handles_odd_images_and_bad_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let tiny = dir.path().join("tiny.png");
    binpick_io::image::write_gray8(&tiny, &image::GrayImage::new(1, 1)).unwrap();
    let out = binpick().args(["detect", "ellipses", "--json"]).arg(&tiny).output().unwrap();
    assert!(out.status.success());
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap(), serde_json::json!([]));
    // 16-bit: scaled to 8 bits, a bright disc on a dark ground.
    let wide = dir.path().join("wide.png");
    let img = image::ImageBuffer::<image::Luma<u16>, _>::from_fn(200, 150, |x, y| {
        let d = ((x as f64 - 100.0).powi(2) + (y as f64 - 75.0).powi(2)).sqrt();
        image::Luma([if d < 40.0 { 50000u16 } else { 8000 }])
    });
    img.save(&wide).unwrap();
    let out = binpick().args(["detect", "ellipses", "--json"]).arg(&wide).output().unwrap();
    assert!(out.status.success());
    let list: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let first = &list.as_array().unwrap()[0];
    assert!((first["cx"].as_f64().unwrap() - 100.0).abs() < 1.0 && (first["a"].as_f64().unwrap() - 40.0).abs() < 1.5);
    // Missing and garbage files, an absurd option, a piston model without a camera: exit 2.
    let garbage = dir.path().join("garbage.png");
    std::fs::write(&garbage, b"not an image at all").unwrap();
    for args in [
        vec!["detect", "ellipses", "/no/such/image.png"],
        vec!["detect", "ellipses", garbage.to_str().unwrap()],
        vec!["detect", "ellipses", "--min-support", "2", tiny.to_str().unwrap()],
        vec!["detect", "ellipses", "--min-axis", "0", tiny.to_str().unwrap()],
        vec!["detect", "pistons", "--piston", "p.toml", tiny.to_str().unwrap()],
    ] {
        let out = binpick().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stderr).starts_with("binpick: error:"));
    }
    // An image beyond the detector's 100 Mpx: a clear error, not an out-of-memory abort.
    let huge = dir.path().join("huge.png");
    image::GrayImage::new(10_001, 10_000).save(&huge).unwrap();
    let out = binpick().args(["detect", "ellipses"]).arg(&huge).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("10001x10000"), "{}", String::from_utf8_lossy(&out.stderr));
    // No half-written overlay when the input is bad.
    let overlay = dir.path().join("never.png");
    let out = binpick().args(["detect", "ellipses", "--overlay"]).arg(&overlay).arg(&garbage).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(!overlay.exists());
}

#[test]
fn model_build_and_locate_on_a_simulated_bin() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("bin");
    let out = binpick()
        .args(["sim", "bin", "--part", "gear", "--count", "6", "--seed", "4", "--out"])
        .arg(&scene)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = binpick().args(["model", "build"]).arg(scene.join("part.stl")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(scene.join("part.bpm").is_file());
    let overlay = dir.path().join("overlay.png");
    let out = binpick()
        .args(["locate", "--json", "--model"])
        .arg(scene.join("part.bpm"))
        .arg("--scan")
        .arg(scene.join("depth.png"))
        .arg("--camera")
        .arg(scene.join("camera.json"))
        .arg("--bin")
        .arg(scene.join("bin.toml"))
        .arg("--overlay")
        .arg(&overlay)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let poses = v["poses"].as_array().unwrap();
    let truth: serde_json::Value = serde_json::from_slice(&std::fs::read(scene.join("truth.json")).unwrap()).unwrap();
    let visible = truth["instances"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|i| i["visible_fraction"].as_f64().unwrap() >= 0.5)
        .count();
    assert!(
        poses.len() >= visible.saturating_sub(1) && poses.len() <= 6,
        "{} poses, {visible} visible parts",
        poses.len()
    );
    // Every returned pose lies within 2 mm of a true part's origin.
    for p in poses {
        let m = p["pose"].as_array().unwrap();
        let t: Vec<f64> = (0..3).map(|r| m[r][3].as_f64().unwrap()).collect();
        let near = truth["instances"].as_array().unwrap().iter().any(|i| {
            let q = i["pose"].as_array().unwrap();
            (0..3).map(|r| (q[r][3].as_f64().unwrap() - t[r]).powi(2)).sum::<f64>().sqrt() < 0.002
        });
        assert!(near, "pose at {t:?} matches no part");
        assert!(p["score"].as_f64().unwrap() > 0.0 && p["inliers"].as_u64().unwrap() > 0);
    }
    assert!(image::open(&overlay).is_ok());
    // The cloud of the same scene, with the mesh given directly.
    let out = binpick()
        .args(["locate", "--model"])
        .arg(scene.join("part.stl"))
        .arg("--scan")
        .arg(scene.join("cloud.ply"))
        .arg("--bin")
        .arg(scene.join("bin.toml"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains(" parts"));
}

#[test]
fn locate_rejects_bad_models_scans_and_bins_with_exit_two() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = samples();
    std::fs::write(d.join("fake.bpm"), b"not a model").unwrap();
    std::fs::write(
        d.join("bin.toml"),
        "length = -1\nwidth = 0.4\nheight = 0.2\nt_cam_bin = [[1,0,0,0],[0,1,0,0],[0,0,1,1],[0,0,0,1]]\n",
    )
    .unwrap();
    // A stale cache: built from the sample box, sitting beside another mesh of the same name.
    let out =
        binpick().args(["model", "build"]).arg(s.join("part.stl")).arg("-o").arg(d.join("part.bpm")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::write(
        d.join("part.stl"),
        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n",
    )
    .unwrap();
    let depth = s.join("scan/depth.png");
    let camera = s.join("scan/camera.json");
    // `locate --model M --scan S [--camera C] EXTRA...`
    let call = |model: &Path, scan: &Path, camera: Option<&Path>, extra: &[&str]| {
        let mut v: Vec<std::ffi::OsString> = vec!["--model".into(), model.into(), "--scan".into(), scan.into()];
        if let Some(c) = camera {
            v.extend(["--camera".into(), c.into()]);
        }
        v.extend(extra.iter().map(|e| e.into()));
        v
    };
    let stl = s.join("part.stl");
    let cam = Some(camera.as_path());
    let bin = d.join("bin.toml");
    let cases: Vec<(Vec<std::ffi::OsString>, &str)> = vec![
        (call(&d.join("fake.bpm"), &depth, cam, &[]), "not a binpick model"),
        (call(&d.join("part.bpm"), &depth, cam, &[]), "stale"),
        (call(&stl, &depth, None, &[]), "needs --camera"),
        (call(&stl, Path::new("/nonexistent.png"), cam, &[]), "nonexistent"),
        (call(&stl, &depth, cam, &["--bin", bin.to_str().unwrap()]), "length"),
        (call(&stl, &depth, cam, &["--max", "0"]), "max_parts"),
        (call(&stl, &depth, cam, &["--mode", "edges"]), "invalid value"),
        (call(&stl, &depth, cam, &["--mesh-unit", "1000"]), "across"),
    ];
    for (args, needle) in cases {
        let out = binpick().arg("locate").args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    // A degenerate (zero-area) mesh is a clear error too, and nothing is written.
    std::fs::write(
        d.join("flat.stl"),
        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0.2 0 0\nendloop\nendfacet\nendsolid t\n",
    )
    .unwrap();
    let out =
        binpick().args(["model", "build"]).arg(d.join("flat.stl")).arg("-o").arg(d.join("flat.bpm")).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!d.join("flat.bpm").exists());
}

/// `locate --json` found one part, the sample box: its centre within `tol` of truth.json's
/// (20, 8.55, 926.5) mm.
fn assert_one_sample_box(out: std::process::Output, scan: &str, tol: f64) {
    assert!(out.status.success(), "{scan}: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let poses = v["poses"].as_array().unwrap();
    assert_eq!(poses.len(), 1, "{scan}");
    let m = poses[0]["pose"].as_array().unwrap();
    let t: Vec<f64> = (0..3).map(|r| m[r][3].as_f64().unwrap()).collect();
    let e = ((t[0] - 0.02).powi(2) + (t[1] - 0.00855).powi(2) + (t[2] - 0.92651).powi(2)).sqrt();
    assert!(e < tol, "{scan}: {t:?}: {e} m off");
}

#[test]
fn locate_finds_the_sample_box_on_its_floor() {
    // The README's command as written: the floor is found and set aside without a flag; the
    // cloud (every 4th pixel) gives the same box.
    let s = samples();
    for (scan, camera, tol) in [("scan/depth.png", true, 0.002), ("scan/cloud.ply", false, 0.006)] {
        let mut cmd = binpick();
        cmd.args(["locate", "--json", "--model"]).arg(s.join("part.stl")).arg("--scan").arg(s.join(scan));
        if camera {
            cmd.arg("--camera").arg(s.join("scan/camera.json"));
        }
        assert_one_sample_box(cmd.output().unwrap(), scan, tol);
    }
    // --keep-plane is accepted (and conflicts with --remove-plane).
    let out = binpick()
        .args(["locate", "--keep-plane", "--remove-plane", "--model"])
        .arg(s.join("part.stl"))
        .arg("--scan")
        .arg(s.join("scan/cloud.ply"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn pcd_clouds_and_float_depth_locate_the_sample_box() {
    // The sample scan as PCL would save it: organised (its sensor's grid, NaN holes), and as
    // an unorganised cloud; and the depth as a float TIFF in metres.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = samples();
    let cam = binpick_io::json::read_camera(&s.join("scan/camera.json")).unwrap();
    let depth = binpick_io::depth::read_depth(&s.join("scan/depth.png"), cam.depth_unit_m.unwrap()).unwrap();
    let cloud = depth.to_cloud(&binpick_core::RayTable::new(&cam.intrinsics)).unwrap();
    use binpick_io::pcd::{write_pcd, PcdEncoding};
    write_pcd(&d.join("organised.pcd"), &cloud, PcdEncoding::BinaryCompressed).unwrap();
    write_pcd(&d.join("loose.pcd"), &binpick_core::PointCloud::new(cloud.points().to_vec()), PcdEncoding::Binary)
        .unwrap();
    binpick_io::depth::write_depth_f32(&d.join("depth.tif"), &depth).unwrap();
    let out =
        binpick().args(["info", "--json"]).arg(d.join("organised.pcd")).arg(d.join("depth.tif")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["files"][0]["format"], "PCD");
    assert_eq!(v["files"][0]["organised"], serde_json::json!([cam.intrinsics.width, cam.intrinsics.height]));
    assert_eq!(v["files"][1]["sample"], "float32");
    for (scan, tol) in [("organised.pcd", 0.002), ("loose.pcd", 0.006), ("depth.tif", 0.002)] {
        let mut cmd = binpick();
        cmd.args(["locate", "--json", "--model"]).arg(s.join("part.stl")).arg("--scan").arg(d.join(scan));
        if scan.ends_with(".tif") {
            cmd.arg("--camera").arg(s.join("scan/camera.json"));
        }
        assert_one_sample_box(cmd.output().unwrap(), scan, tol);
    }
}

#[test]
fn a_foreign_ply_with_unshared_vertices_is_piled_and_located() {
    // A corpus nut (millimetres) written as PLY with three vertices per face, as many
    // exporters do: modelled, piled from the command line and located.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let stl = samples().join("corpus/hex_nut_m16.stl");
    let mesh = binpick_io::mesh::read_mesh(&stl).unwrap();
    let vertices = (0..mesh.faces().len()).flat_map(|f| mesh.triangle(f)).collect();
    let faces = (0..mesh.faces().len() as u32).map(|f| [3 * f, 3 * f + 1, 3 * f + 2]).collect();
    let loose = binpick_core::Mesh::new(vertices, faces).unwrap();
    let ply = d.join("nut.ply");
    binpick_io::ply::write_ply_mesh(&ply, &loose, binpick_io::ply::PlyEncoding::BinaryLittleEndian).unwrap();
    let out = binpick()
        .args(["model", "build"])
        .arg(&ply)
        .args(["--mesh-unit", "0.001", "-o"])
        .arg(d.join("nut.bpm"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Without the unit, the hint.
    let out = binpick().args(["model", "build"]).arg(&ply).arg("-o").arg(d.join("x.bpm")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--mesh-unit 0.001"));
    assert!(!d.join("x.bpm").exists());
    let scene = d.join("scene");
    let out = binpick()
        .args(["sim", "bin", "--part"])
        .arg(&ply)
        .args(["--mesh-unit", "0.001", "--count", "8", "--pile", "--bin-size", "0.3,0.2,0.1", "--camera-height", "0.7"])
        .arg("--out")
        .arg(&scene)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = binpick()
        .args(["locate", "--json", "--mesh-unit", "0.001", "--model"])
        .arg(&ply)
        .arg("--scan")
        .arg(scene.join("depth.png"))
        .arg("--camera")
        .arg(scene.join("camera.json"))
        .arg("--bin")
        .arg(scene.join("bin.toml"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let poses = v["poses"].as_array().unwrap();
    assert!(!poses.is_empty());
    // The top pose puts the nut's centre on a true nut's (to 3 mm; a nut turned over is the
    // same nut, its frame's origin on the other face).
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(scene.join("truth.json")).unwrap()).unwrap();
    let c = mesh.bounds().unwrap().center() * 0.001;
    let t = |m: &serde_json::Value| -> Vec<f64> {
        (0..3)
            .map(|r| (0..3).map(|k| m[r][k].as_f64().unwrap() * c[k]).sum::<f64>() + m[r][3].as_f64().unwrap())
            .collect()
    };
    let top = t(&poses[0]["pose"]);
    let best = truth["instances"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            let q = t(&i["pose"]);
            ((top[0] - q[0]).powi(2) + (top[1] - q[1]).powi(2) + (top[2] - q[2]).powi(2)).sqrt()
        })
        .fold(f64::INFINITY, f64::min);
    assert!(best < 0.003, "top pose {best} m from the nearest nut");
    // Bad pile arguments are refused clearly.
    for (args, needle) in [
        (vec!["--bin-size", "0.3,0.2"], "three sizes"),
        (vec!["--bin-size", "0.3,-1,0.1"], "(0, 10]"),
        (vec!["--bin-size", "0.02,0.02,0.1"], "does not fit"),
        (vec!["--camera-height", "0.05"], "above the bin"),
    ] {
        let out = binpick()
            .args(["sim", "bin", "--part"])
            .arg(&ply)
            .args(["--mesh-unit", "0.001"])
            .args(&args)
            .arg("--out")
            .arg(d.join("bad"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(needle),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn grasp_plans_collision_free_grasps_for_located_gears() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("bin");
    let s = samples();
    let out = binpick()
        .args(["sim", "bin", "--part", "gear", "--count", "5", "--seed", "8", "--out"])
        .arg(&scene)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let located = binpick()
        .args(["locate", "--json", "--model"])
        .arg(scene.join("part.stl"))
        .arg("--scan")
        .arg(scene.join("depth.png"))
        .arg("--camera")
        .arg(scene.join("camera.json"))
        .arg("--bin")
        .arg(scene.join("bin.toml"))
        .output()
        .unwrap();
    assert!(located.status.success(), "{}", String::from_utf8_lossy(&located.stderr));
    std::fs::write(dir.path().join("poses.json"), &located.stdout).unwrap();
    let grasp_with = |gripper: &Path, grasps: &Path, part: Option<&Path>| {
        let mut cmd = binpick();
        cmd.args(["grasp", "--json"]);
        if let Some(p) = part {
            cmd.arg("--part").arg(p);
        }
        cmd.arg("--scan")
            .arg(scene.join("depth.png"))
            .arg("--camera")
            .arg(scene.join("camera.json"))
            .arg("--bin")
            .arg(scene.join("bin.toml"))
            .arg("--poses")
            .arg(dir.path().join("poses.json"))
            .arg("--gripper")
            .arg(gripper)
            .arg("--grasps")
            .arg(grasps)
            .arg("--overlay")
            .arg(dir.path().join("grasps.png"))
            .output()
            .unwrap()
    };
    let grasp = |gripper: &Path, grasps: &Path| grasp_with(gripper, grasps, None);
    let out = grasp(&s.join("gripper.toml"), &s.join("gear.grasps.toml"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let grasps = v["grasps"].as_array().unwrap();
    let parts =
        serde_json::from_slice::<serde_json::Value>(&located.stdout).unwrap()["poses"].as_array().unwrap().len();
    // Every part gets every KGF evaluated; the best come first and are feasible.
    assert_eq!(grasps.len(), parts * 3);
    assert_eq!(grasps[0]["feasible"], true);
    assert!(grasps[0]["penalty"].as_f64().unwrap() <= 1e-9);
    let feasible_parts: std::collections::BTreeSet<u64> =
        grasps.iter().filter(|g| g["feasible"] == true).map(|g| g["part"].as_u64().unwrap()).collect();
    assert!(feasible_parts.len() * 10 >= parts * 6, "{} of {parts} parts graspable", feasible_parts.len());
    // With the part's mesh, space the located gears fill is known: as many parts or more.
    let out = grasp_with(&s.join("gripper.toml"), &s.join("gear.grasps.toml"), Some(&scene.join("part.stl")));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let known: std::collections::BTreeSet<u64> = v["grasps"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|g| g["feasible"] == true)
        .map(|g| g["part"].as_u64().unwrap())
        .collect();
    assert!(known.len() >= feasible_parts.len(), "{} vs {}", known.len(), feasible_parts.len());
    assert!(image::open(dir.path().join("grasps.png")).is_ok());
    // The same scan as an organised PCD, without a camera file: the same grasps.
    let cam = binpick_io::json::read_camera(&scene.join("camera.json")).unwrap();
    let depth = binpick_io::depth::read_depth(&scene.join("depth.png"), cam.depth_unit_m.unwrap()).unwrap();
    let cloud = depth.to_cloud(&binpick_core::RayTable::new(&cam.intrinsics)).unwrap();
    binpick_io::pcd::write_pcd(&dir.path().join("scan.pcd"), &cloud, binpick_io::pcd::PcdEncoding::Binary).unwrap();
    let out = binpick()
        .args(["grasp", "--json", "--scan"])
        .arg(dir.path().join("scan.pcd"))
        .arg("--bin")
        .arg(scene.join("bin.toml"))
        .arg("--poses")
        .arg(dir.path().join("poses.json"))
        .arg("--gripper")
        .arg(s.join("gripper.toml"))
        .arg("--grasps")
        .arg(s.join("gear.grasps.toml"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let from_pcd: std::collections::BTreeSet<u64> = v["grasps"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|g| g["feasible"] == true)
        .map(|g| g["part"].as_u64().unwrap())
        .collect();
    assert_eq!(from_pcd, feasible_parts);
    // The sample cup on the gears, with frames proposed for it: gears lying flat seal. Told
    // that the part weighs 2 kg, the cup takes none, and each grasp says the load it would
    // have to hold.
    let cup_frames = dir.path().join("gear.suction.grasps.toml");
    let out = binpick()
        .args(["grasp-frames", "--part"])
        .arg(scene.join("part.stl"))
        .arg("--gripper")
        .arg(s.join("suction.toml"))
        .arg("-o")
        .arg(&cup_frames)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let heavy = dir.path().join("heavy.grasps.toml");
    std::fs::write(&heavy, format!("[part]\nmass = 2.0\n{}", std::fs::read_to_string(&cup_frames).unwrap())).unwrap();
    for (frames, weighed) in [(&cup_frames, false), (&heavy, true)] {
        let out = grasp_with(&s.join("suction.toml"), frames, Some(&scene.join("part.stl")));
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let grasps = v["grasps"].as_array().unwrap();
        let feasible = grasps.iter().filter(|g| g["feasible"] == true).count();
        assert!(grasps.iter().all(|g| g["seal"].is_array()));
        if weighed {
            assert_eq!(feasible, 0);
            assert!(grasps.iter().all(|g| g["load"].as_f64().unwrap() > 1.5 * 2.0 * 9.81 - 1e-9));
        } else {
            assert!(feasible >= 6, "{feasible} feasible cup grasps (12 measured)");
            assert!(grasps.iter().all(|g| g.get("load").is_none()));
        }
    }
    // Bad gripper and grasp files: exit 2, naming the entry.
    std::fs::write(dir.path().join("bad_gripper.toml"), "opening = [0.0, 0.08]\n[[parts]]\nshape = \"sphere\"\n")
        .unwrap();
    let out = grasp(&dir.path().join("bad_gripper.toml"), &s.join("gear.grasps.toml"));
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("parts[0].shape"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::write(dir.path().join("bad.grasps.toml"), "[[grasps]]\nposition = [0, 0, 0]\nopening = 0.5\n").unwrap();
    let out = grasp(&s.join("gripper.toml"), &dir.path().join("bad.grasps.toml"));
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("grasps[0].opening"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn robot_fk_and_ik_round_trip_and_reject_bad_input() {
    let out = binpick()
        .args(["robot", "fk", "--robot", "puma560", "--json", "--q", "0.1,0.6,-1.2,0.3,0.4,-0.2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let flat: Vec<String> = v["pose"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.to_string()))
        .collect();
    assert_eq!(flat.len(), 16);
    let out =
        binpick().args(["robot", "ik", "--robot", "puma560", "--json", "--pose", &flat.join(",")]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(s["position_error"].as_f64().unwrap() < 1e-9);
    // The solution reproduces the pose (it may be another arm configuration than the start).
    let q: Vec<String> = s["q"].as_array().unwrap().iter().map(|x| x.to_string()).collect();
    let back = binpick().args(["robot", "fk", "--robot", "puma560", "--json", "--q", &q.join(",")]).output().unwrap();
    let b: serde_json::Value = serde_json::from_slice(&back.stdout).unwrap();
    for r in 0..4 {
        for k in 0..4 {
            assert!((b["pose"][r][k].as_f64().unwrap() - v["pose"][r][k].as_f64().unwrap()).abs() < 1e-9);
        }
    }
    for args in [
        vec!["robot", "fk", "--robot", "puma560", "--q", "0,0,0"],
        vec!["robot", "fk", "--robot", "puma560", "--q", "0,0,0,0,0,x"],
        vec!["robot", "fk", "--robot", "/nonexistent.urdf", "--q", "0"],
        vec!["robot", "ik", "--robot", "puma560", "--pose", "1,0,0"],
        vec!["robot", "ik", "--robot", "puma560", "--pose", "2,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1"],
    ] {
        let out = binpick().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
    // Out of reach: a failure (exit 1), not bad input.
    let out = binpick()
        .args(["robot", "ik", "--robot", "puma560", "--pose", "1,0,0,3,0,1,0,0,0,0,1,0,0,0,0,1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no inverse-kinematics solution"));
}

#[test]
fn match_pieces_pairs_slots_with_pieces() {
    let dir = tempfile::tempdir().unwrap();
    let out =
        binpick().args(["sim", "puzzle", "--pieces", "6", "--seed", "3", "--out"]).arg(dir.path()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = binpick()
        .args(["match", "pieces", "--json", "--overlay"])
        .arg(dir.path().join("overlay.png"))
        .arg(dir.path().join("image.png"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["pieces"], 6);
    assert_eq!(v["slots"], 6);
    let m = v["matches"].as_array().unwrap();
    assert_eq!(m.len(), 6);
    assert!(m.iter().all(|x| x["piece"].is_u64()));
    assert!(image::open(dir.path().join("overlay.png")).is_ok());
    let out =
        binpick().args(["match", "pieces", "--piece-box", "1,2,3"]).arg(dir.path().join("image.png")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn sim_servo_grasps_the_part() {
    let out = binpick().args(["sim", "servo", "--trials", "2", "--seed", "5", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["succeeded"], 2);
    for t in v["trials"].as_array().unwrap() {
        assert!(t["position_error"].as_f64().unwrap() < 0.002);
        assert!(t["tilt_error"].as_f64().unwrap() < 0.5f64.to_radians());
        assert!(t["held"] == true && t["failed_at"].is_null() && t["contact_force"].as_f64().unwrap() > 5.0, "{t}");
        let modes: Vec<&str> = t["trace"].as_array().unwrap().iter().map(|s| s["to"].as_str().unwrap()).collect();
        assert_eq!(modes.last(), Some(&"done"));
        assert!(modes.contains(&"pregrasp") && modes.contains(&"descend"));
    }
    for bad in [["--trials", "0"], ["--frame-rate", "0"], ["--blur", "nan"]] {
        let out = binpick().args(["sim", "servo"]).args(bad).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{bad:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(bad[0]), "{bad:?}");
    }
}

#[test]
fn piston_plan_places_every_piston_and_plans_pushes_towards_the_crown() {
    let dir = tempfile::tempdir().unwrap();
    let out = binpick()
        .args(["sim", "conveyor", "--pistons", "6", "--facing-forward", "3", "--seed", "21", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("truth.json")).unwrap()).unwrap();
    let overlay = dir.path().join("plan.png");
    let out = binpick()
        .args(["piston", "plan", "--json", "--camera"])
        .arg(dir.path().join("camera.json"))
        .arg("--piston")
        .arg(samples().join("piston.toml"))
        .arg("--overlay")
        .arg(&overlay)
        .arg(dir.path().join("image.png"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let plans = v["pistons"].as_array().unwrap();
    assert_eq!(plans.len(), 6, "{plans:?}");
    for t in truth["pistons"].as_array().unwrap() {
        let (tx, ty) = (t["belt_position"][0].as_f64().unwrap(), t["belt_position"][1].as_f64().unwrap());
        let p = plans
            .iter()
            .find(|p| (p["position"][0].as_f64().unwrap() - tx).hypot(p["position"][1].as_f64().unwrap() - ty) < 0.005)
            .unwrap_or_else(|| panic!("no plan within 5 mm of the piston at ({tx}, {ty}): {plans:?}"));
        if t["facing"] == "up" {
            assert_eq!(p["action"], "stretch_grasp", "{p}");
        } else {
            assert_eq!(p["action"], "push_then_stretch_grasp", "{p}");
            // The push runs along the axis towards the crown, with a force in its window.
            let a = t["axis_angle"].as_f64().unwrap();
            let d = &p["push"]["direction"];
            assert!(d[0].as_f64().unwrap() * a.cos() + d[1].as_f64().unwrap() * a.sin() > 0.99, "{p}");
            let f = p["push"]["force"].as_f64().unwrap();
            let w = &p["push"]["window"];
            assert!(f > w["lower"].as_f64().unwrap() && f < w["upper"].as_f64().unwrap());
        }
    }
    assert!(v["plan_ms"].as_f64().unwrap() < 10.0);
    assert_eq!(binpick_io::image::read_rgb8(&overlay).unwrap().width(), 1024);
    // Bad input: a missing image, a piston file with a bad value, an absurd belt distance.
    let run = |args: &[&str]| binpick().args(args).output().unwrap();
    let cam = dir.path().join("camera.json");
    let cam = cam.to_str().unwrap();
    let out = run(&["piston", "plan", "--camera", cam, "/nonexistent.png"]);
    assert_eq!(out.status.code(), Some(2));
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "radius = 0.042\nheight = 0.07\ncrown_height = 0.012\ncrown_step = 0.0015\ncavity_radius = 0.05\ncavity_depth = 0.055\npin_hole_radius = 0.011\npin_hole_height = 0.042\n").unwrap();
    let img = dir.path().join("image.png");
    let out = run(&["piston", "plan", "--camera", cam, "--piston", bad.to_str().unwrap(), img.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cavity_radius"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = run(&["piston", "plan", "--camera", cam, "--belt-distance", "-1", img.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn sim_piston_cycle_picks_the_pistons_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let out = binpick()
        .args(["sim", "piston-cycle", "--scenes", "2", "--seed", "1000", "--json", "--report"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["pistons"], 12);
    assert!(v["picked"].as_u64().unwrap() >= 11, "{v}");
    assert!(v["pushes_upright"].as_u64().unwrap() >= 5, "{v}");
    // Every pick is a stretch grasp played in rapier, and the report says how the others failed.
    assert_eq!(v["grasps_held"], v["picked"], "{v}");
    let failed: u64 =
        ["approach", "closing", "lift", "hold"].iter().map(|k| v["grasp_failures"][k].as_u64().unwrap()).sum();
    assert_eq!(failed + v["picked"].as_u64().unwrap(), v["grasps"].as_u64().unwrap(), "{v}");
    for f in ["report.json", "summary.txt", "scene-1000.png"] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
    let out = binpick().args(["sim", "piston-cycle", "--pistons", "3", "--facing-forward", "4"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn demo_picks_a_part_given_as_files() {
    // The gear as a mesh file in millimetres with its key grasp frames: the same demo.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let gear = binpick_sim::shapes::gear(&Default::default()).unwrap();
    let mm =
        binpick_core::Mesh::new(gear.vertices().iter().map(|p| p * 1000.0).collect(), gear.faces().to_vec()).unwrap();
    binpick_io::stl::write_stl(&d.join("gear_mm.stl"), &mm, binpick_io::stl::StlEncoding::Binary).unwrap();
    let grasps = samples().join("gear.grasps.toml");
    let out = binpick()
        .args([
            "demo",
            "--belts",
            "0",
            "--count",
            "3",
            "--seed",
            "2",
            "--overlays",
            "0",
            "--mesh-unit",
            "0.001",
            "--part",
        ])
        .arg(d.join("gear_mm.stl"))
        .arg("--grasps")
        .arg(&grasps)
        .arg("--out")
        .arg(d.join("report"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("report/report.json")).unwrap()).unwrap();
    let picked = report["runs"][0]["attempts"].as_array().unwrap().iter().filter(|a| a["success"] == true).count();
    assert!(picked >= 2, "{report}");
    let cell = std::fs::read_to_string(d.join("report/cell/cell.toml")).unwrap();
    assert!(cell.contains("gear_mm.stl") && cell.contains("mesh_unit = 0.001"), "{cell}");
    // Without its unit the part is refused before the cell starts; --part needs --grasps.
    for extra in [vec!["--grasps", grasps.to_str().unwrap()], vec![]] {
        let out = binpick()
            .args(["demo", "--belts", "0", "--part"])
            .arg(d.join("gear_mm.stl"))
            .args(&extra)
            .arg("--out")
            .arg(d.join("bad"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        assert!(!d.join("bad").exists(), "{extra:?}: nothing is written for a refused part");
    }
}

#[test]
fn demo_picks_a_small_bin_through_the_cell_and_writes_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("report");
    let out = binpick()
        .args(["demo", "--count", "3", "--seed", "2", "--overlays", "2", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("picks:") && text.contains("protocol round trips"), "{text}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("report.json")).unwrap()).unwrap();
    let run = &report["runs"][0];
    assert_eq!(run["parts_at_start"], 3);
    let picked = run["attempts"].as_array().unwrap().iter().filter(|a| a["success"] == true).count();
    assert!(picked >= 2, "{run}");
    assert_eq!(run["parts_left"].as_u64().unwrap() as usize, 3 - picked);
    assert!(out_dir.join("summary.txt").is_file());
    // And a belt of pistons through the piston cell.
    let belt = &report["belt_runs"][0];
    assert_eq!(belt["pistons_at_start"], 6);
    assert!(belt["pistons_left"].as_u64().unwrap() <= 1, "{belt}");
    assert!(text.contains("piston cell:"), "{text}");
    // At most two overlays per cell (a belt picked in one round has one capture).
    let names: Vec<String> = std::fs::read_dir(out_dir.join("overlays"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.iter().filter(|n| n.starts_with("bin")).count(), 2, "{names:?}");
    assert!((1..=2).contains(&names.iter().filter(|n| n.starts_with("belt")).count()), "{names:?}");
    // The configurations it ran are there to serve again.
    assert!(out_dir.join("cell/cell.toml").is_file());
    assert!(out_dir.join("piston-cell/cell.toml").is_file());
}

#[test]
fn cell_commands_refuse_bad_input_with_exit_two() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("cell.toml");
    std::fs::write(&bad, "[source]\nkind = \"camera\"\n").unwrap();
    let wrong = dir.path().join("wrong.toml");
    let sample = std::fs::read_to_string(samples().join("cell.toml")).unwrap();
    std::fs::write(&wrong, sample.replace("request_timeout_s = 10.0", "request_timeout_s = -1.0")).unwrap();
    for args in [
        vec!["demo".to_string(), "--count".into(), "0".into()],
        vec!["demo".into(), "--bins".into(), "1000".into()],
        vec!["demo".into(), "--bins".into(), "0".into(), "--belts".into(), "0".into()],
        vec!["demo".into(), "--pistons".into(), "4".into(), "--facing-forward".into(), "5".into()],
        vec!["serve".into(), "--config".into(), "/nonexistent/cell.toml".into()],
        vec!["serve".into(), "--config".into(), bad.to_string_lossy().into()],
        vec!["serve".into(), "--config".into(), wrong.to_string_lossy().into()],
        vec!["robot-sim".into(), "--connect".into(), "127.0.0.1:1".into(), "--scans".into(), "/nonexistent".into()],
        vec!["demo".into(), "--rerun".into(), "/nonexistent/demo.rrd".into()],
        vec!["demo".into(), "--rerun".into(), dir.path().join("demo.txt").to_string_lossy().into()],
        vec!["demo".into(), "--rerun".into(), dir.path().to_string_lossy().into()],
        vec![
            "serve".into(),
            "--config".into(),
            samples().join("cell.toml").to_string_lossy().into(),
            "--rerun".into(),
            "/nonexistent/serve.rrd".into(),
        ],
    ] {
        let out = binpick().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(!out.stderr.is_empty());
    }
    let out = binpick().args(["demo", "--rerun", "/nonexistent/demo.rrd"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent"), "the folder is named");
    // Without the rerun feature a recording is refused with how to get one, before anything
    // is written.
    if !cfg!(feature = "rerun") {
        let report = dir.path().join("report");
        let out = binpick()
            .args(["demo", "--rerun"])
            .arg(dir.path().join("demo.rrd"))
            .arg("--out")
            .arg(&report)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&out.stderr).contains("--features rerun"), "{out:?}");
        assert!(!report.exists() && !dir.path().join("demo.rrd").exists());
    }
    let out = binpick().args(["serve", "--config"]).arg(&wrong).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("request_timeout_s"));
}

#[test]
fn grasp_frames_are_proposed_for_a_part_and_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let s = samples();
    let out_file = dir.path().join("nut.grasps.toml");
    let out = binpick()
        .args(["grasp-frames", "--part"])
        .arg(s.join("corpus/hex_nut_m16.stl"))
        .args(["--mesh-unit", "0.001", "--gripper"])
        .arg(s.join("gripper.toml"))
        .arg("-o")
        .arg(&out_file)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&out_file).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    let grasps = v["grasps"].as_array().unwrap();
    // A nut (24 mm across the flats, 13 mm thick) is turn-symmetric about its axis: its first
    // frames approach along the axis, turning about it, the jaws opening 5 mm wider than it.
    assert!(grasps.len() >= 2, "{}", grasps.len());
    let first = &grasps[0];
    assert_eq!(first["dofs"][0]["kind"].as_str(), Some("rotation"));
    let opening = first["opening"].as_float().unwrap();
    assert!(opening > 0.030 && opening < 0.040, "{opening}");
    assert!(v.get("part").is_none());
    // With the part's density the file gives its mass: a steel M16 nut weighs about 30 g,
    // its centre of mass at the nut's centre. An absurd density is refused.
    let out = binpick()
        .args(["grasp-frames", "--part"])
        .arg(s.join("corpus/hex_nut_m16.stl"))
        .args(["--mesh-unit", "0.001", "--density", "7850", "--gripper"])
        .arg(s.join("suction.toml"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: toml::Value = toml::from_str(&String::from_utf8_lossy(&out.stdout)).unwrap();
    let mass = v["part"]["mass"].as_float().unwrap();
    assert!((0.02..0.04).contains(&mass), "{mass}");
    let out = binpick()
        .args(["grasp-frames", "--part"])
        .arg(s.join("corpus/hex_nut_m16.stl"))
        .args(["--mesh-unit", "0.001", "--density=-3", "--gripper"])
        .arg(s.join("suction.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--density"), "{out:?}");
    // The jaws gripping from inside: the slip-on flange's 34.5 mm bore takes them, from
    // either side; the nut's 16 mm bore does not (exit 2, saying how wide it is).
    let inside = |part: &str, gripper: &str| {
        binpick()
            .args(["grasp-frames", "--part"])
            .arg(s.join(part))
            .args(["--mesh-unit", "0.001", "--gripper"])
            .arg(s.join(gripper))
            .output()
            .unwrap()
    };
    let out = inside("corpus/slip_on_flange_1in.stl", "gripper_internal.toml");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: toml::Value = toml::from_str(&String::from_utf8_lossy(&out.stdout)).unwrap();
    let grasps = v["grasps"].as_array().unwrap();
    assert_eq!(grasps.len(), 2);
    assert!(grasps[0]["name"].as_str().is_some_and(|n| n.contains("34.5 mm bore")), "{grasps:?}");
    let out = inside("corpus/hex_nut_m16.stl", "gripper_internal.toml");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("16.0 mm across"), "{out:?}");
    // Two 4 mm pins (they need 13.9 mm) go into the nut's bore.
    let out = inside("corpus/hex_nut_m16.stl", "pins_internal.toml");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: toml::Value = toml::from_str(&String::from_utf8_lossy(&out.stdout)).unwrap();
    let grasps = v["grasps"].as_array().unwrap();
    assert!(grasps.len() == 2 && grasps[0]["name"].as_str().is_some_and(|n| n.contains("16.0 mm bore")), "{grasps:?}");
    assert_eq!(grasps[0]["opening"].as_float(), Some(0.004));
    // A millimetre mesh without its unit, and a missing file: exit 2 naming the problem.
    for (part, needle) in [("corpus/hex_nut_m16.stl", "--mesh-unit"), ("no-such.stl", "no-such.stl")] {
        let out = binpick()
            .args(["grasp-frames", "--part"])
            .arg(s.join(part))
            .arg("--gripper")
            .arg(s.join("gripper.toml"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{part}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(needle), "{}", String::from_utf8_lossy(&out.stderr));
    }
}

#[test]
fn a_failed_write_is_a_fault_and_a_missing_config_is_bad_input() {
    // Writing the demo's report where no folder can be made: exit 1 (the cell's fault), the
    // output named; a configuration that does not exist: exit 2 (the user's).
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let out =
        binpick().args(["demo", "--bins", "1", "--count", "2", "--out"]).arg(file.join("report")).output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("writing") && e.contains("a-file"), "{e}");
    let out = binpick().args(["serve", "--config"]).arg(dir.path().join("missing.toml")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("reading the cell's configuration") && e.contains("missing.toml"), "{e}");
}

#[test]
fn calibrate_bin_finds_the_simulated_bin() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = binpick()
        .args(["sim", "bin", "--part", "gear", "--count", "1", "--seed", "77", "--bin-size", "0.5,0.3,0.2", "--out"])
        .arg(d.join("scene"))
        .output()
        .unwrap();
    assert!(o.status.success());
    let o = binpick()
        .args(["calibrate", "bin", "--scan"])
        .arg(d.join("scene/depth.png"))
        .arg("--camera")
        .arg(d.join("scene/camera.json"))
        .arg("-o")
        .arg(d.join("found.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (found, _) = binpick_io::config::read_bin(&d.join("found.toml")).unwrap();
    let (truth, _) = binpick_io::config::read_bin(&d.join("scene/bin.toml")).unwrap();
    // Measured: 1.0 mm short in length, 0.01 mm off in position.
    assert!((found.length - truth.length).abs() < 0.003 && (found.width - truth.width).abs() < 0.003, "{found:?}");
    assert!((found.height - truth.height).abs() < 0.01);
    for r in 0..3 {
        assert!((found.t_cam_bin[r][3] - truth.t_cam_bin[r][3]).abs() < 0.001, "{:?}", found.t_cam_bin);
        for c in 0..3 {
            assert!((found.t_cam_bin[r][c] - truth.t_cam_bin[r][c]).abs() < 0.002);
        }
    }
    // A scan of no bin at all is refused by what is missing.
    let flat = d.join("flat.png");
    binpick_io::depth::write_depth(&flat, &binpick_core::DepthImage::new(64, 48, vec![0.8; 64 * 48]).unwrap(), 0.0001)
        .unwrap();
    std::fs::write(
        d.join("cam.json"),
        r#"{"fx": 60, "fy": 60, "cx": 31.5, "cy": 23.5, "width": 64, "height": 48, "depth_unit_m": 0.0001}"#,
    )
    .unwrap();
    let o = binpick()
        .args(["calibrate", "bin", "--scan"])
        .arg(&flat)
        .arg("--camera")
        .arg(d.join("cam.json"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

/// Reads a 4x4 row-major pose from JSON.
fn json_pose(v: &serde_json::Value) -> binpick_core::Pose {
    let rows: [[f64; 4]; 4] = serde_json::from_value(v.clone()).unwrap();
    binpick_core::pose_from_rows(&rows).unwrap()
}

#[test]
fn calibrate_camera_and_hand_eye_on_simulated_boards() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let board = ["--pattern", "chessboard", "--grid", "9x6", "--spacing", "0.025"];
    let o = binpick()
        .args(["sim", "calibration", "--views", "10", "--seed", "3"])
        .args(board)
        .arg("--out")
        .arg(d)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let images: Vec<std::path::PathBuf> = (0..10).map(|k| d.join(format!("view_{k:02}.png"))).collect();
    let o = binpick()
        .args(["calibrate", "camera"])
        .args(&images)
        .args(board)
        .arg("-o")
        .arg(d.join("camera.json"))
        .arg("--overlay")
        .arg(d.join("overlays"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let found = binpick_io::json::read_camera(&d.join("camera.json")).unwrap().intrinsics;
    let truth = binpick_io::json::read_camera(&d.join("camera_truth.json")).unwrap().intrinsics;
    assert!((found.fx / truth.fx - 1.0).abs() < 0.002 && (found.cx / truth.cx - 1.0).abs() < 0.002, "{found:?}");
    assert!(d.join("overlays/view_00_overlay.png").exists());
    // Hand-eye with the calibrated camera.
    let o = binpick()
        .args(["calibrate", "hand-eye", "--mode", "eye-in-hand", "--robot-poses"])
        .arg(d.join("stations.json"))
        .arg("--camera")
        .arg(d.join("camera.json"))
        .args(&images)
        .args(board)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("truth.json")).unwrap()).unwrap();
    let err = json_pose(&truth["t_flange_cam"]).inverse() * json_pose(&report["t_flange_cam"]);
    assert!(err.translation.vector.norm() < 0.5e-3 && err.rotation.angle().to_degrees() < 0.05, "{err:?}");
    assert_eq!(report["stations"].as_array().unwrap().len(), 10);
    // Bad input: too few images with the board, stations that do not match, a bad grid.
    let o = binpick().args(["calibrate", "camera"]).args(&images[..2]).args(board).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("at least 3"), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::write(
        d.join("few.json"),
        r#"{"stations": [{"t_base_flange": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}"#,
    )
    .unwrap();
    let o = binpick()
        .args(["calibrate", "hand-eye", "--mode", "eye-in-hand", "--robot-poses"])
        .arg(d.join("few.json"))
        .args(&images)
        .args(board)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("1 stations for 10 images"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = binpick()
        .args(["calibrate", "camera"])
        .args(&images)
        .args(["--pattern", "chessboard", "--grid", "9by6", "--spacing", "0.025"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = binpick()
        .args(["calibrate", "camera"])
        .args(&images)
        .args(["--pattern", "chessboard", "--grid", "9x6", "--spacing", "-1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}
