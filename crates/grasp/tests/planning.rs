//! Grasp planning on scenes with known free and blocked space.

use binpick_core::{Point3, Pose, Real, Translation3, UnitQuaternion, Vector3};
use binpick_grasp::{plan_grasps, Dof, DofKind, Finger, GraspScene, Gripper, Kgf, PlanOptions, Shape};

/// The sample's jaws (two 6 x 12 x 40 mm fingers, closed at x = ±3 mm) with a narrower
/// 90 x 30 x 20 mm palm 40 mm behind the TCP, opening to 80 mm, a 2 mm margin.
fn gripper() -> Gripper {
    let mut g = Gripper { opening: [0.0, 0.08], tolerance: 1e-8, margin: 0.002, ..Gripper::sample_jaws() };
    for p in g.parts.iter_mut().filter(|p| p.finger == Finger::None) {
        p.shape = Shape::Cuboid { half: Vector3::new(0.045, 0.015, 0.01) };
    }
    g
}

/// Points every millimetre over a rectangle at depth z (camera frame).
fn patch(x: (Real, Real), y: (Real, Real), z: Real, out: &mut Vec<Point3>) {
    let mut xi = x.0;
    while xi <= x.1 {
        let mut yi = y.0;
        while yi <= y.1 {
            out.push(Point3::new(xi, yi, z));
            yi += 0.001;
        }
        xi += 0.001;
    }
}

/// The TCP looking along the camera's z (down onto the floor at 1 m), 10 mm above it.
fn down_at(x: Real, y: Real) -> Pose {
    Pose::from_parts(Translation3::new(x, y, 0.99), UnitQuaternion::identity())
}

#[test]
fn a_wall_over_half_the_rotation_range_leaves_the_other_half() {
    let mut pts = Vec::new();
    patch((-0.15, 0.15), (-0.15, 0.15), 1.0, &mut pts);
    // A block standing 60 mm high over the quadrant x > 18 mm, y > 18 mm: it catches the palm
    // (45 x 15 mm half sizes) and the fingers for angles around π/4.
    patch((0.018, 0.15), (0.018, 0.15), 0.94, &mut pts);
    let scene = GraspScene::new(pts, None);
    let kgf = Kgf {
        name: "turn".into(),
        base: Pose::identity(),
        dofs: vec![Dof {
            kind: DofKind::Rotation,
            axis: Vector3::z(),
            origin: Vector3::zeros(),
            min: 0.0,
            max: 3.1,
            step: 0.05,
        }],
        opening: 0.05,
        priority: 0,
    };
    let g = plan_grasps(&scene, &gripper(), &[down_at(0.0, 0.0)], &[kgf], &PlanOptions::default()).unwrap();
    let best = g[0];
    assert!(best.feasible, "penalty {}", best.penalty);
    let angle = best.dof_values[0];
    // The blocked angles lie within (0, π/2); the distance map takes the free value farthest
    // from them.
    assert!(angle > std::f64::consts::FRAC_PI_2 + 0.2, "chose {angle:.2} rad");
    assert!(best.clearance >= 5);
}

#[test]
fn a_part_under_another_part_ranks_lower_for_its_threat() {
    let mut pts = Vec::new();
    patch((-0.2, 0.2), (-0.2, 0.2), 1.0, &mut pts);
    // A plate 100 mm above the floor over the second part, above the whole gripper there.
    patch((0.05, 0.15), (-0.05, 0.05), 0.90, &mut pts);
    let scene = GraspScene::new(pts, None);
    let kgf = Kgf { name: "top".into(), base: Pose::identity(), dofs: vec![], opening: 0.04, priority: 0 };
    let parts = [down_at(-0.1, 0.0), down_at(0.1, 0.0)];
    let g = plan_grasps(&scene, &gripper(), &parts, &[kgf], &PlanOptions::default()).unwrap();
    let (free, hidden) = if g[0].part == 0 { (g[0], g[1]) } else { (g[1], g[0]) };
    assert_eq!(g[0].part, 0, "the free part first");
    assert!(free.feasible && free.volumes.threat == 0.0, "{:?}", free.volumes);
    assert!(!hidden.feasible);
    // The whole gripper is under the plate: its volume is threat, none of it collision.
    let volume: Real = gripper().grown().parts.iter().map(|p| p.volume()).sum();
    assert!(hidden.volumes.threat > 0.8 * volume && hidden.volumes.threat < 1.2 * volume, "{:?}", hidden.volumes);
    assert!(hidden.volumes.collision < 1e-9);
}

