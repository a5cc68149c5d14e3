//! The direct fit against OpenCV's `fitEllipseDirect` on stored point sets
//! (`scripts/fit_direct_fixture.py` regenerates the fixture).

use binpick_core::{Ellipse, Point2};
use binpick_vision::fit_ellipse_direct;
use serde::Deserialize;

#[derive(Deserialize)]
struct OpenCv {
    cx: f64,
    cy: f64,
    width: f64,
    height: f64,
    angle_deg: f64,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    points: Vec<[f64; 2]>,
    opencv: OpenCv,
}

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[test]
fn agrees_with_opencv_fit_ellipse_direct_to_1e6_relative() {
    let text = include_str!("fixtures/fit_direct_opencv.json");
    let fixture: Fixture = serde_json::from_str(text).unwrap();
    assert!(fixture.cases.len() >= 7);
    let mut worst: f64 = 0.0;
    for case in &fixture.cases {
        let pts: Vec<Point2> = case.points.iter().map(|p| Point2::new(p[0], p[1])).collect();
        let ours = fit_ellipse_direct(&pts).unwrap();
        // OpenCV's RotatedRect: full axis lengths, `width` along the box's rotated x axis.
        let o = &case.opencv;
        let theirs = Ellipse::new(o.cx, o.cy, o.width / 2.0, o.height / 2.0, o.angle_deg.to_radians()).unwrap();
        let rel = |x: f64, y: f64, scale: f64| (x - y).abs() / scale.max(1.0);
        let scale = theirs.a.max(theirs.cx.abs()).max(theirs.cy.abs());
        for (what, x, y, s) in [
            ("cx", ours.cx, theirs.cx, scale),
            ("cy", ours.cy, theirs.cy, scale),
            ("a", ours.a, theirs.a, theirs.a),
            ("b", ours.b, theirs.b, theirs.a),
        ] {
            assert!(rel(x, y, s) < 1e-6, "{}: {what} {x} vs OpenCV {y}", case.name);
            worst = worst.max(rel(x, y, s));
        }
        if theirs.b / theirs.a < 0.995 {
            let d = (ours.angle - theirs.angle).rem_euclid(std::f64::consts::PI);
            assert!(d.min(std::f64::consts::PI - d) < 1e-6, "{}: angle {} vs {}", case.name, ours.angle, theirs.angle);
        }
    }
    eprintln!("largest relative difference from OpenCV: {worst:.1e}");
}
