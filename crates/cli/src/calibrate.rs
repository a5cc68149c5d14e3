//! `binpick calibrate`: the calibrations a cell needs.

use binpick_io::config::BinFile;
use binpick_locate::calibrate::calibrate_bin;

use crate::bad_input;
use crate::cli::CalibrateBinArgs;

/// Runs `binpick calibrate bin`.
pub fn run_bin(a: &CalibrateBinArgs) -> anyhow::Result<()> {
    let cam = binpick_io::json::read_camera(&a.camera).map_err(bad_input)?;
    let depth = crate::locate::read_depth_scan(&a.scan, &cam, Some(&a.camera))?;
    let c = calibrate_bin(&depth, &cam.intrinsics, a.size, 0)
        .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", a.scan.display())))?;
    let file = BinFile {
        length: c.size[0],
        width: c.size[1],
        height: c.size[2],
        wall_slope: c.wall_slope,
        margin: binpick_core::bin::BIN_MARGIN,
        wall_thickness: binpick_core::bin::WALL_THICKNESS,
        t_cam_bin: binpick_core::pose_to_rows(&c.t_cam_bin),
    };
    if let Some(out) = &a.out {
        binpick_io::config::write_bin(out, &file).map_err(anyhow::Error::new)?;
    }
    let text = if a.json {
        let v = serde_json::json!({
            "length": file.length, "width": file.width, "height": file.height,
            "wall_slope": file.wall_slope, "t_cam_bin": file.t_cam_bin,
            "floor_rms_m": c.floor_rms, "wall_rms_m": c.wall_rms,
            "floor_points": c.points.0, "wall_points": c.points.1,
        });
        format!("{}\n", serde_json::to_string_pretty(&v)?)
    } else {
        let mut s = binpick_io::config::to_toml(std::path::Path::new("bin.toml"), &file).map_err(anyhow::Error::new)?;
        s.push_str(&format!(
            "# floor: {} points, {:.2} mm RMS; walls: {} found ({} mm RMS)\n",
            c.points.0,
            c.floor_rms * 1e3,
            c.wall_rms.len(),
            c.wall_rms.iter().map(|r| format!("{:.2}", r * 1e3)).collect::<Vec<_>>().join(", ")
        ));
        s
    };
    crate::emit(&text)
}

use std::path::{Path, PathBuf};

use binpick_calib::handeye::{self, Method, Mount, Noise};
use binpick_calib::{calibrate_camera, detect, Board, CameraCalibration, IntrinsicsOptions, View};
use binpick_core::{pose_to_rows, CameraIntrinsics, Pose};
use image::{Rgb, RgbImage};
use serde_json::json;

use crate::cli::{BoardArgs, CalibrateCameraArgs, CalibrateHandEyeArgs, MountArg, SimCalibrationArgs};

fn board_of(a: &BoardArgs) -> anyhow::Result<Board> {
    Board::new(a.pattern, a.grid.0, a.grid.1, a.spacing, a.radius).map_err(bad_input)
}

fn mount_of(m: MountArg) -> Mount {
    match m {
        MountArg::EyeInHand => Mount::EyeInHand,
        MountArg::EyeToHand => Mount::EyeToHand,
    }
}

/// The board's detections in every image: the views found, with their image's index; the
/// images' size; and a message per image where the board was not found.
struct Detections {
    views: Vec<(usize, View)>,
    size: (u32, u32),
    missed: Vec<(usize, String)>,
}

