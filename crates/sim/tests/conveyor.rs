//! Conveyor scenes: ground-truth ellipses agree with what is rendered, facing counts hold.

use binpick_core::{Ellipse, Point2};
use binpick_sim::conveyor::{make_conveyor_scene, write_conveyor_scene, ConveyorOptions};

#[test]
fn ellipses_sit_on_the_edges_they_describe() {
    let mut o = ConveyorOptions::new(6, 3, 21);
    o.noise_sigma = 0.0;
    o.blur_sigma = 0.0;
    let s = make_conveyor_scene(&o).unwrap();
    assert_eq!(s.truth.pistons.len(), 6);
    assert_eq!(s.truth.pistons.iter().filter(|p| p.facing == "forward").count(), 3);
    let img = &s.image;
    let at = |p: Point2| -> Option<f64> {
        let (u, v) = (p.x.round(), p.y.round());
        (u >= 0.0 && v >= 0.0 && u < img.width() as f64 && v < img.height() as f64)
            .then(|| img.get_pixel(u as u32, v as u32)[0] as f64)
    };
    for piston in &s.truth.pistons {
        for e in &piston.ellipses {
            assert!(e.a >= e.b && e.b >= 0.5);
            if e.occluded_fraction > 0.0 {
                continue;
            }
            let el = Ellipse::new(e.cx, e.cy, e.a, e.b, e.angle).unwrap();
            // Two pixels inside and outside the edge, all around it: the contrast that defines the
            // edge is there, on the expected side.
            let (mut inner, mut outer, mut n) = (0.0, 0.0, 0.0);
            for k in 0..180 {
                let t = std::f64::consts::TAU * k as f64 / 180.0;
                let p = el.point_at(t);
                let dir = (p - el.center()).normalize();
                if let (Some(i), Some(o)) = (at(p - dir * 2.0), at(p + dir * 2.0)) {
                    inner += i;
                    outer += o;
                    n += 1.0;
                }
            }
            let (inner, outer) = (inner / n, outer / n);
            match (piston.facing, e.kind) {
                // The dark cavity or bore inside, the bright metal outside.
                ("up", "cavity_rim") | ("forward", "pin_hole") => {
                    assert!(outer - inner > 40.0, "{}: in {inner} out {outer}", e.kind);
                    assert!(e.faint_fraction < 0.02, "{e:?}");
                }
                // The bright rim inside, the dark belt outside.
                ("up", "outer_rim") => {
                    assert!(inner - outer > 40.0, "{}: in {inner} out {outer}", e.kind);
                    assert!(e.faint_fraction < 0.02, "{e:?}");
                }
                // The rims of a lying piston's ends, seen obliquely, have no single contrast.
                ("forward", "outer_rim" | "cavity_rim" | "crown_rim" | "shoulder") => {}
                other => panic!("unexpected visible edge {other:?}"),
            }
        }
    }
    let dir = tempfile::tempdir().unwrap();
    write_conveyor_scene(dir.path(), &s).unwrap();
    for f in ["image.png", "camera.json", "piston.toml", "truth.json"] {
        assert!(dir.path().join(f).exists());
    }
    // Same seed, same image.
    assert_eq!(make_conveyor_scene(&o).unwrap().image, s.image);
}

#[test]
fn bad_requests_are_errors() {
    assert!(make_conveyor_scene(&ConveyorOptions::new(0, 0, 0)).is_err());
    assert!(make_conveyor_scene(&ConveyorOptions::new(3, 4, 0)).is_err());
    // Far more pistons than fit in view.
    assert!(make_conveyor_scene(&ConveyorOptions::new(200, 0, 0)).is_err());
}