#[test]
fn a_translation_slides_the_fingers_clear_of_an_obstacle() {
    let mut pts = Vec::new();
    patch((-0.15, 0.15), (-0.15, 0.15), 1.0, &mut pts);
    // A post at x in [-12, 12] mm, y in [-12, 12] mm, 60 mm high: into the palm's space
    // (40-60 mm above the fingertips, 10 mm above the floor).
    patch((-0.012, 0.012), (-0.012, 0.012), 0.94, &mut pts);
    let scene = GraspScene::new(pts, None);
    let kgf = Kgf {
        name: "slide".into(),
        base: Pose::identity(),
        dofs: vec![Dof {
            kind: DofKind::Translation,
            axis: Vector3::y(),
            origin: Vector3::zeros(),
            min: -0.06,
            max: 0.06,
            step: 0.002,
        }],
        opening: 0.05,
        priority: 0,
    };
    let g = plan_grasps(&scene, &gripper(), &[down_at(0.0, 0.0)], &[kgf], &PlanOptions::default()).unwrap();
    assert!(g[0].feasible);
    // The palm's half width (15 mm) plus the post's (12 mm): clear beyond 27 mm.
    assert!(g[0].dof_values[0].abs() > 0.027, "{}", g[0].dof_values[0]);
}

#[test]
fn a_shiny_part_whose_top_the_sensor_lost_is_known_space_once_its_model_is_given() {
    use binpick_core::{CameraIntrinsics, DepthImage, Mesh};
    // A camera 1 m above a floor (2 mm pixels there); a 30 x 30 x 20 mm block on the floor
    // under it returned nothing (a shiny top): 16 x 16 pixels without depth.
    let camera = CameraIntrinsics::new(500.0, 500.0, 100.0, 100.0, 200, 200).unwrap();
    let mut data = vec![1.0f32; 200 * 200];
    for v in 0..200 {
        for u in 0..200 {
            let (x, y) = ((u as Real - 100.0) / 500.0 * 0.98, (v as Real - 100.0) / 500.0 * 0.98);
            if x.abs() <= 0.016 && y.abs() <= 0.016 {
                data[v * 200 + u] = 0.0;
            }
        }
    }
    let depth = DepthImage::new(200, 200, data).unwrap();
    let points = depth.to_cloud(&binpick_core::RayTable::new(&camera)).unwrap().points().to_vec();
    let block = Mesh::cuboid(Vector3::new(0.015, 0.015, 0.01));
    let at = Pose::translation(0.0, 0.0, 0.99);
    // Fingers either side of the block at mid-height, the palm above it.
    let kgf = |opening| Kgf { name: "down".into(), base: Pose::identity(), dofs: vec![], opening, priority: 0 };
    let plan = |known: bool, opening: Real| {
        let mut scene = GraspScene::new(points.clone(), Some((depth.clone(), camera)));
        if known {
            scene.add_known(&block, &[at]).unwrap();
        }
        plan_grasps(&scene, &gripper(), &[at], &[kgf(opening)], &PlanOptions::default()).unwrap()[0]
    };
    // Without the model, the palm over the block is in unseen space: refused for threat.
    let blind = plan(false, 0.05);
    assert!(!blind.feasible && blind.volumes.threat > 1e-6, "{:?}", blind.volumes);
    // With it, space in front of the block is free and the grasp is taken.
    let seen = plan(true, 0.05);
    assert!(seen.feasible, "{:?}", seen.volumes);
    // Fingers closed too far (20 mm apart) would sink into the block: collision, known.
    let into = plan(true, 0.02);
    assert!(
        !into.feasible && into.volumes.collision > 1e-6 && into.volumes.threat < into.volumes.collision,
        "{:?}",
        into.volumes
    );
}
