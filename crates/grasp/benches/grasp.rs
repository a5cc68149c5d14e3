//! Grasp-planning bench: one KGF with a rotational DOF of 64 steps on a located gear in a
//! simulated 1032x772 bin scan.

use binpick_core::{pose_from_rows, DepthImage, Pose, RayTable, Vector3};
use binpick_grasp::{
    plan_kgf, Dof, DofKind, Finger, GraspKind, GraspScene, Gripper, GripperPart, Kgf, PlanOptions, Shape,
};
use binpick_sim::scene::{make_bin_scene, BinSceneOptions};
use binpick_sim::shapes::{gear, GearParams};
use criterion::{criterion_group, criterion_main, Criterion};

fn benches(c: &mut Criterion) {
    let mesh = gear(&GearParams::default()).unwrap();
    let scene = make_bin_scene(&BinSceneOptions::new(mesh, 13, 100)).unwrap();
    let depth: &DepthImage = &scene.frame.depth;
    let cloud = depth.to_cloud(&RayTable::new(&scene.camera)).unwrap();
    let gs = GraspScene::new(cloud.points().to_vec(), Some((depth.clone(), scene.camera)));
    let part = pose_from_rows(&scene.truth.instances[0].pose).unwrap();
    let cuboid = |half: [f64; 3], at: [f64; 3], finger| GripperPart {
        name: String::new(),
        shape: Shape::Cuboid { half: Vector3::from(half) },
        pose: Pose::translation(at[0], at[1], at[2]),
        finger,
    };
    let gripper = Gripper {
        parts: vec![
            cuboid([0.003, 0.006, 0.02], [-0.003, 0.0, -0.02], Finger::Left),
            cuboid([0.003, 0.006, 0.02], [0.003, 0.0, -0.02], Finger::Right),
            cuboid([0.045, 0.015, 0.01], [0.0, 0.0, -0.05], Finger::None),
        ],
        opening: [0.0, 0.09],
        kind: GraspKind::External,
        tolerance: 1e-8,
        threat_weight: 0.5,
        margin: 0.002,
        force: 40.0,
        seal: None,
    };
    // Over the gear's rim, tool z along the part's −z (into its face), turning about it.
    let kgf = Kgf {
        name: "rim".into(),
        base: Pose::from_parts(
            binpick_core::Translation3::new(0.0, 0.0, 0.006),
            binpick_core::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        ),
        dofs: vec![Dof {
            kind: DofKind::Rotation,
            axis: Vector3::z(),
            origin: Vector3::zeros(),
            min: 0.0,
            max: 63.0 * 0.049,
            step: 0.049,
        }],
        opening: 0.08,
        priority: 0,
    };
    assert_eq!(kgf.dofs[0].steps(), 64);
    let o = PlanOptions::default();
    c.bench_function("plan_kgf/rotation_64_steps", |b| b.iter(|| plan_kgf(&gs, &gripper, &part, &kgf, (0, 0), &o)));
}

criterion_group!(group, benches);
criterion_main!(group);
