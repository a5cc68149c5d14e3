//! Picking from a simulated bin: the pick check against closed-form placements of the gripper
//! around a gear whose pose the simulator knows, and the bin after a pick.

use binpick_core::{Pose, Rotation3, Translation3, UnitQuaternion, Vector3};
use binpick_grasp::{Gripper, GripperFile};
use binpick_sim::bin_world::{BinWorld, PickFailure};
use binpick_sim::scene::BinSceneOptions;
use binpick_sim::shapes::{gear, GearParams};

fn gripper() -> Gripper {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/gripper.toml");
    binpick_io::config::read_toml::<GripperFile>(&path).unwrap().into_gripper().unwrap()
}

/// The tool straight above a gear lying flat: tool z down the world's −z, the fingers opening
/// along the world's y (the palm's long side across the bin's short side), the TCP (the
/// fingertips) at the gear's mid-body, lowered by `down` and moved by `shift`.
fn from_above(part: &Pose, shift: Vector3, down: f64) -> Pose {
    let axis = part.rotation * Vector3::z();
    assert!(axis.z.abs() > 0.97, "the gear lies flat: axis {axis:?}");
    let r = Rotation3::from_matrix_unchecked(binpick_core::Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0));
    let c = part.translation.vector + shift - Vector3::new(0.0, 0.0, down);
    Pose::from_parts(Translation3::from(c), UnitQuaternion::from_rotation_matrix(&r))
}

#[test]
fn a_gear_comes_out_between_the_jaws_and_not_when_they_miss_or_hit_the_floor() {
    let g = gripper();
    let mesh = gear(&GearParams::default()).unwrap();
    let world = BinWorld::new(&BinSceneOptions::new(mesh, 1, 3)).unwrap();
    let part = world.poses()[0];
    // Jaws 5 mm wider than the gear's tips on both sides: it comes out.
    let mut w = world.clone();
    let out = w.execute_pick(&g, &from_above(&part, Vector3::zeros(), 0.0), 0.08).unwrap();
    assert_eq!(out.picked, Some(0), "{out:?}");
    assert_eq!(w.remaining(), 0);
    // 12 cm beside it, towards the bin's middle: the jaws close on air.
    let towards_middle = Vector3::new(-part.translation.x.signum() * 0.12, 0.0, 0.0);
    let mut w = world.clone();
    let out = w.execute_pick(&g, &from_above(&part, towards_middle, 0.0), 0.08).unwrap();
    assert_eq!(out.failure, Some(PickFailure::Empty));
    assert_eq!(w.remaining(), 1);
    // 2 cm lower: the fingertips are in the floor.
    let mut w = world.clone();
    let out = w.execute_pick(&g, &from_above(&part, Vector3::zeros(), 0.02), 0.08).unwrap();
    assert!(
        matches!(out.failure, Some(PickFailure::Collision { ref obstacle, .. }) if obstacle == "the bin"),
        "{out:?}"
    );
    // Jaws narrower than the gear: a finger lands on it.
    let mut w = world.clone();
    let out = w.execute_pick(&g, &from_above(&part, Vector3::zeros(), 0.0), 0.06).unwrap();
    assert!(
        matches!(out.failure, Some(PickFailure::Collision { ref obstacle, .. }) if obstacle == "part 0"),
        "{out:?}"
    );
    assert_eq!(w.poses(), world.poses(), "a failed pick moves nothing");
    // Bad input is refused.
    let mut w = world.clone();
    assert!(w.execute_pick(&g, &from_above(&part, Vector3::zeros(), 0.0), 0.5).is_err());
    let nan = Pose::from_parts(Translation3::new(f64::NAN, 0.0, 0.0), UnitQuaternion::identity());
    assert!(w.execute_pick(&g, &nan, 0.08).is_err());
}

