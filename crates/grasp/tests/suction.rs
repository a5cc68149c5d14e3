//! Suction grasps on scenes whose depth is known exactly: flat boxes on a floor seen from above.

mod common;

use binpick_core::{CameraIntrinsics, DepthImage, Mesh, Point3, Pose, Real, Vector3};
use binpick_grasp::{
    plan_grasps, propose_kgfs, Dof, DofKind, GraspScene, Gripper, Kgf, Load, PlanOptions, ProposeOptions, GRAVITY,
};

/// A box's top (towards the camera) as a rectangle at depth `z`: x range, y range.
struct Top {
    x: (Real, Real),
    y: (Real, Real),
    z: Real,
}

/// The depth image of a floor at 1 m under boxes' tops, 1 mm per pixel at the floor, with
/// its point cloud.
fn render(tops: &[Top]) -> (DepthImage, CameraIntrinsics, Vec<Point3>) {
    common::render(|dx, dy| {
        let mut z: Real = 1.0;
        for t in tops {
            let (x, y) = (dx * t.z, dy * t.z);
            if t.z < z && (t.x.0..=t.x.1).contains(&x) && (t.y.0..=t.y.1).contains(&y) {
                z = t.z;
            }
        }
        z
    })
}

/// A 40 x 40 x 10 mm box centred at (x, y) on the floor: its pose (camera frame) and top.
fn box_at(x: Real, y: Real) -> (Pose, Top) {
    (Pose::translation(x, y, 0.995), Top { x: (x - 0.02, x + 0.02), y: (y - 0.02, y + 0.02), z: 0.99 })
}

/// A frame on the box's top (its −z face, towards the camera) at (x, y) of the part frame,
/// approaching along the camera's z, sliding along x by `slide` either way.
fn on_top(x: Real, y: Real, slide: Real) -> Kgf {
    let dofs = if slide > 0.0 {
        vec![Dof {
            kind: DofKind::Translation,
            axis: Vector3::x(),
            origin: Vector3::zeros(),
            min: -slide,
            max: slide,
            step: slide / 4.0,
        }]
    } else {
        Vec::new()
    };
    Kgf { name: "top".into(), base: Pose::translation(x, y, -0.005), dofs, opening: 0.0, priority: 0 }
}

#[test]
fn the_lip_seals_on_its_part_and_not_across_a_gap_or_on_a_step() {
    let cup = Gripper::sample_suction();
    let mesh = Mesh::cuboid(Vector3::new(0.02, 0.02, 0.005));
    // A alone; B and C touching along x = 50 mm.
    let (a, ta) = box_at(-0.06, 0.0);
    let (b, tb) = box_at(0.03, 0.0);
    let (c, tc) = box_at(0.07, 0.0);
    let (depth, cam, pts) = render(&[ta, tb, tc]);
    let mut scene = GraspScene::new(pts, Some((depth, cam)));
    scene.add_known(&mesh, &[a, b, c]).unwrap();
    let plan = |kgf: Kgf, part: usize| {
        let parts = [a, b, c];
        let g = plan_grasps(&scene, &cup, &parts[..], &[kgf], &PlanOptions::default()).unwrap();
        *g.iter().find(|g| g.part == part).unwrap()
    };
    // The middle of A's top: sealed, nothing in the way.
    let g = plan(on_top(0.0, 0.0, 0.0), 0);
    assert!(g.feasible, "{g:?}");
    let s = g.seal.unwrap();
    assert!(s.seen > 0.99 && s.on_plane > 0.99, "{s:?}");
    // 3 mm from B's edge against C: the lip (grown by the 1.5 mm margin to 6.5 mm) reaches
    // over C, level with B: refused, though the depth there is flat.
    let g = plan(on_top(0.017, 0.0, 0.0), 1);
    assert!(!g.feasible && g.penalty <= cup.tolerance, "{g:?}");
    // Free to slide 6 mm along x, it steps back from the gap.
    let g = plan(on_top(0.017, 0.0, 0.006), 1);
    assert!(g.feasible && g.dof_values[0] <= -0.0015, "{g:?}");

    // A strip 1 mm proud of A's top under a quarter of the lip, not a located part: the lip
    // would land on it. Within the known part's tolerance, the volumes take it for A's own
    // surface, and it is within the flatness of the lip's plane; it rises towards the lip by
    // more than half the flatness, and the seal refuses it. A flat top it takes.
    let strip = Top { x: (-0.06 + 0.003, -0.06 + 0.02), y: (-0.02, 0.02), z: 0.989 };
    for (tops, sealed) in [(vec![box_at(-0.06, 0.0).1, strip], false), (vec![box_at(-0.06, 0.0).1], true)] {
        let (depth, cam, pts) = render(&tops);
        let mut scene = GraspScene::new(pts, Some((depth, cam)));
        scene.add_known(&mesh, &[a]).unwrap();
        let g = plan_grasps(&scene, &cup, &[a], &[on_top(0.0, 0.0, 0.0)], &PlanOptions::default()).unwrap()[0];
        assert!(g.penalty <= cup.tolerance && g.feasible == sealed, "{g:?}");
    }
}

