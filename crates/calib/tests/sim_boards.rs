//! Camera and hand-eye calibration on boards rendered by binpick-sim with known intrinsics,
//! distortion and poses (15 views, noise σ 2 grey levels, robot pose noise 0.1 mm / 0.01°).

use binpick_calib::handeye::{self, Method, Mount, Noise};
use binpick_calib::{calibrate_camera, detect, Board, IntrinsicsOptions, Pattern, View};
use binpick_core::{CameraIntrinsics, Pose};
use binpick_sim::calibration::{calibration_scene, default_camera, CalibrationOptions, CalibrationScene};

fn scene(board: &Board, mount: Mount, seed: u64) -> CalibrationScene {
    let pn: f64 = std::env::var("PN").ok().and_then(|v| v.parse().ok()).unwrap_or(1.0);
    let opts =
        CalibrationOptions { mount, seed, pose_noise_m: 1e-4 * pn, pose_noise_deg: 0.01 * pn, ..Default::default() };
    calibration_scene(board, &default_camera(), &opts).expect("scene")
}

/// RMS of the detections against the true camera and poses.
fn truth_rms(s: &CameraIntrinsics, board: &Board, views: &[View], poses: &[Pose]) -> f64 {
    let obj = board.object_points();
    let mut sum = 0.0;
    let mut n = 0;
    for (v, p) in views.iter().zip(poses) {
        for (o, m) in obj.iter().zip(&v.points) {
            let q = s.project(&(p * o)).unwrap();
            sum += (q - m).norm_squared();
            n += 1;
        }
    }
    (sum / n as f64).sqrt()
}

fn check_intrinsics(board: Board, seed: u64) {
    let s = scene(&board, Mount::EyeInHand, seed);
    let views: Vec<View> = s.views.iter().map(|v| detect(&v.image, &board).expect("detect")).collect();
    let truth: Vec<Pose> = s.views.iter().map(|v| v.t_cam_board).collect();
    let c = calibrate_camera(&board, &views, s.camera.width, s.camera.height, &IntrinsicsOptions::default()).unwrap();
    let t = &s.camera;
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    let ferr = rel(c.camera.fx, t.fx).max(rel(c.camera.fy, t.fy));
    let cerr = rel(c.camera.cx, t.cx).max(rel(c.camera.cy, t.cy));
    // The truth's own RMS on the corrected points (circle centres' bias removed with the
    // true model) is the noise floor.
    let corrected: Vec<View> = c.points.iter().map(|p| View { points: p.clone(), ellipses: Vec::new() }).collect();
    let trms = truth_rms(t, &board, &corrected, &truth);
    eprintln!(
        "{:?} seed {seed}: fx {:.2} ({:.2}) fy {:.2} cx {:.2} ({:.2}) cy {:.2} ({:.2}); focal err {:.4} %, pp err {:.4} %, rms {:.4} truth {:.4}, radius {:?}",
        board.pattern, c.camera.fx, t.fx, c.camera.fy, c.camera.cx, t.cx, c.camera.cy, t.cy, ferr * 100.0, cerr * 100.0, c.rms, trms, c.radius
    );
    assert!(ferr < 0.002 && cerr < 0.002, "focal {ferr} principal point {cerr}");
    assert!((c.rms - trms).abs() < 0.1, "rms {} truth {}", c.rms, trms);
    if board.pattern.is_circles() {
        // The dots' centres as detected (ellipse centres) lie 0.1–0.2 px from the images of
        // the circles' centres; corrected, 0.012 px (rendered edges' own error).
        let raw = truth_rms(t, &board, &views, &truth);
        eprintln!("  circle centres against the truth: detected {raw:.3} px, corrected {trms:.3} px");
        assert!(trms < 0.3 * raw, "corrected {trms} raw {raw}");
        let off = IntrinsicsOptions { correct_circle_bias: false, ..Default::default() };
        let u = calibrate_camera(&board, &views, t.width, t.height, &off).unwrap();
        eprintln!(
            "  without the correction: focal err {:.4} %",
            rel(u.camera.fx, t.fx).max(rel(u.camera.fy, t.fy)) * 100.0
        );
    }
}

#[test]
fn chessboard_intrinsics() {
    check_intrinsics(Board::new(Pattern::Chessboard, 9, 6, 0.025, None).unwrap(), 1);
}

#[test]
fn circle_grid_intrinsics() {
    check_intrinsics(Board::new(Pattern::Circles, 7, 6, 0.03, Some(0.009)).unwrap(), 2);
}

#[test]
fn asymmetric_grid_intrinsics() {
    check_intrinsics(Board::new(Pattern::AsymmetricCircles, 4, 11, 0.02, None).unwrap(), 3);
}

fn check_hand_eye(mount: Mount, seed: u64) {
    let board = Board::new(Pattern::Chessboard, 9, 6, 0.025, None).unwrap();
    let s = scene(&board, mount, seed);
    let views: Vec<View> = s.views.iter().map(|v| detect(&v.image, &board).expect("detect")).collect();
    let c = calibrate_camera(&board, &views, s.camera.width, s.camera.height, &IntrinsicsOptions::default()).unwrap();
    let robot: Vec<Pose> = s.views.iter().map(|v| v.t_base_flange_reported).collect();
    let err = |x: &Pose| {
        let d = s.x.inverse() * x;
        (d.translation.vector.norm() * 1e3, d.rotation.angle().to_degrees())
    };
    let noise = Noise { pixel: c.rms / 2f64.sqrt(), ..Noise::default() };
    for m in Method::ALL {
        let h = handeye::solve(mount, m, &robot, &c.t_cam_board).unwrap();
        let r =
            handeye::refine(mount, &h, &robot, &c.t_cam_board, &c.camera, &board.object_points(), &c.points, &noise)
                .unwrap();
        let (e0, e1) = (err(&h.x), err(&r.x));
        eprintln!(
            "{mount:?} {}: closed form {:.3} mm {:.4}°, refined {:.3} mm {:.4}°",
            m.name(),
            e0.0,
            e0.1,
            e1.0,
            e1.1
        );
        assert!(e1.0 < 0.5 && e1.1 < 0.05, "{m:?} refined {e1:?}");
        assert!(r.station_rms.iter().all(|&v| v < 1.0), "{:?}", r.station_rms);
    }
}

#[test]
fn hand_eye_eye_in_hand() {
    check_hand_eye(Mount::EyeInHand, 4);
}

#[test]
fn hand_eye_eye_to_hand() {
    check_hand_eye(Mount::EyeToHand, 5);
}
