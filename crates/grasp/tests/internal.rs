//! Internal grasps: the jaws enter a bore closed and spread against its wall. Frames proposed
//! for rings and tubes, planned on a ring whose depth is known exactly.

mod common;

use binpick_core::{CameraIntrinsics, DepthImage, Mesh, Point3, Pose, Real, Vector3};
use binpick_grasp::{plan_grasps, propose_kgfs, GraspKind, GraspScene, Gripper, PlanOptions, ProposeOptions};

/// The sample jaws gripping from inside (`samples/gripper_internal.toml` but for the flange).
fn jaws() -> Gripper {
    Gripper { kind: GraspKind::Internal, ..Gripper::sample_jaws() }
}

#[test]
fn frames_go_into_a_bore_that_takes_the_closed_fingers() {
    let jaws = jaws();
    // A ring 50 mm across with a 30 mm bore, 10 mm thick: the closed fingers (12 x 12 mm,
    // 8.5 mm from the axis at their corners) fit with the 1.5 mm margin and 1 mm of room
    // (11 mm < 15 mm); entering from either side, their tips at the ring's mid-thickness,
    // turning over the half turn.
    let ring = Mesh::ring(0.025, 0.015, 0.005, 64);
    let f = propose_kgfs(&ring, &jaws, &ProposeOptions::default()).unwrap();
    assert_eq!(f.grasps.len(), 2, "{:?}", f.grasps.iter().map(|g| &g.name).collect::<Vec<_>>());
    assert!(f.grasps[0].name.as_deref().is_some_and(|n| n.contains("30.0 mm bore")), "{:?}", f.grasps[0].name);
    let kgfs = f.into_kgfs(&jaws).unwrap();
    for k in &kgfs {
        let z = k.base.rotation * Vector3::z();
        assert!(z.z.abs() > 0.999, "{z:?}");
        assert!(k.base.translation.vector.norm() < 1e-6, "{:?}", k.base.translation);
        assert_eq!(k.opening, 0.0);
        assert_eq!(k.dofs.len(), 1);
        assert!((k.dofs[0].max - k.dofs[0].min - std::f64::consts::PI).abs() < 0.1, "{:?}", k.dofs[0]);
    }
    // A 20 mm bore (the closed fingers need 22 mm): refused, saying how wide the bore is.
    let nut = Mesh::ring(0.02, 0.01, 0.007, 64);
    let e = propose_kgfs(&nut, &jaws, &ProposeOptions::default()).unwrap_err().to_string();
    assert!(e.contains("20.0 mm across") && e.contains("22.0 mm"), "{e}");
    // A box has no bore at all.
    let e =
        propose_kgfs(&Mesh::cuboid(Vector3::repeat(0.01)), &jaws, &ProposeOptions::default()).unwrap_err().to_string();
    assert!(e.contains("passes through the part"), "{e}");
    // A tube 80 mm long: the fingers reach 40 mm, so the tips go 37 mm in (the reach less
    // twice the margin), not to the middle.
    let tube = Mesh::ring(0.02, 0.015, 0.04, 64);
    let k = propose_kgfs(&tube, &jaws, &ProposeOptions::default()).unwrap().into_kgfs(&jaws).unwrap();
    let (z, c) = (k[0].base.rotation * Vector3::z(), k[0].base.translation.vector);
    assert!((c.dot(&z) - (-0.04 + 0.037)).abs() < 1e-4, "{c:?} {z:?}");
    // A ring cut open over 60°: the jaws spread only where both fingers meet the ring, so the
    // turn leaves out the directions towards the gap.
    let n = 64;
    let mut cut = Mesh::ring(0.025, 0.015, 0.005, n);
    let keep: Vec<[u32; 3]> = cut
        .faces()
        .iter()
        .enumerate()
        .filter(|(i, _)| {
            let k = i / 8;
            let a = 360.0 * (k as Real + 0.5) / n as Real;
            (30.0..=330.0).contains(&a)
        })
        .map(|(_, f)| *f)
        .collect();
    cut = Mesh::new(cut.vertices().to_vec(), keep).unwrap();
    let f = propose_kgfs(&cut, &jaws, &ProposeOptions::default()).unwrap();
    let kgfs = f.into_kgfs(&jaws).unwrap();
    for k in &kgfs {
        let (d, rot) = (&k.dofs[0], k.base.rotation);
        let range = d.max - d.min;
        assert!(range < 0.75 * std::f64::consts::PI && range > 0.25 * std::f64::consts::PI, "{d:?}");
        // Every turn in the range spreads the jaws along a direction at least 30° from the gap
        // (along the part's +x), either way.
        for t in [d.min, 0.5 * (d.min + d.max), d.max] {
            let x = rot * (binpick_core::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), t) * Vector3::x());
            assert!(x.x.abs() < 30f64.to_radians().cos() + 0.05, "turn {t}: spreads along {x:?}");
        }
    }
}

/// The depth image of a floor 1 m from the camera under the ring (lying flat, its top at
/// 0.99 m) and, optionally, a 40 x 40 mm plate over its middle with its top at `plate`; 1 mm
/// per pixel at the floor; with the point cloud.
fn render(ri: Real, ro: Real, plate: Option<Real>) -> (DepthImage, CameraIntrinsics, Vec<Point3>) {
    common::render(|dx, dy| match plate {
        Some(p) if (dx * p).abs() <= 0.02 && (dy * p).abs() <= 0.02 => p,
        _ if (ri..=ro).contains(&(dx * 0.99).hypot(dy * 0.99)) => 0.99,
        _ => 1.0,
    })
}

#[test]
fn a_ring_on_the_floor_is_gripped_from_above_unless_its_bore_is_covered() {
    let jaws = jaws();
    let ring = Mesh::ring(0.025, 0.015, 0.005, 64);
    let kgfs = propose_kgfs(&ring, &jaws, &ProposeOptions::default()).unwrap().into_kgfs(&jaws).unwrap();
    // The ring lying on the floor under the camera: its frame's z along the camera's.
    let pose = Pose::translation(0.0, 0.0, 0.995);
    let plan = |plate: Option<Real>| {
        let (depth, cam, pts) = render(0.015, 0.025, plate);
        let mut scene = GraspScene::new(pts, Some((depth, cam)));
        scene.add_known(&ring, &[pose]).unwrap();
        plan_grasps(&scene, &jaws, &[pose], &kgfs, &PlanOptions::default()).unwrap()
    };
    let g = plan(None);
    let best = g[0];
    assert!(best.feasible, "{best:?}");
    // From above (approach along the camera's z), the fingertips at the ring's mid-thickness
    // on its axis; the approach from below (through the floor) is not feasible.
    let tip = best.pose * Point3::origin();
    assert!((best.pose.rotation * Vector3::z()).z > 0.999, "{:?}", best.pose);
    assert!(tip.coords.xy().norm() < 1e-6 && (tip.z - 0.995).abs() < 1e-6, "{tip:?}");
    assert!(g.iter().filter(|g| g.feasible).count() == 1, "{g:?}");
    // A plate lying over the bore, 5 mm above the ring: no way in.
    let g = plan(Some(0.985));
    assert!(g.iter().all(|g| !g.feasible), "{g:?}");
}