fn detect_all(images: &[PathBuf], board: &Board) -> anyhow::Result<Detections> {
    let mut views = Vec::new();
    let mut missed = Vec::new();
    let mut size = None;
    let bar = crate::sim::progress_of(images.len(), "detecting", "images");
    for (k, path) in images.iter().enumerate() {
        let img = binpick_io::image::read_gray8(path).map_err(bad_input)?;
        let s = (img.width(), img.height());
        match size {
            None => size = Some(s),
            Some(first) if first != s => {
                return Err(bad_input(anyhow::anyhow!(
                    "{}: {}x{}, but the first image is {}x{}: one camera's images have one size",
                    path.display(),
                    s.0,
                    s.1,
                    first.0,
                    first.1
                )))
            }
            Some(_) => {}
        }
        match detect(&img, board) {
            Ok(v) => views.push((k, v)),
            Err(e) => {
                eprintln!("warning: {}: {e}", path.display());
                missed.push((k, e.to_string()));
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let size = size.ok_or_else(|| bad_input(anyhow::anyhow!("no images given")))?;
    Ok(Detections { views, size, missed })
}

fn calibrate_views(d: &Detections, board: &Board, opts: &IntrinsicsOptions) -> anyhow::Result<CameraCalibration> {
    if d.views.len() < 3 {
        return Err(bad_input(anyhow::anyhow!(
            "the board was found in {} of {} images; calibration needs at least 3 (10–20 from varied angles is better)",
            d.views.len(),
            d.views.len() + d.missed.len()
        )));
    }
    let views: Vec<View> = d.views.iter().map(|(_, v)| v.clone()).collect();
    calibrate_camera(board, &views, d.size.0, d.size.1, opts).map_err(bad_input)
}

fn camera_json(c: &CameraIntrinsics) -> serde_json::Value {
    let d = c.distortion.unwrap_or_default();
    json!({
        "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy, "width": c.width, "height": c.height,
        "distortion": {"k1": d.k1, "k2": d.k2, "p1": d.p1, "p2": d.p2, "k3": d.k3},
    })
}

/// Runs `binpick calibrate camera`.
pub fn run_camera(a: &CalibrateCameraArgs) -> anyhow::Result<()> {
    let board = board_of(&a.board)?;
    let d = detect_all(&a.images, &board)?;
    let opts = IntrinsicsOptions { fix_k3: a.fix_k3, fix_tangential: a.no_tangential, ..Default::default() };
    let c = calibrate_views(&d, &board, &opts)?;
    if let Some(dir) = &a.overlay {
        binpick_io::write::create_dir_all(dir).map_err(anyhow::Error::new)?;
        for (v, (k, view)) in d.views.iter().enumerate() {
            let path = &a.images[*k];
            let img = binpick_io::image::read_rgb8(path).map_err(bad_input)?;
            let out = overlay(img, &board, &c.camera, &c.t_cam_board[v], &view.points);
            let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| format!("{k}"));
            binpick_io::image::write_rgb8(&dir.join(format!("{stem}_overlay.png")), &out)
                .map_err(anyhow::Error::new)?;
        }
    }
    if let Some(out) = &a.out {
        binpick_io::json::write_camera(out, &c.camera, None).map_err(anyhow::Error::new)?;
    }
    let names = |k: usize| a.images[k].display().to_string();
    let text = if a.json {
        let sd = c.std_dev;
        let mut images: Vec<serde_json::Value> = d
            .views
            .iter()
            .enumerate()
            .map(|(v, (k, view))| {
                json!({
                    "image": names(*k), "found": true, "rms_px": c.view_rms[v],
                    "points": view.points.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
                    "t_cam_board": pose_to_rows(&c.t_cam_board[v]),
                })
            })
            .collect();
        images.extend(d.missed.iter().map(|(k, e)| json!({"image": names(*k), "found": false, "error": e})));
        let v = json!({
            "camera": camera_json(&c.camera),
            "rms_px": c.rms,
            "std_dev": {"fx": sd[0], "fy": sd[1], "cx": sd[2], "cy": sd[3], "k1": sd[4], "k2": sd[5], "p1": sd[6], "p2": sd[7], "k3": sd[8]},
            "dot_radius_m": c.radius,
            "images": images,
        });
        format!("{}\n", serde_json::to_string_pretty(&v)?)
    } else {
        let cam = &c.camera;
        let dist = cam.distortion.unwrap_or_default();
        let sd = c.std_dev;
        let mut s = format!(
            "board found in {} of {} images; RMS reprojection error {:.3} px\n\
             fx {:.2} ± {:.2}  fy {:.2} ± {:.2}  cx {:.2} ± {:.2}  cy {:.2} ± {:.2} px\n\
             k1 {:.5}  k2 {:.5}  p1 {:.6}  p2 {:.6}  k3 {:.5}\n",
            d.views.len(),
            a.images.len(),
            c.rms,
            cam.fx,
            sd[0],
            cam.fy,
            sd[1],
            cam.cx,
            sd[2],
            cam.cy,
            sd[3],
            dist.k1,
            dist.k2,
            dist.p1,
            dist.p2,
            dist.k3
        );
        if let Some(r) = c.radius {
            s.push_str(&format!("dot radius {:.2} mm (circle centres corrected for perspective)\n", r * 1e3));
        }
        for (v, (k, _)) in d.views.iter().enumerate() {
            s.push_str(&format!("  {:.3} px  {}\n", c.view_rms[v], names(*k)));
        }
        if a.out.is_none() {
            s.push_str(&serde_json::to_string_pretty(&camera_json(&c.camera))?);
            s.push('\n');
        }
        s
    };
    crate::emit(&text)
}

/// The image with the detected points (green crosses), the reprojected ones (red rings) and
/// the board's axes from its first point (x red, y green).
fn overlay(
    mut img: RgbImage,
    board: &Board,
    cam: &CameraIntrinsics,
    pose: &Pose,
    points: &[binpick_core::Point2],
) -> RgbImage {
    use binpick_io::draw;
    let (green, red) = (Rgb([0, 230, 0]), Rgb([255, 40, 40]));
    for p in points {
        draw::cross(&mut img, p.x, p.y, 3, green);
    }
    for o in board.object_points() {
        if let Some(q) = cam.project(&(pose * o)) {
            for t in 0..16 {
                let a = t as f64 * std::f64::consts::TAU / 16.0;
                draw::put(&mut img, q.x + 4.0 * a.cos(), q.y + 4.0 * a.sin(), red);
            }
        }
    }
    let s = board.spacing * 2.0;
    let origin = binpick_core::Point3::origin();
    if let (Some(o), Some(x), Some(y)) = (
        cam.project(&(pose * origin)),
        cam.project(&(pose * binpick_core::Point3::new(s, 0.0, 0.0))),
        cam.project(&(pose * binpick_core::Point3::new(0.0, s, 0.0))),
    ) {
        draw::line(&mut img, (o.x, o.y), (x.x, x.y), red);
        draw::line(&mut img, (o.x, o.y), (y.x, y.y), green);
    }
    img
}

/// The flange poses of the stations, through the robot's kinematics where they give joints.
fn flange_poses(
    stations: &[binpick_io::json::RobotStation],
    a: &CalibrateHandEyeArgs,
) -> anyhow::Result<Vec<(Option<String>, Pose)>> {
    use binpick_io::json::StationPose;
    let chain = match &a.robot {
        Some(robot) if stations.iter().any(|s| matches!(s.pose, StationPose::Joints(_))) => {
            Some(crate::robot::load_chain(robot, a.tip.as_deref())?)
        }
        _ => None,
    };
    stations
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let pose = match (&s.pose, &chain) {
                (StationPose::Flange(p), _) => *p,
                (StationPose::Joints(q), Some(c)) => c
                    .fk(&crate::robot::in_radians(q, a.degrees))
                    .map_err(|e| bad_input(anyhow::anyhow!("{}: station {i}: {e}", a.robot_poses.display())))?,
                (StationPose::Joints(_), None) => {
                    return Err(bad_input(anyhow::anyhow!(
                        "{}: station {i} gives joints: name the robot with --robot (puma560 or a URDF)",
                        a.robot_poses.display()
                    )))
                }
            };
            Ok((s.image.clone(), pose))
        })
        .collect()
}

