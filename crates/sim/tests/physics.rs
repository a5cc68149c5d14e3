//! Settled piles: inside the bin, at rest, not interpenetrating; and reproducible.

use binpick_core::Vector3;
use binpick_sim::physics::{settle_in_bin, DropOptions};
use binpick_sim::shapes::{piston, BinParams, PistonParams};
use rapier3d_f64::glamx::DVec3;
use rapier3d_f64::parry::query;
use rapier3d_f64::parry::shape::{ConvexPolyhedron, Cylinder};
use rapier3d_f64::prelude::Pose as RPose;

fn rp(p: &binpick_core::Pose) -> RPose {
    binpick_sim::physics::to_rapier(p)
}

/// The piston's collision cylinder in the part frame, as physics places it.
fn cylinder_pose(p: &PistonParams) -> binpick_core::Pose {
    binpick_core::Pose::from_parts(
        binpick_core::Translation3::new(0.0, 0.0, p.shape.height / 2.0),
        binpick_core::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    )
}

#[test]
fn thirty_pistons_settle_inside_the_bin_at_rest_without_interpenetrating() {
    let params = PistonParams { segments: 48, ..Default::default() };
    let part = piston(&params).unwrap();
    let bin = BinParams::default();
    // BINPICK_SEED sweeps other piles by hand; the default pile is the one CI checks.
    let seed: u64 = std::env::var("BINPICK_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    let opts = DropOptions { count: 30, seed, collider: params.collider(), ..Default::default() };
    let s = settle_in_bin(&part, &bin, &opts).unwrap();
    assert!(s.at_rest, "not at rest after {} s", s.time);
    let cyl = Cylinder::new(params.shape.height / 2.0, params.shape.radius);
    let local = cylinder_pose(&params);
    let mut worst: f64 = 0.0;
    for (i, p) in s.poses.iter().enumerate() {
        for v in part.vertices() {
            let w = p * v;
            assert!(bin.contains(&w, 0.001), "part {i} vertex {w} outside the bin");
        }
        for (j, q) in s.poses.iter().enumerate().skip(i + 1) {
            if let Ok(Some(c)) = query::contact(&rp(&(p * local)), &cyl, &rp(&(q * local)), &cyl, 0.0) {
                assert!(c.dist > -0.001, "parts {i} and {j} interpenetrate by {} m", -c.dist);
                worst = worst.max(-c.dist);
            }
        }
    }
    eprintln!("30 pistons settled in {:.2} s simulated; deepest overlap {:.3} mm", s.time, worst * 1000.0);
    // Same seed, same poses, bit for bit; another seed, another pile.
    assert_eq!(s, settle_in_bin(&part, &bin, &opts).unwrap());
    let other = settle_in_bin(&part, &bin, &DropOptions { seed: seed + 1, ..opts }).unwrap();
    assert_ne!(s.poses, other.poses);
}

#[test]
fn hull_colliders_settle_boxes() {
    let part = binpick_core::Mesh::cuboid(Vector3::new(0.04, 0.025, 0.015));
    let bin = BinParams::default();
    let s = settle_in_bin(&part, &bin, &DropOptions { count: 20, seed: 5, ..Default::default() }).unwrap();
    assert!(s.at_rest, "not at rest after {} s", s.time);
    let pts: Vec<DVec3> = part.vertices().iter().map(|p| DVec3::new(p.x, p.y, p.z)).collect();
    let hull = ConvexPolyhedron::from_convex_hull(&pts).unwrap();
    for (i, p) in s.poses.iter().enumerate() {
        assert!(part.vertices().iter().all(|v| bin.contains(&(p * v), 0.001)), "box {i} outside");
        for q in &s.poses[i + 1..] {
            if let Ok(Some(c)) = query::contact(&rp(p), &hull, &rp(q), &hull, 0.0) {
                assert!(c.dist > -0.001, "boxes interpenetrate by {} m", -c.dist);
            }
        }
    }
}

#[test]
fn bad_parameters_are_errors() {
    let part = binpick_core::Mesh::cuboid(Vector3::new(0.02, 0.01, 0.01));
    let bin = BinParams::default();
    assert!(settle_in_bin(&part, &bin, &DropOptions { count: 0, ..Default::default() }).is_err());
    assert!(settle_in_bin(&part, &BinParams { length: -1.0, ..bin }, &DropOptions::default()).is_err());
    let flat = binpick_sim::shapes::plane(0.1);
    assert!(settle_in_bin(&flat, &bin, &DropOptions::default()).is_err());
}
