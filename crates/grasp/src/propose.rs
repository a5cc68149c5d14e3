//! Key grasp frames proposed from a part's geometry, for a parallel-jaw gripper: a start for a
//! part that has none yet (`binpick grasp-frames`), to be checked and edited by the user.
//!
//! The part's principal axes (of its surface) give the candidate approaches: along each axis,
//! from either side, with the jaws closing across each of the other two axes wherever the
//! part's width there (plus a clearance each side) fits the gripper's opening. The fingertips
//! go to the middle of the part's depth along the approach (no deeper than the fingers reach).
//! A part that looks the same turned about the approach axis (equal second moments across it:
//! a gear, a nut, a ring) gets a turn about that axis over half a turn, and a small slide across
//! the jaws; any other part a slide along the jaws' faces (to find a free stretch of a long
//! part) and a tilt of ±10° about the approach axis. Approaches along the part's shortest axis
//! — a part lying on its largest face — come first.

use binpick_core::{Matrix3, Mesh, Point3, Real, UnitQuaternion, Vector3};

use crate::error::{GraspError, Result};
use crate::gripper::{DofFile, DofKind, Finger, GraspKind, GraspsFile, Gripper, KgfFile};

/// Settings of the proposal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProposeOptions {
    /// Room between each jaw and the part when the gripper opens to approach, metres.
    pub clearance: Real,
    /// Second moments across an axis within this ratio make the part turn-symmetric about it.
    pub symmetry: Real,
}

impl Default for ProposeOptions {
    fn default() -> Self {
        Self { clearance: 0.005, symmetry: 0.05 }
    }
}

/// Steps of the turn about a turn-symmetric part's axis over half a turn.
const TURN_STEPS: usize = 64;

/// The fingers' reach: the fingertips' height above the TCP's z = 0 plane (most positive z
/// of a finger part) and how far back the fingers reach from there, metres.
fn finger_reach(gripper: &Gripper) -> Option<(Real, Real, Real)> {
    let corners: Vec<Point3> = gripper
        .parts
        .iter()
        .filter(|p| p.finger != Finger::None)
        .flat_map(|p| p.hull_corners(&p.pose_at(gripper.opening[0])))
        .collect();
    let tip = corners.iter().map(|c| c.z).fold(Real::NEG_INFINITY, Real::max);
    let root = corners.iter().map(|c| c.z).fold(Real::INFINITY, Real::min);
    // Half the fingers' width across the jaws' faces (y).
    let half_y = corners.iter().map(|c| c.y.abs()).fold(0.0, Real::max);
    (tip.is_finite() && root.is_finite()).then_some((tip, tip - root, half_y))
}

/// The mesh's own axis nearest `a` (either sign), when within 3° of it.
fn snap(a: &Vector3) -> Option<Vector3> {
    binpick_core::nearest_axis(a, 3f64.to_radians())
}

/// The principal axes (by decreasing moment), moved onto the mesh's own axes where they lie
/// within 3° of them — a CAD part is usually drawn square to its axes, and sampling noise
/// would tilt its frames by a fraction of a degree — and, about a turn-symmetric axis on a
/// mesh axis, the two equal ones (which the moments leave free in their plane) onto the other
/// two mesh axes. Right-handed.
fn snapped_axes(axes: [Vector3; 3], moments: &[Real], symmetry: Real) -> Vec<Vector3> {
    let s: Vec<Option<Vector3>> = axes.iter().map(snap).collect();
    let equal = |a: usize, b: usize| (moments[a] - moments[b]).abs() <= symmetry * moments[a].max(moments[b]);
    let mut out = axes.to_vec();
    match s.iter().filter(|x| x.is_some()).count() {
        0 => {}
        1 => {
            let m = s.iter().position(|x| x.is_some()).unwrap_or(0);
            let others: Vec<usize> = (0..3).filter(|&k| k != m).collect();
            if let (Some(e), true) = (s[m], equal(others[0], others[1])) {
                let k = e.iamax();
                let mut basis = (0..3).filter(|&j| j != k).map(|j| {
                    let mut v = Vector3::zeros();
                    v[j] = 1.0;
                    v
                });
                out[m] = e;
                if let (Some(a), Some(b)) = (basis.next(), basis.next()) {
                    out[others[0]] = a;
                    out[others[1]] = b;
                }
            }
        }
        _ => {
            for k in 0..3 {
                if let Some(e) = s[k] {
                    out[k] = e;
                }
            }
        }
    }
    // Orthonormal and right-handed: the last from the first two.
    if let Some(b) = (out[1] - out[0] * out[0].dot(&out[1])).try_normalize(1e-9) {
        out[1] = b;
        out[2] = out[0].cross(&b);
    }
    out
}