/// The station of each found view: by file name when the stations name images, else in order.
fn match_stations(stations: &[(Option<String>, Pose)], images: &[PathBuf], path: &Path) -> anyhow::Result<Vec<Pose>> {
    if stations.iter().all(|s| s.0.is_some()) {
        images
            .iter()
            .map(|img| {
                let name = img.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                stations
                    .iter()
                    .find(|s| {
                        s.0.as_deref()
                            .is_some_and(|i| Path::new(i).file_name().is_some_and(|f| f.to_string_lossy() == name))
                    })
                    .map(|s| s.1)
                    .ok_or_else(|| bad_input(anyhow::anyhow!("{}: no station names image {name}", path.display())))
            })
            .collect()
    } else if stations.len() == images.len() {
        Ok(stations.iter().map(|s| s.1).collect())
    } else {
        Err(bad_input(anyhow::anyhow!(
            "{}: {} stations for {} images (name each station's image, or give one station per image in order)",
            path.display(),
            stations.len(),
            images.len()
        )))
    }
}

/// Runs `binpick calibrate hand-eye`.
pub fn run_hand_eye(a: &CalibrateHandEyeArgs) -> anyhow::Result<()> {
    let board = board_of(&a.board)?;
    let mount = mount_of(a.mode);
    let stations = binpick_io::json::read_robot_stations(&a.robot_poses).map_err(bad_input)?;
    let flange_all = match_stations(&flange_poses(&stations, a)?, &a.images, &a.robot_poses)?;
    let d = detect_all(&a.images, &board)?;
    let c = match &a.camera {
        Some(path) => {
            let cam = binpick_io::json::read_camera(path).map_err(bad_input)?.intrinsics;
            if (cam.width, cam.height) != d.size {
                return Err(bad_input(anyhow::anyhow!(
                    "{}: the camera is {}x{}, the images {}x{}",
                    path.display(),
                    cam.width,
                    cam.height,
                    d.size.0,
                    d.size.1
                )));
            }
            let views: Vec<View> = d.views.iter().map(|(_, v)| v.clone()).collect();
            binpick_calib::intrinsics::board_poses(&board, &views, &cam, &IntrinsicsOptions::default())
                .map_err(bad_input)?
        }
        None => calibrate_views(&d, &board, &IntrinsicsOptions::default())?,
    };
    let flange: Vec<Pose> = d.views.iter().map(|(k, _)| flange_all[*k]).collect();
    let closed: Vec<(Method, handeye::HandEye)> = Method::ALL
        .iter()
        .map(|&m| handeye::solve(mount, m, &flange, &c.t_cam_board).map(|h| (m, h)))
        .collect::<Result<_, _>>()
        .map_err(bad_input)?;
    // The refinement starts from the closed form most consistent with the stations.
    let start = closed
        .iter()
        .min_by(|x, y| {
            let score = |h: &handeye::HandEye| h.station_residuals.iter().map(|r| r.0 * 1e3 + r.1).sum::<f64>();
            score(&x.1).total_cmp(&score(&y.1))
        })
        .map(|(_, h)| h.clone())
        .ok_or_else(|| anyhow::anyhow!("no closed form"))?;
    let noise =
        Noise { pixel: (c.rms / 2f64.sqrt()).max(0.02), robot_m: a.robot_noise.0 * 1e-3, robot_deg: a.robot_noise.1 };
    let refined =
        handeye::refine(mount, &start, &flange, &c.t_cam_board, &c.camera, &board.object_points(), &c.points, &noise)
            .map_err(bad_input)?;
    let (x_name, board_name) = match mount {
        Mount::EyeInHand => ("t_flange_cam", "t_base_board"),
        Mount::EyeToHand => ("t_base_cam", "t_flange_board"),
    };
    let names = |k: usize| a.images[k].display().to_string();
    let mut methods = serde_json::Map::new();
    for (m, h) in &closed {
        methods.insert(m.name().into(), json!(pose_to_rows(&h.x)));
    }
    let station_json: Vec<serde_json::Value> = d
        .views
        .iter()
        .enumerate()
        .map(|(v, (k, _))| {
            json!({
                "image": names(*k), "rms_px": refined.station_rms[v],
                "residual_mm": refined.station_residuals[v].0 * 1e3, "residual_deg": refined.station_residuals[v].1,
            })
        })
        .collect();
    let report = json!({
        "mode": match mount { Mount::EyeInHand => "eye-in-hand", Mount::EyeToHand => "eye-to-hand" },
        x_name: pose_to_rows(&refined.x),
        board_name: pose_to_rows(&refined.board),
        "closed_forms": methods,
        "camera": camera_json(&c.camera),
        "stations": station_json,
        "skipped": d.missed.iter().map(|(k, e)| json!({"image": names(*k), "error": e})).collect::<Vec<_>>(),
    });
    if let Some(out) = &a.out {
        binpick_io::json::write_json(out, &report).map_err(anyhow::Error::new)?;
    }
    let text = if a.json {
        format!("{}\n", serde_json::to_string_pretty(&report)?)
    } else {
        let t = refined.x.translation.vector * 1e3;
        let (r, p, y) = refined.x.rotation.euler_angles();
        let mut s = format!(
            "{x_name}: translation {:.2} {:.2} {:.2} mm, roll/pitch/yaw {:.3} {:.3} {:.3}°\n",
            t.x,
            t.y,
            t.z,
            r.to_degrees(),
            p.to_degrees(),
            y.to_degrees()
        );
        for (m, h) in &closed {
            let dlt = refined.x.inverse() * h.x;
            s.push_str(&format!(
                "  {:<12} differs by {:.3} mm, {:.4}°\n",
                m.name(),
                dlt.translation.vector.norm() * 1e3,
                dlt.rotation.angle().to_degrees()
            ));
        }
        s.push_str("stations (reprojection RMS, board pose residual):\n");
        for (v, (k, _)) in d.views.iter().enumerate() {
            s.push_str(&format!(
                "  {:.3} px  {:.3} mm {:.4}°  {}\n",
                refined.station_rms[v],
                refined.station_residuals[v].0 * 1e3,
                refined.station_residuals[v].1,
                names(*k)
            ));
        }
        s.push_str(&format!("{x_name} = {}\n", serde_json::to_string(&pose_to_rows(&refined.x))?));
        s
    };
    crate::emit(&text)
}

