//! The chessboard photographs that ship with OpenCV (Debian's opencv-doc 4.6.0: left01–14,
//! 9x6 inner corners, 640x480; Apache-2.0, see fixtures/opencv/README.md): every board found,
//! corners against OpenCV's, and intrinsics against OpenCV's `calibrateCameraExtended` within
//! its own reported uncertainty. The reference was written by
//! `scripts/calib_opencv_compare.py --photos-only --write-reference`.
//!
//! The reference is OpenCV with `cornerSubPix` on a 7x7 window. With the 11x11 window of
//! OpenCV's sample, four corners next to the board's edge or the hand holding it jump by
//! 1–6 px (RMS 0.41 px against 0.18 px), and its focal length moves 3 px.

use binpick_calib::{calibrate_camera, detect, Board, IntrinsicsOptions, Pattern};
use serde_json::Value;

fn fixtures() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/opencv")
}

#[test]
fn opencv_chessboard_photos() {
    let dir = fixtures();
    let reference: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("opencv_reference.json")).unwrap()).unwrap();
    let r = &reference["window_7"];
    let board = Board::new(Pattern::Chessboard, 9, 6, 1.0, None).unwrap();
    let mut names: Vec<String> = r["corners"].as_object().unwrap().keys().cloned().collect();
    names.sort();
    assert_eq!(names.len(), 13);
    let mut views = Vec::new();
    let mut diffs = Vec::new();
    for name in &names {
        let img = image::open(dir.join(name)).unwrap().to_luma8();
        let v = detect(&img, &board).unwrap_or_else(|e| panic!("{name}: {e}"));
        let theirs = r["corners"][name].as_array().unwrap();
        for (p, q) in v.points.iter().zip(theirs) {
            let q = q.as_array().unwrap();
            diffs.push(((p.x - q[0].as_f64().unwrap()).powi(2) + (p.y - q[1].as_f64().unwrap()).powi(2)).sqrt());
        }
        views.push(v);
    }
    diffs.sort_by(f64::total_cmp);
    let (median, max) = (diffs[diffs.len() / 2], diffs[diffs.len() - 1]);
    // Measured: median 0.024 px, max 0.168 px.
    assert!(median < 0.05 && max < 0.4, "corners against OpenCV's: median {median:.3} px, max {max:.3} px");
    let c = calibrate_camera(&board, &views, 640, 480, &IntrinsicsOptions::default()).unwrap();
    let d = c.camera.distortion.unwrap();
    let ours = [
        ("fx", c.camera.fx),
        ("fy", c.camera.fy),
        ("cx", c.camera.cx),
        ("cy", c.camera.cy),
        ("k1", d.k1),
        ("p1", d.p1),
    ];
    for (name, v) in ours {
        let (theirs, sd) = (r["values"][name].as_f64().unwrap(), r["std_dev"][name].as_f64().unwrap());
        // Measured: within 0.55 σ for every parameter.
        assert!((v - theirs).abs() < 1.5 * sd, "{name}: binpick {v:.5} against OpenCV {theirs:.5} ± {sd:.2}");
    }
    // Measured 0.179 px (OpenCV 0.183 px on its own 7x7 corners).
    assert!(c.rms < 0.22, "rms {}", c.rms);
}

#[test]
fn not_found_is_a_named_error() {
    let board = Board::new(Pattern::Chessboard, 9, 6, 1.0, None).unwrap();
    let img = image::open(fixtures().join("left01.jpg")).unwrap().to_luma8();
    // A 10x7 grid is not on this board.
    let wrong = Board::new(Pattern::Chessboard, 10, 7, 1.0, None).unwrap();
    let e = detect(&img, &wrong).unwrap_err().to_string();
    assert!(e.contains("chessboard 10x7 not found"), "{e}");
    // A blank image.
    let blank = image::GrayImage::from_pixel(640, 480, image::Luma([128]));
    let e = detect(&blank, &board).unwrap_err().to_string();
    assert!(e.contains("contrast"), "{e}");
    // Circles on a chessboard photograph.
    let dots = Board::new(Pattern::Circles, 9, 6, 1.0, None).unwrap();
    assert!(detect(&img, &dots).is_err());
}