#[test]
fn after_a_pick_the_rest_settle_inside_the_bin_and_the_camera_sees_them() {
    let g = gripper();
    let mesh = gear(&GearParams::default()).unwrap();
    let mut world = BinWorld::new(&BinSceneOptions::new(mesh, 8, 5)).unwrap();
    // The highest gear lying flat.
    let k = (0..world.remaining())
        .filter(|&k| (world.poses()[k].rotation * Vector3::z()).z.abs() > 0.97)
        .max_by(|&a, &b| world.poses()[a].translation.z.total_cmp(&world.poses()[b].translation.z))
        .expect("a gear lies flat");
    let id = world.ids()[k];
    let out = world.execute_pick(&g, &from_above(&world.poses()[k], Vector3::zeros(), 0.0), 0.08).unwrap();
    assert_eq!(out.picked, Some(id), "{out:?}");
    assert_eq!(world.remaining(), 7);
    assert!(!world.ids().contains(&id));
    let bin = world.options().bin;
    for p in world.poses() {
        let t = p.translation.vector;
        assert!(
            t.x.abs() < bin.length / 2.0 && t.y.abs() < bin.width / 2.0 && t.z > -0.001 && t.z < bin.height,
            "{t:?}"
        );
    }
    let scene = world.capture().unwrap();
    assert_eq!(scene.truth.instances.len(), 7);
    assert!(scene.truth.instances.iter().all(|i| i.id != id));
    // Two looks at the same bin differ only by the sensor's noise.
    let again = world.capture().unwrap();
    assert_eq!(
        again.truth.instances.iter().map(|i| i.pose).collect::<Vec<_>>(),
        scene.truth.instances.iter().map(|i| i.pose).collect::<Vec<_>>()
    );
    assert_ne!(again.frame.depth.data(), scene.frame.depth.data());
}

#[test]
fn the_gear_sits_in_the_hand_where_the_plan_put_it_and_a_weak_grip_lets_it_go() {
    let g = gripper();
    let mesh = gear(&GearParams::default()).unwrap();
    let world = BinWorld::new(&BinSceneOptions::new(mesh, 1, 3)).unwrap();
    let part = world.poses()[0];
    let tool = from_above(&part, Vector3::zeros(), 0.0);
    // Planned at its true pose: the fingers centre it where they close, it stays there.
    let mut w = world.clone();
    let out = w.execute_pick_planned(&g, &tool, 0.08, Some(&part)).unwrap();
    assert_eq!(out.picked, Some(0), "{out:?}");
    let (d, a) = out.grasp_error.unwrap();
    assert!(d < 0.001, "{:.2} mm from the plan", d * 1e3);
    assert!(out.slip < 0.0005, "slid {:.2} mm", out.slip * 1e3);
    // The gear's 70 mm across its tips between the fingers.
    assert!((out.closed_at - 0.07).abs() < 0.004, "closed at {:.1} mm", out.closed_at * 1e3);
    // Planned 3 mm off along the fingers' closing direction: the fingers push it to the
    // middle, so the part sits 3 mm from where that plan expected it.
    let mut w = world.clone();
    let off = Pose::from_parts(Translation3::new(0.0, 0.003, 0.0), UnitQuaternion::identity()) * part;
    let out = w.execute_pick_planned(&g, &tool, 0.08, Some(&off)).unwrap();
    let (d_off, _) = out.grasp_error.unwrap();
    assert!((d_off - 0.003).abs() < 0.001, "{:.2} mm from the plan 3 mm off", d_off * 1e3);
    let _ = a;
    // A grip of 0.3 N (friction 0.5 on two pads: 0.3 N up) cannot carry the 80 g gear: the
    // fingers close on it but it stays in the bin.
    let weak = Gripper { force: 0.3, ..g.clone() };
    let mut w = world.clone();
    let out = w.execute_pick(&weak, &tool, 0.08).unwrap();
    assert!(matches!(out.failure, Some(PickFailure::Slipped | PickFailure::Dropped)), "{out:?}");
    assert!(matches!(
        out.failure.as_ref().map(PickFailure::stage),
        Some(binpick_sim::pick::PickStage::Lift | binpick_sim::pick::PickStage::Hold)
    ));
    assert_eq!(w.remaining(), 1);
    assert!(w.poses()[0].translation.z < part.translation.z + 0.005, "the gear fell back: {:?}", w.poses()[0]);
}