/// A DOF about or along `axis` through the TCP.
fn dof(kind: DofKind, axis: [Real; 3], min: Real, max: Real, step: Real) -> DofFile {
    DofFile { kind, axis, origin: [0.0; 3], min, max, step }
}

/// Rounds to a micrometre (or microradian): what a person reads back.
fn round6(v: Real) -> Real {
    (v * 1e6).round() / 1e6 + 0.0
}

/// Proposes key grasp frames for `mesh` (part frame, metres) and a parallel-jaw `gripper`.
///
/// # Errors
/// A gripper without fingers or an internal one; a mesh without area; a part too wide for
/// the gripper's opening across every axis.
pub fn propose_kgfs(mesh: &Mesh, gripper: &Gripper, o: &ProposeOptions) -> Result<GraspsFile> {
    if gripper.kind != GraspKind::External {
        return Err(GraspError::invalid("gripper", "grasp frames are proposed for external (closing) grippers only"));
    }
    let Some((tip, reach, finger_half_y)) = finger_reach(gripper) else {
        return Err(GraspError::invalid("gripper", "no finger parts (`finger = \"left\"` / `\"right\"`)"));
    };
    let samples = mesh.sample_surface(4000, 11).map_err(|e| GraspError::invalid("part's mesh", e.to_string()))?;
    let pts = samples.points();
    let n = pts.len() as Real;
    let c = Point3::from(pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n);
    let mut cov = Matrix3::zeros();
    for p in pts {
        let d = p - c;
        cov += d * d.transpose();
    }
    let eig = (cov / n).symmetric_eigen();
    // Axes by decreasing second moment: 0 the longest, 2 the shortest.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let moments: Vec<Real> = order.iter().map(|&k| eig.eigenvalues[k]).collect();
    let axes = snapped_axes(order.map(|k| eig.eigenvectors.column(k).into_owned()), &moments, o.symmetry);
    let extent = |a: &Vector3| {
        let (lo, hi) = pts.iter().fold((Real::INFINITY, Real::NEG_INFINITY), |(lo, hi), p| {
            let t = (p - c).dot(a);
            (lo.min(t), hi.max(t))
        });
        (lo, hi)
    };
    let mut grasps = Vec::new();
    let max_opening = gripper.opening[1];
    let names = ["longest", "middle", "shortest"];
    for i in [2usize, 1, 0] {
        let (j, k) = match i {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let symmetric = (moments[j] - moments[k]).abs() <= o.symmetry * moments[j].max(moments[k]);
        let jaw_axes: Vec<usize> = if symmetric { vec![k] } else { vec![k, j] };
        for sign in [1.0, -1.0] {
            let z = axes[i] * sign;
            let (dlo, dhi) = extent(&z);
            // Fingertips mid-depth, within the fingers' reach of the near face.
            let depth = (0.5 * (dlo + dhi)).min(dlo + reach - 2.0 * gripper.margin);
            for &jx in &jaw_axes {
                let x = axes[jx];
                let (xlo, xhi) = extent(&x);
                let opening = xhi - xlo + 2.0 * o.clearance;
                if opening > max_opening {
                    continue;
                }
                let y = z.cross(&x);
                let (ylo, yhi) = extent(&y);
                let centre = c + x * (0.5 * (xlo + xhi)) + y * (0.5 * (ylo + yhi));
                // The TCP: the fingertips (at TCP z = tip) at `depth` along the approach.
                let tcp = centre + z * (depth - (centre - c).dot(&z) - tip);
                let rot = UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, z]));
                let (r, p, w) = rot.euler_angles();
                let mut dofs = Vec::new();
                if symmetric {
                    let step = std::f64::consts::PI / TURN_STEPS as Real;
                    dofs.push(dof(DofKind::Rotation, [0.0, 0.0, 1.0], 0.0, step * (TURN_STEPS - 1) as Real, step));
                    let slide = (0.1 * (xhi - xlo)).min(0.004);
                    if slide >= 0.002 {
                        dofs.push(dof(DofKind::Translation, [0.0, 1.0, 0.0], -slide, slide, slide / 2.0));
                    }
                } else {
                    let slide = 0.5 * (yhi - ylo) - finger_half_y - gripper.margin;
                    if slide >= 0.002 {
                        let steps = ((2.0 * slide / 0.002).floor() as usize).clamp(1, 8);
                        dofs.push(dof(
                            DofKind::Translation,
                            [0.0, 1.0, 0.0],
                            -slide,
                            slide,
                            2.0 * slide / steps as Real,
                        ));
                    }
                    let tilt = 10f64.to_radians();
                    dofs.push(dof(DofKind::Rotation, [0.0, 0.0, 1.0], -tilt, tilt, tilt / 2.0));
                }
                grasps.push(KgfFile {
                    name: Some(format!(
                        "along the {} axis ({}), jaws across the {}",
                        names[i],
                        if sign > 0.0 { "+" } else { "-" },
                        names[jx]
                    )),
                    position: [round6(tcp.x), round6(tcp.y), round6(tcp.z)],
                    rpy: [round6(r), round6(p), round6(w)],
                    opening: round6(opening).min(max_opening),
                    priority: (2 - i) as i32,
                    dofs,
                });
            }
        }
    }
    if grasps.is_empty() {
        return Err(GraspError::invalid(
            "part",
            format!("wider than the gripper opens ({max_opening} m) across every axis, with the clearance"),
        ));
    }
    Ok(GraspsFile { grasps })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gripper() -> Gripper {
        Gripper::sample_jaws()
    }

    #[test]
    fn a_box_gets_its_faces_and_a_disc_a_turn() {
        // A 60 x 30 x 10 mm box: approaches along z (both sides) with the jaws across y (30 mm)
        // and x (60 mm), along y with the jaws across x and z, along x across y and z.
        let block = Mesh::cuboid(Vector3::new(0.03, 0.015, 0.005));
        let f = propose_kgfs(&block, &gripper(), &ProposeOptions::default()).unwrap();
        assert_eq!(f.grasps.len(), 12);
        let first = &f.grasps[0];
        assert_eq!(first.priority, 0);
        assert!((first.opening - 0.040).abs() < 2e-3, "{}", first.opening);
        let kgfs = f.clone().into_kgfs(&gripper()).unwrap();
        let k = &kgfs[0];
        // Approach along ±z of the box; fingertips (TCP z = 0) at its mid-depth.
        let z = k.base.rotation * Vector3::z();
        assert!(z.z.abs() > 0.999, "{z:?}");
        assert!(k.base.translation.vector.norm() < 1e-3, "{:?}", k.base.translation);
        // A disc 40 mm across and 8 mm thick (a cylinder mesh): the faces' approach turns.
        let disc = cylinder(0.02, 0.004, 48);
        let f = propose_kgfs(&disc, &gripper(), &ProposeOptions::default()).unwrap();
        let top = &f.grasps[0];
        assert_eq!(top.dofs[0].kind, DofKind::Rotation);
        assert!((top.dofs[0].max - std::f64::consts::PI).abs() < 0.1);
        assert!((top.opening - 0.05).abs() < 2e-3, "{}", top.opening);
        // Too wide for the gripper: refused by name.
        let wide = Mesh::cuboid(Vector3::repeat(0.1));
        assert!(propose_kgfs(&wide, &gripper(), &ProposeOptions::default()).is_err());
    }

    fn cylinder(r: Real, h: Real, n: usize) -> Mesh {
        let mut v = vec![Point3::new(0.0, 0.0, h), Point3::new(0.0, 0.0, -h)];
        for k in 0..n {
            let a = std::f64::consts::TAU * k as Real / n as Real;
            v.push(Point3::new(r * a.cos(), r * a.sin(), h));
            v.push(Point3::new(r * a.cos(), r * a.sin(), -h));
        }
        let mut f = Vec::new();
        for k in 0..n {
            let (a, b) = (2 + 2 * k as u32, 2 + 2 * ((k + 1) % n) as u32);
            f.push([0, a, b]);
            f.push([1, b + 1, a + 1]);
            f.push([a, a + 1, b + 1]);
            f.push([a, b + 1, b]);
        }
        Mesh::new(v, f).unwrap()
    }
}