/// Runs `binpick sim calibration`.
pub fn run_sim(a: &SimCalibrationArgs) -> anyhow::Result<()> {
    use binpick_sim::calibration::{calibration_scene, default_camera, BoardLook, CalibrationOptions};
    let board = board_of(&a.board)?;
    if !(a.noise.is_finite() && (0.0..=50.0).contains(&a.noise)) {
        return Err(bad_input(anyhow::anyhow!("--noise {}: must be 0 to 50 grey levels", a.noise)));
    }
    let opts = CalibrationOptions {
        views: a.views,
        mount: mount_of(a.mount),
        pose_noise_m: a.robot_noise.0 * 1e-3,
        pose_noise_deg: a.robot_noise.1,
        look: BoardLook { noise_sigma: a.noise, ..Default::default() },
        seed: a.seed,
    };
    let camera = default_camera();
    let s = calibration_scene(&board, &camera, &opts).map_err(bad_input)?;
    binpick_io::write::create_dir_all(&a.out).map_err(anyhow::Error::new)?;
    let mut stations = Vec::new();
    let mut truth_views = Vec::new();
    for (k, v) in s.views.iter().enumerate() {
        let name = format!("view_{k:02}.png");
        binpick_io::image::write_gray8(&a.out.join(&name), &v.image).map_err(anyhow::Error::new)?;
        stations.push(binpick_io::json::RobotStation {
            image: Some(name.clone()),
            pose: binpick_io::json::StationPose::Flange(v.t_base_flange_reported),
        });
        truth_views.push(json!({
            "image": name, "t_cam_board": pose_to_rows(&v.t_cam_board), "t_base_flange": pose_to_rows(&v.t_base_flange),
        }));
    }
    binpick_io::json::write_robot_stations(&a.out.join("stations.json"), &stations).map_err(anyhow::Error::new)?;
    binpick_io::json::write_camera(&a.out.join("camera_truth.json"), &camera, None).map_err(anyhow::Error::new)?;
    let (x_name, board_name) = match s.mount {
        Mount::EyeInHand => ("t_flange_cam", "t_base_board"),
        Mount::EyeToHand => ("t_base_cam", "t_flange_board"),
    };
    let truth = json!({
        "pattern": board.pattern.name(), "grid": [board.cols, board.rows], "spacing_m": board.spacing,
        "dot_radius_m": board.pattern.is_circles().then(|| board.dot_radius()),
        x_name: pose_to_rows(&s.x), board_name: pose_to_rows(&s.board_pose),
        "views": truth_views,
    });
    binpick_io::json::write_json(&a.out.join("truth.json"), &truth).map_err(anyhow::Error::new)?;
    crate::emit(&format!(
        "{} views of a {} {}x{} board in {} (camera_truth.json, stations.json, truth.json)\n",
        s.views.len(),
        board.pattern.name(),
        board.cols,
        board.rows,
        a.out.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::{Args, CalibrateCommand, Command};
    use binpick_io::json::{RobotStation, StationPose};
    use clap::Parser;

    fn args(extra: &[&str]) -> CalibrateHandEyeArgs {
        let mut argv = vec!["binpick", "calibrate", "hand-eye", "a.png", "--mode", "eye-in-hand"];
        argv.extend_from_slice(&["--robot-poses", "s.json", "--pattern", "chessboard", "--grid", "9x6"]);
        argv.extend_from_slice(&["--spacing", "0.02"]);
        argv.extend_from_slice(extra);
        match Args::try_parse_from(argv).unwrap().command {
            Command::Calibrate(CalibrateCommand::HandEye(a)) => a,
            _ => unreachable!(),
        }
    }

    #[test]
    fn joint_stations_go_through_the_robots_kinematics() {
        let q = [0.3, -0.6, 0.9, 0.2, -0.4, 1.0];
        let deg: Vec<f64> = q.iter().map(|v: &f64| v.to_degrees()).collect();
        let flange = binpick_control::Chain::puma560().fk(&q).unwrap();
        let stations = [
            RobotStation { image: None, pose: StationPose::Joints(q.to_vec()) },
            RobotStation { image: Some("b.png".into()), pose: StationPose::Flange(flange) },
        ];
        let poses = flange_poses(&stations, &args(&["--robot", "puma560"])).unwrap();
        for (_, p) in &poses {
            assert!((p.to_homogeneous() - flange.to_homogeneous()).abs().max() < 1e-12);
        }
        let deg_stations = [RobotStation { image: None, pose: StationPose::Joints(deg) }];
        let p = flange_poses(&deg_stations, &args(&["--robot", "puma560", "--degrees"])).unwrap();
        assert!((p[0].1.to_homogeneous() - flange.to_homogeneous()).abs().max() < 1e-9);
        // Joints without a robot, or the wrong number of joints, are named errors.
        let err = flange_poses(&stations, &args(&[])).unwrap_err().to_string();
        assert!(err.contains("--robot"), "{err}");
        let short = [RobotStation { image: None, pose: StationPose::Joints(vec![0.1, 0.2]) }];
        let err = flange_poses(&short, &args(&["--robot", "puma560"])).unwrap_err().to_string();
        assert!(err.contains("station 0"), "{err}");
    }
}
