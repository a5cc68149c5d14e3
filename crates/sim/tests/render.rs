//! The rasteriser against closed-form geometry.

use binpick_core::{ellipse::circle_image, CameraIntrinsics, Point3, Pose, Vector3};
use binpick_sim::render::{render, RenderItem, RenderOptions, NO_INSTANCE};
use binpick_sim::sensor::{sense, DepthSensorModel};
use binpick_sim::shapes::{plane, revolve, sphere};

fn camera() -> CameraIntrinsics {
    CameraIntrinsics::new(400.0, 400.0, 99.5, 79.5, 200, 160).unwrap()
}

#[test]
fn plane_depth_is_exact_through_the_sensor_with_noise_off() {
    let cam = camera();
    let mesh = plane(0.5);
    // A plane 0.8 m ahead, tilted 25° about x and 10° about y, facing the camera.
    let rot = binpick_core::UnitQuaternion::from_euler_angles(std::f64::consts::PI + 0.436, 0.175, 0.0);
    let pose = Pose::from_parts(binpick_core::Translation3::new(0.01, -0.02, 0.8), rot);
    let buf = render(&cam, &[RenderItem { mesh: &mesh, pose, id: 7 }], &RenderOptions::default());
    let frame = sense(&cam, &buf, &DepthSensorModel::ideal(), |_| false, |_| 1.0, 0).unwrap();
    let n = rot * Vector3::z();
    let d = n.dot(&pose.translation.vector);
    let mut checked = 0;
    for v in 0..cam.height {
        for u in 0..cam.width {
            let ray = Vector3::new((u as f64 - cam.cx) / cam.fx, (v as f64 - cam.cy) / cam.fy, 1.0);
            let z = d / n.dot(&ray);
            let got = frame.depth.get(u, v).expect("every pixel sees the plane");
            assert!((got - z).abs() < 1e-6, "({u}, {v}): {got} vs {z}");
            checked += 1;
        }
    }
    assert_eq!(checked, 200 * 160);
    assert!(buf.instance.iter().all(|&i| i == 7));
}

#[test]
fn sphere_depth_matches_ray_intersection() {
    let cam = camera();
    let r = 0.01;
    let mesh = sphere(r, 240);
    let c = Vector3::new(0.002, -0.001, 0.3);
    let pose = Pose::from_parts(binpick_core::Translation3::from(c), binpick_core::UnitQuaternion::identity());
    let buf = render(&cam, &[RenderItem { mesh: &mesh, pose, id: 1 }], &RenderOptions::default());
    let frame = sense(&cam, &buf, &DepthSensorModel::ideal(), |_| false, |_| 1.0, 0).unwrap();
    let mut checked = 0;
    for v in 0..cam.height {
        for u in 0..cam.width {
            let ray = Vector3::new((u as f64 - cam.cx) / cam.fx, (v as f64 - cam.cy) / cam.fy, 1.0);
            let dir = ray.normalize();
            // |t dir − c|² = r²
            let b = dir.dot(&c);
            let disc = b * b - (c.norm_squared() - r * r);
            let hit = buf.instance[(v * cam.width + u) as usize] != NO_INSTANCE;
            if disc <= 0.0 {
                assert!(!hit || disc > -1e-6, "({u}, {v}) hit outside the sphere");
                continue;
            }
            let t = b - disc.sqrt();
            let p = dir * t;
            let incidence = ((p - c).normalize().dot(&-dir)).acos();
            if incidence > 60f64.to_radians() {
                continue;
            }
            let got = frame.depth.get(u, v).expect("hit");
            assert!((got - p.z).abs() < 1e-6, "({u}, {v}): {got} vs {}", p.z);
            checked += 1;
        }
    }
    // The sphere spans ~13 px in radius; ~55 % of its disc is within 60° of incidence.
    assert!(checked > 250, "{checked}");
}

#[test]
fn rendered_disc_edge_matches_the_circle_image_within_half_a_pixel() {
    let cam = CameraIntrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480).unwrap();
    // A flat disc of radius 4 cm (10 µm thick), tilted, 0.5 m away.
    let radius = 0.04;
    let disc = revolve(&[(0.0, 0.0), (radius, 0.0), (radius, -1e-5), (0.0, -1e-5)], 2048);
    let rot = binpick_core::UnitQuaternion::from_euler_angles(std::f64::consts::PI + 0.7, 0.2, 0.3);
    let centre = Point3::new(0.03, -0.02, 0.5);
    let pose = Pose::from_parts(binpick_core::Translation3::from(centre.coords), rot);
    let buf = render(&cam, &[RenderItem { mesh: &disc, pose, id: 0 }], &RenderOptions::default());
    let truth = circle_image(&cam, &centre, &(rot * Vector3::z()), radius).unwrap();
    // Wherever the rendered mask and the true ellipse disagree, the pixel centre is within
    // half a pixel of the true edge.
    let (mut inside, mut disagree) = (0, 0);
    for v in 0..cam.height {
        for u in 0..cam.width {
            let p = binpick_core::Point2::new(u as f64, v as f64);
            let rendered = buf.instance[(v * cam.width + u) as usize] == 0;
            inside += rendered as usize;
            if rendered != truth.contains(&p) {
                disagree += 1;
                let d = truth.sampson_distance(&p);
                assert!(d <= 0.5, "pixel ({u}, {v}) disagrees {d} px from the true edge");
            }
        }
    }
    assert!((inside as f64 - truth.area()).abs() < 0.01 * truth.area(), "{inside} px vs area {}", truth.area());
    assert!(disagree < 20, "{disagree} pixels disagree");
}