#[test]
fn proposed_frames_plan_to_the_box_tops_they_were_made_for() {
    // Frames proposed for the box: the top's (towards −z, where the camera looks from) plan
    // feasible for a box alone, and the grasp's lip lies on that top within a millimetre.
    let cup = Gripper::sample_suction();
    let mesh = Mesh::cuboid(Vector3::new(0.02, 0.02, 0.005));
    let kgfs = propose_kgfs(&mesh, &cup, &ProposeOptions::default()).unwrap().into_kgfs(&cup).unwrap();
    let (a, ta) = box_at(0.0, 0.0);
    let (depth, cam, pts) = render(&[ta]);
    let mut scene = GraspScene::new(pts, Some((depth, cam)));
    scene.add_known(&mesh, &[a]).unwrap();
    let g = plan_grasps(&scene, &cup, &[a], &kgfs, &PlanOptions::default()).unwrap();
    let best = g[0];
    assert!(best.feasible, "{best:?}");
    let lip = best.pose * Point3::origin();
    let approach = best.pose.rotation * Vector3::z();
    assert!((lip.z - 0.99).abs() < 1e-3 && lip.x.abs() <= 0.02 - 0.005 && approach.z > 0.999, "{lip:?} {approach:?}");
    // Frames on the far faces (the bottom, the sides) do not plan feasible from above.
    for g in g.iter().filter(|g| (g.pose.rotation * Vector3::z()).z < 0.5) {
        assert!(!g.feasible, "{g:?}");
    }
}

#[test]
fn a_cup_refuses_a_part_heavier_than_it_holds_and_slides_towards_the_centre_of_mass() {
    // The sample cup holds 4.5 N: with the 1.5 safety 3.0 N of load. The planner lengthens
    // the arm by the 1.5 mm margin: a centre of mass under the lip's centre weighs 1.3 times.
    let cup = Gripper::sample_suction();
    let mesh = Mesh::cuboid(Vector3::new(0.02, 0.02, 0.005));
    let (a, ta) = box_at(0.0, 0.0);
    let (depth, cam, pts) = render(&[ta]);
    let plan_with = |mass: Option<Real>, com: Point3, kgf: Kgf| {
        let mut scene = GraspScene::new(pts.clone(), Some((depth.clone(), cam)));
        scene.add_known(&mesh, &[a]).unwrap();
        if let Some(mass) = mass {
            scene.set_load(Load { mass, com }, Some(Vector3::z()));
        }
        plan_grasps(&scene, &cup, &[a], &[kgf], &PlanOptions::default()).unwrap()[0]
    };
    let centre = Point3::origin();
    // No weight known: feasible, no load reported.
    let g = plan_with(None, centre, on_top(0.0, 0.0, 0.0));
    assert!(g.feasible && g.load.is_none(), "{g:?}");
    // 200 g under the lip: 1.5 × 1.96 N × 1.3 = 3.8 N, held.
    let g = plan_with(Some(0.2), centre, on_top(0.0, 0.0, 0.0));
    let need = g.load.unwrap();
    assert!(g.feasible && (need - 1.5 * 0.2 * GRAVITY * 1.3).abs() < 1e-9, "{g:?}");
    // 250 g: 4.8 N, refused whatever the seal.
    let g = plan_with(Some(0.25), centre, on_top(0.0, 0.0, 0.0));
    assert!(!g.feasible && g.seal.unwrap().holds() && g.load.unwrap() > cup.force, "{g:?}");
    // 80 g with its centre of mass 10 mm off along x: the lip over the middle holds it just
    // (1.5 × 0.78 N × (1 + 11.5 / 5) = 3.9 N), 5 mm further out it peels (5.1 N); free to
    // slide 12 mm it moves over the centre of mass.
    let off = Point3::new(0.010, 0.0, 0.0);
    let g = plan_with(Some(0.08), off, on_top(0.0, 0.0, 0.0));
    assert!(g.feasible && (g.load.unwrap() - 1.5 * 0.08 * GRAVITY * 3.3).abs() < 1e-6, "{g:?}");
    let g = plan_with(Some(0.08), off, on_top(-0.005, 0.0, 0.0));
    assert!(!g.feasible, "{g:?}");
    let g = plan_with(Some(0.08), off, on_top(-0.005, 0.0, 0.012));
    assert!(g.feasible && g.dof_values[0] > 0.0, "{g:?}");
    // Gravity's direction unknown: the whole distance to the centre of mass is the arm (the
    // centre of mass 5 mm below the top counts), so a load held from above is held here too
    // only with more to spare.
    let mut scene = GraspScene::new(pts.clone(), Some((depth.clone(), cam)));
    scene.add_known(&mesh, &[a]).unwrap();
    scene.set_load(Load { mass: 0.1, com: centre }, None);
    let g = plan_grasps(&scene, &cup, &[a], &[on_top(0.0, 0.0, 0.0)], &PlanOptions::default()).unwrap()[0];
    assert!(g.feasible && (g.load.unwrap() - 1.5 * 0.1 * GRAVITY * 2.3).abs() < 1e-6, "{g:?}");
}
