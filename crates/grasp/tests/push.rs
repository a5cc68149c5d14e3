//! The push plans against rapier (`binpick_sim::push`): the force window's bounds hold.
use binpick_core::{Point3, Vector3};
use binpick_grasp::piston::{PistonSpec, PushOptions};
use binpick_sim::push::{lying_pose, push_outcome, Belt, Pins, PistonBody, PushCommand, PushOutcome};

/// Plans with `plan_spec`, pushes the piston described by `truth` with `force` (or the plan's).
fn push(plan_spec: &PistonSpec, truth: &PistonSpec, centre: [f64; 2], yaw: f64, force: Option<f64>) -> PushOutcome {
    let plan = plan_spec.plan_push(centre, yaw, &PushOptions::default()).unwrap();
    let b = PistonBody::from_spec(truth);
    let mut belt = Belt::new(&b, &[lying_pose(&b.shape, centre, yaw)]).unwrap();
    let s = plan.waypoints[1].position;
    let pins = Pins::closed(plan_spec);
    let cmd = PushCommand {
        start: Point3::new(s[0], s[1], s[2]),
        direction: Vector3::from(plan.direction),
        force: force.unwrap_or(plan.force),
        stroke: plan.stroke,
    };
    belt.push(&pins, &cmd, 1.0).unwrap();
    push_outcome(&b.shape, centre, plan.standing_position, &belt.poses()[0].unwrap())
}

#[test]
fn the_planned_push_stands_the_piston_up_for_any_mass_and_friction_in_the_margins() {
    let spec = PistonSpec::default();
    for (k, (m, mu)) in [(0.9, 0.8), (1.1, 0.8), (0.9, 1.2), (1.1, 1.2), (1.0, 1.0)].into_iter().enumerate() {
        let truth = PistonSpec { mass: spec.mass * m, friction: spec.friction * mu, ..spec };
        let yaw = -2.0 + k as f64 * 1.1;
        let o = push(&spec, &truth, [0.05 * k as f64, -0.03], yaw, None);
        assert!(o.upright, "mass ×{m}, μ ×{mu}: {o:?}");
        assert!(o.slip < 0.02, "{o:?}");
    }
}

#[test]
fn below_the_onset_force_the_piston_does_not_tip() {
    let spec = PistonSpec::default();
    let w = spec.force_window(spec.default_push_height());
    let o = push(&spec, &spec, [0.0, 0.0], 0.7, Some(0.9 * w.onset));
    assert!(o.lying && !o.upright && o.slip < 0.002, "{o:?}");
}

#[test]
fn with_friction_below_the_onset_ratio_the_push_slides_the_piston() {
    // μ·G below the onset force: the belt gives way before the piston tips.
    let spec = PistonSpec::default();
    let slippery = PistonSpec { friction: 0.15, ..spec };
    let w = slippery.force_window(slippery.default_push_height());
    assert!(w.onset > w.upper && w.upper_dynamic == Some(w.upper));
    let o = push(&spec, &slippery, [0.0, 0.0], 0.0, Some(1.3 * w.upper));
    assert!(o.lying && o.slip > 0.01, "{o:?}");
    // Under μ·G nothing moves.
    let o = push(&spec, &slippery, [0.0, 0.0], 0.0, Some(0.8 * w.upper));
    assert!(o.lying && o.slip < 0.002, "{o:?}");
}
