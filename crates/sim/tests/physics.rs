//! Settled piles: inside the bin, at rest, not interpenetrating; and reproducible.

use binpick_core::Vector3;
use binpick_sim::physics::{settle_in_bin, DropOptions};
use binpick_sim::shapes::{cuboid, piston, BinParams, PistonParams};
use rapier3d_f64::glamx::{DQuat, DVec3};
use rapier3d_f64::parry::query;
use rapier3d_f64::parry::shape::ConvexPolyhedron;
use rapier3d_f64::prelude::Pose as RPose;

fn rp(p: &binpick_core::Pose) -> RPose {
    let q = p.rotation.quaternion();
    let t = p.translation.vector;
    RPose::from_parts(DVec3::new(t.x, t.y, t.z), DQuat::from_xyzw(q.i, q.j, q.k, q.w))
}

#[test]
fn pistons_settle_inside_the_bin_without_interpenetrating() {
    let part = piston(&PistonParams {
        segments: 48,
        ..Default::default()
    })
    .unwrap();
    let bin = BinParams::default();
    let s = settle_in_bin(
        &part,
        &bin,
        &DropOptions {
            count: 12,
            seed: 3,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(s.at_rest, "not at rest after {} s", s.time);
    let pts: Vec<DVec3> = part.vertices().iter().map(|p| DVec3::new(p.x, p.y, p.z)).collect();
    let hull = ConvexPolyhedron::from_convex_hull(&pts).unwrap();
    for (i, p) in s.poses.iter().enumerate() {
        for v in part.vertices() {
            let w = p * v;
            assert!(bin.contains(&w, 0.001), "part {i} vertex {w} outside the bin");
        }
        for (j, q) in s.poses.iter().enumerate().skip(i + 1) {
            if let Ok(Some(c)) = query::contact(&rp(p), &hull, &rp(q), &hull, 0.0) {
                assert!(c.dist > -0.001, "parts {i} and {j} interpenetrate by {} m", -c.dist);
            }
        }
    }
    // Same seed, same poses, bit for bit.
    let again = settle_in_bin(
        &part,
        &bin,
        &DropOptions {
            count: 12,
            seed: 3,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(s, again);
    let other = settle_in_bin(
        &part,
        &bin,
        &DropOptions {
            count: 12,
            seed: 4,
            ..Default::default()
        },
    )
    .unwrap();
    assert_ne!(s.poses, other.poses);
}

#[test]
fn bad_parameters_are_errors() {
    let part = cuboid(Vector3::new(0.02, 0.01, 0.01));
    let bin = BinParams::default();
    assert!(settle_in_bin(
        &part,
        &bin,
        &DropOptions {
            count: 0,
            ..Default::default()
        }
    )
    .is_err());
    assert!(settle_in_bin(&part, &BinParams { length: -1.0, ..bin }, &DropOptions::default()).is_err());
    let flat = binpick_sim::shapes::plane(0.1);
    assert!(settle_in_bin(&flat, &bin, &DropOptions::default()).is_err());
}
