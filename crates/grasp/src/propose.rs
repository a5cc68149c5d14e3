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
//!
//! For jaws that grip from inside ([`GraspKind::Internal`]) the frames are bores: a principal
//! axis through the centre of mass that meets no face, wide enough for the closed fingers with
//! the margin and a millimetre to spare, the fingertips at the middle of the bore's wall, and a
//! turn about its axis over the directions in which both fingers, spread, meet the part (not
//! towards a ring's gap or a channel's open side).
//!
//! For a suction gripper ([`GraspKind::Suction`], [`propose_suction_kgfs`]) the frames are
//! places on the part's faces where the cup's lip, grown by the gripper's margin, lies flat:
//! every lip point over the face within the seal's flatness, and nothing of the part itself inside the gripper grown by its
//! margin and standing back as it is planned. Of those, the ones nearest the part's centre of
//! mass (the least tilting moment on the lip) come first, one per face direction before a
//! second on any.

use binpick_core::{Matrix3, Mesh, Point3, Real, UnitQuaternion, Vector3};

use crate::error::{GraspError, Result};
use crate::gripper::{DofFile, DofKind, Finger, GraspKind, GraspsFile, Gripper, KgfFile, Seal};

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
    let corners = finger_corners(gripper, gripper.opening[0]);
    let tip = corners.iter().map(|c| c.z).fold(Real::NEG_INFINITY, Real::max);
    let root = corners.iter().map(|c| c.z).fold(Real::INFINITY, Real::min);
    // Half the fingers' width across the jaws' faces (y).
    let half_y = corners.iter().map(|c| c.y.abs()).fold(0.0, Real::max);
    (tip.is_finite() && root.is_finite()).then_some((tip, tip - root, half_y))
}

/// The corners of the finger parts' boxes at `opening`, in the gripper (TCP) frame.
fn finger_corners(gripper: &Gripper, opening: Real) -> Vec<Point3> {
    gripper
        .parts
        .iter()
        .filter(|p| p.finger != Finger::None)
        .flat_map(|p| p.hull_corners(&p.pose_at(opening)))
        .collect()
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

/// A part's surface samples, their centroid and principal axes (by decreasing second moment,
/// snapped: [`snapped_axes`]) with the moments.
struct Principal {
    pts: Vec<Point3>,
    c: Point3,
    axes: Vec<Vector3>,
    moments: Vec<Real>,
}

fn principal(mesh: &Mesh, symmetry: Real) -> Result<Principal> {
    let samples = mesh.sample_surface(4000, 11).map_err(|e| GraspError::invalid("part's mesh", e.to_string()))?;
    let pts = samples.points().to_vec();
    let n = pts.len() as Real;
    let c = Point3::from(pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n);
    let mut cov = Matrix3::zeros();
    for p in &pts {
        let d = p - c;
        cov += d * d.transpose();
    }
    let eig = (cov / n).symmetric_eigen();
    // Axes by decreasing second moment: 0 the longest, 2 the shortest.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let moments: Vec<Real> = order.iter().map(|&k| eig.eigenvalues[k]).collect();
    let axes = snapped_axes(order.map(|k| eig.eigenvectors.column(k).into_owned()), &moments, symmetry);
    Ok(Principal { pts, c, axes, moments })
}

/// Proposes key grasp frames for `mesh` (part frame, metres) and a parallel-jaw `gripper`.
///
/// # Errors
/// A gripper without fingers; a mesh without area; a part too wide for the gripper's opening
/// across every axis (an internal gripper: no bore that takes the fingers).
pub fn propose_kgfs(mesh: &Mesh, gripper: &Gripper, o: &ProposeOptions) -> Result<GraspsFile> {
    if gripper.kind == GraspKind::Suction {
        return propose_suction_kgfs(mesh, gripper);
    }
    let Some((tip, reach, finger_half_y)) = finger_reach(gripper) else {
        return Err(GraspError::invalid("gripper", "no finger parts (`finger = \"left\"` / `\"right\"`)"));
    };
    if gripper.kind == GraspKind::Internal {
        return propose_internal_kgfs(mesh, gripper, o, (tip, reach));
    }
    let Principal { pts, c, axes, moments } = principal(mesh, o.symmetry)?;
    let pts = &pts[..];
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
    Ok(GraspsFile { part: None, grasps })
}

/// The longest run of `true` in `v` taken as a cycle: its start and length (`None` when all
/// are false).
fn longest_cyclic_run(v: &[bool]) -> Option<(usize, usize)> {
    let n = v.len();
    if v.iter().all(|&b| b) {
        return Some((0, n));
    }
    let mut best: Option<(usize, usize)> = None;
    for start in (0..n).filter(|&k| v[k] && !v[(k + n - 1) % n]) {
        let len = (0..n).take_while(|&d| v[(start + d) % n]).count();
        if best.is_none_or(|(_, l)| len > l) {
            best = Some((start, len));
        }
    }
    best
}

/// Room the fingers keep from a bore's wall as they enter it, past the gripper's margin, metres.
const BORE_ROOM: Real = 0.001;

/// A triangle projected onto the plane across a line, the line at the origin.
type Flat = [(Real, Real); 3];

/// The distance from the origin to the projected triangle `q`: zero when the line passes
/// through the triangle. (The distance to a line is the distance of the projections onto the
/// plane across it.)
fn line_triangle_distance(q: &Flat) -> Real {
    let cross = |a: (Real, Real), b: (Real, Real)| a.0 * b.1 - a.1 * b.0;
    let sub = |a: (Real, Real), b: (Real, Real)| (a.0 - b.0, a.1 - b.1);
    // Inside: the origin on the same side of all three edges of a triangle with area.
    let s: [Real; 3] = std::array::from_fn(|k| cross(sub(q[(k + 1) % 3], q[k]), (-q[k].0, -q[k].1)));
    let area = cross(sub(q[1], q[0]), sub(q[2], q[0]));
    if area.abs() > 1e-18 && (s.iter().all(|&v| v >= 0.0) || s.iter().all(|&v| v <= 0.0)) {
        return 0.0;
    }
    (0..3)
        .map(|k| {
            let (a, b) = (q[k], q[(k + 1) % 3]);
            let e = sub(b, a);
            let l2 = e.0 * e.0 + e.1 * e.1;
            let t = if l2 > 0.0 { (-(a.0 * e.0 + a.1 * e.1) / l2).clamp(0.0, 1.0) } else { 0.0 };
            (a.0 + e.0 * t).hypot(a.1 + e.1 * t)
        })
        .fold(Real::INFINITY, Real::min)
}

/// How far the ray from the origin along the unit `d` runs before it meets a projected
/// triangle's edge (infinite when it meets none).
fn ray_hit(tris: &[Flat], d: (Real, Real)) -> Real {
    let mut best = Real::INFINITY;
    for q in tris {
        for k in 0..3 {
            let (a, b) = (q[k], q[(k + 1) % 3]);
            let e = (b.0 - a.0, b.1 - a.1);
            // Solve t·d = a + s·e.
            let den = d.0 * (-e.1) - d.1 * (-e.0);
            if den.abs() < 1e-18 {
                continue;
            }
            let t = (a.0 * (-e.1) - a.1 * (-e.0)) / den;
            let s = (d.0 * a.1 - d.1 * a.0) / den;
            if t > 0.0 && (0.0..=1.0).contains(&s) {
                best = best.min(t);
            }
        }
    }
    best
}

/// Proposes internal grasps ([`GraspKind::Internal`]: the fingers enter a bore closed and
/// spread against its wall) for `mesh` and `gripper`: along each of the part's principal axes
/// whose line through the centre of mass passes through no face (a ring, a flange, a tube, a nut),
/// from either side, where the fingers at the gripper's smallest opening fit inside the bore
/// with the margin and [`BORE_ROOM`] to spare and reach its wall when they spread. The
/// fingertips go to the middle of the bore's wall along the axis (no deeper than the fingers
/// reach from its near end); the jaws turn about the axis over the longest run of directions,
/// within half a turn, in which both spread fingers meet a face (all of it in a round bore).
/// `(tip, reach)` are the fingertips' height above the TCP and the fingers' length
/// ([`finger_reach`]).
///
/// # Errors
/// A mesh without area; no bore that takes the fingers.
fn propose_internal_kgfs(
    mesh: &Mesh,
    gripper: &Gripper,
    o: &ProposeOptions,
    (tip, reach): (Real, Real),
) -> Result<GraspsFile> {
    let Principal { axes, .. } = principal(mesh, o.symmetry)?;
    // The bore's axis through the centre of mass (exact, not the samples' centroid: a ring's
    // lies on its axis).
    let c = centre_of_mass(mesh);
    let s0 = gripper.opening[0];
    // The fingers' reach across the approach: at the smallest opening, the farthest corner
    // from the TCP's axis; fully open, how far along x they spread.
    let closed = finger_corners(gripper, s0).iter().map(|p| p.coords.xy().norm()).fold(0.0, Real::max);
    let spread = finger_corners(gripper, gripper.opening[1]).iter().map(|p| p.x.abs()).fold(0.0, Real::max);
    let names = ["longest", "middle", "shortest"];
    let mut grasps = Vec::new();
    let mut widest: Real = 0.0;
    for i in [2usize, 1, 0] {
        let a = axes[i];
        let (u, w) = (axes[(i + 1) % 3], axes[(i + 2) % 3]);
        let tris: Vec<Flat> = (0..mesh.faces().len())
            .map(|f| {
                mesh.triangle(f).map(|p| {
                    let d = p - c;
                    (d.dot(&u), d.dot(&w))
                })
            })
            .collect();
        let d: Vec<Real> = tris.iter().map(line_triangle_distance).collect();
        let radius = d.iter().copied().fold(Real::INFINITY, Real::min);
        if !(radius.is_finite() && radius > 0.0) {
            continue;
        }
        widest = widest.max(radius);
        if closed + gripper.margin + BORE_ROOM > radius || spread < radius {
            continue;
        }
        // The wall: the faces within 5 % (at least 0.3 mm) of the bore's radius; its extent
        // along the axis.
        let near = radius + (0.05 * radius).max(3e-4);
        let (lo, hi) = d.iter().enumerate().filter(|(_, &x)| x <= near).fold(
            (Real::INFINITY, Real::NEG_INFINITY),
            |(lo, hi), (f, _)| {
                mesh.triangle(f).iter().fold((lo, hi), |(lo, hi), p| {
                    let t = (p - c).dot(&a);
                    (lo.min(t), hi.max(t))
                })
            },
        );
        if !(hi > lo) {
            continue;
        }
        // The directions the jaws can spread along: both fingers meet a face within their
        // reach (a round bore: every direction; a slot, a U-channel, a ring with a gap: some).
        let step = std::f64::consts::PI / TURN_STEPS as Real;
        let hits: Vec<Real> = (0..2 * TURN_STEPS)
            .map(|k| {
                let t = step * k as Real;
                ray_hit(&tris, (t.cos(), t.sin()))
            })
            .collect();
        for sign in [1.0, -1.0] {
            let z = a * sign;
            // Along z the wall runs from `near_end` to `far_end`.
            let (near_end, far_end) = if sign > 0.0 { (lo, hi) } else { (-hi, -lo) };
            let depth = (0.5 * (near_end + far_end)).min(near_end + reach - 2.0 * gripper.margin);
            if depth <= near_end {
                continue;
            }
            // The frame's x is u and its y = z × u, which is w (the axes are right-handed)
            // or −w when z = −a: the turn by k steps spreads along direction k or −k.
            let grips: Vec<bool> = (0..TURN_STEPS)
                .map(|k| {
                    let j = if sign > 0.0 { k } else { (2 * TURN_STEPS - k) % (2 * TURN_STEPS) };
                    hits[j] <= spread && hits[(j + TURN_STEPS) % (2 * TURN_STEPS)] <= spread
                })
                .collect();
            let Some((start, len)) = longest_cyclic_run(&grips) else { continue };
            let turn = if len == TURN_STEPS {
                dof(DofKind::Rotation, [0.0, 0.0, 1.0], 0.0, step * (TURN_STEPS - 1) as Real, step)
            } else {
                let first = start as Real * step;
                let first = if start + len > TURN_STEPS { first - std::f64::consts::PI } else { first };
                dof(DofKind::Rotation, [0.0, 0.0, 1.0], round6(first), round6(first + step * (len - 1) as Real), step)
            };
            let tcp = c + z * (depth - tip);
            let x = u;
            let y = z.cross(&x);
            let rot = UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, z]));
            let (r, p, yaw) = rot.euler_angles();
            grasps.push(KgfFile {
                name: Some(format!(
                    "inside the {:.1} mm bore along the {} axis ({}){}",
                    2e3 * radius,
                    names[i],
                    if sign > 0.0 { "+" } else { "-" },
                    if len == TURN_STEPS {
                        String::new()
                    } else {
                        format!(", spreading over {:.0}° of the half turn", (len as Real * step).to_degrees())
                    }
                )),
                position: [round6(tcp.x), round6(tcp.y), round6(tcp.z)],
                rpy: [round6(r), round6(p), round6(yaw)],
                opening: s0,
                priority: (2 - i) as i32,
                dofs: vec![turn],
            });
        }
    }
    if grasps.is_empty() {
        return Err(GraspError::invalid(
            "part",
            if widest > 0.0 {
                format!(
                    "no bore takes the fingers: the widest along a principal axis through the centre of mass is {:.1} mm \
                     across; closed, the fingers need {:.1} mm with the margin and {:.1} mm of room, and spread, \
                     they reach {:.1} mm",
                    2e3 * widest,
                    2e3 * (closed + gripper.margin + BORE_ROOM),
                    1e3 * BORE_ROOM,
                    2e3 * spread
                )
            } else {
                "no bore takes the fingers: no principal axis through the centre of mass passes through the part without \
                 meeting a face"
                    .to_string()
            },
        ));
    }
    Ok(GraspsFile { part: None, grasps })
}

/// Most suction frames proposed.
const MAX_SUCTION_FRAMES: usize = 24;

/// The surface under a lip point turns from the lip's plane by at most this (cos 35°): a
/// bellows cup seals on a pipe whose sag over the lip is within the flatness, not on the
/// edge of a wall.
const MIN_LIP_COS: Real = 0.819;

/// A suction frame's axes on a face with outward normal `n`: z into the face, x any direction
/// across it (the cup is round), y = z × x.
fn suction_axes(n: &Vector3) -> [Vector3; 3] {
    let z = -n;
    let x = z.cross(&if z.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }).normalize();
    [x, z.cross(&x), z]
}

/// The centre of mass of a closed mesh (of its solid, uniform density), or of its surface
/// when it encloses no volume.
fn centre_of_mass(mesh: &Mesh) -> Point3 {
    if let Some((_, c)) = mesh.volume_and_centroid() {
        return c;
    }
    let (mut area, mut sum) = (0.0, Vector3::zeros());
    for i in 0..mesh.faces().len() {
        let [a, b, c] = mesh.triangle(i);
        let w = mesh.face_area(i);
        area += w;
        sum += (a.coords + b.coords + c.coords) * (w / 3.0);
    }
    Point3::from(sum / area.max(1e-300))
}

/// Proposes key grasp frames for `mesh` (part frame, metres) and a suction `gripper`: see the
/// module's docs. Each frame's z is the approach (into the face), its origin on the face; a
/// round cup needs no turn, and each frame slides across its face by up to 60 % of the lip's
/// radius either way (the planner's seal check decides where it still seals).
///
/// # Errors
/// A gripper without a seal; a mesh without area; no face where the lip lies flat.
pub fn propose_suction_kgfs(mesh: &Mesh, gripper: &Gripper) -> Result<GraspsFile> {
    let Some(seal) = gripper.seal else {
        return Err(GraspError::invalid("gripper", "a suction gripper needs a seal (`[seal]`)"));
    };
    let Seal { radius, flatness } = seal;
    // A sample per (radius / 10)² of surface: a lip point over the face has one within 1.5 of
    // that spacing across the lip's normal but for a chance of exp(−1.5² π) ≈ 1e-3, and a lip
    // overhanging an edge by more than 15 % of its radius finds none.
    let n = ((mesh.area() / (0.1 * radius).powi(2)).ceil() as usize).clamp(4000, 100_000);
    let samples = mesh.sample_surface(n, 11).map_err(|e| GraspError::invalid("part's mesh", e.to_string()))?;
    let (pts, nrm) = (samples.points(), samples.normals());
    let spacing = (mesh.area() / n as Real).sqrt();
    // A lip point is over the face when a sample lies within 1.5 spacings of it across the
    // lip's normal and within the flatness along it (a curved face sags away from the lip's
    // plane). Samples bucketed by a cell that holds both reaches.
    let reach = 1.5 * spacing;
    let cell = reach + flatness;
    let key = |p: &Point3| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64, (p.z / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64, i64), Vec<u32>> = std::collections::HashMap::new();
    for (i, p) in pts.iter().enumerate() {
        grid.entry(key(p)).or_default().push(i as u32);
    }
    let face_near = |q: &Point3, n: &Vector3| {
        let k = key(q);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&(k.0 + dx, k.1 + dy, k.2 + dz)) else { continue };
                    for &i in list {
                        let (s, m) = (pts[i as usize], nrm[i as usize]);
                        let d = s - q;
                        let along = n.dot(&d);
                        if along.abs() <= flatness && (d - n * along).norm() <= reach && m.dot(n) >= MIN_LIP_COS {
                            return true;
                        }
                    }
                }
            }
        }
        false
    };
    // The face must reach past the lip by the margin (the localisation's error), as planning
    // checks it.
    let lip = crate::plan::lip_points(&Seal { radius: radius + gripper.margin, flatness });
    // The gripper as planned: grown, standing back; a coarser sample of the part inside it is
    // the part in its own way.
    let standoff = gripper.standoff();
    let grown = gripper.grown();
    let solids: Vec<(crate::gripper::GripperPart, binpick_core::Pose)> = grown
        .parts
        .iter()
        .map(|p| {
            let pose = standoff * p.pose;
            (p.clone(), pose.inverse())
        })
        .collect();
    let coarse: Vec<Point3> = pts.iter().step_by((pts.len() / 6000).max(1)).copied().collect();
    let com = centre_of_mass(mesh);
    // Candidates: a stride through the samples, each with its normal either way (a mesh's
    // winding may be inward; the part then lies above the face and is in the way).
    let stride = (pts.len() / 1500).max(1);
    let mut found: Vec<(Real, Point3, Vector3)> = Vec::new();
    for i in (0..pts.len()).step_by(stride) {
        for sign in [1.0, -1.0] {
            let (c, n) = (pts[i], nrm[i] * sign);
            // The TCP frame: z into the face.
            let [x, y, z] = suction_axes(&n);
            let to_tcp = |p: &Point3| {
                let d = p - c;
                Point3::new(d.dot(&x), d.dot(&y), d.dot(&z))
            };
            let from_tcp = |p: &Point3| c + x * p.x + y * p.y + z * p.z;
            if !lip.iter().all(|q| face_near(&from_tcp(q), &n)) {
                continue;
            }
            let blocked = coarse.iter().any(|p| {
                let q = to_tcp(p);
                solids.iter().any(|(part, inv)| part.contains(&(inv * q)))
            });
            if blocked {
                continue;
            }
            let arm = (com - c).cross(&n).norm();
            found.push((arm, c, n));
        }
    }
    if found.is_empty() {
        return Err(GraspError::invalid(
            "part",
            format!(
                "no face where a {:.1} mm lip ({:.1} mm with the {:.1} mm margin) lies within {:.1} mm of flat",
                2e3 * radius,
                2e3 * (radius + gripper.margin),
                1e3 * gripper.margin,
                1e3 * flatness
            ),
        ));
    }
    found.sort_by(|a, b| a.0.total_cmp(&b.0));
    // One per face direction (normals within 25°) before a second on any; frames of one
    // direction at least a lip's diameter apart.
    let mut chosen: Vec<(Real, Point3, Vector3)> = Vec::new();
    let same = |a: &Vector3, b: &Vector3| a.dot(b) >= 25f64.to_radians().cos();
    for round in 0..4 {
        for f in &found {
            if chosen.len() >= MAX_SUCTION_FRAMES {
                break;
            }
            let same_dir = chosen.iter().filter(|g| same(&g.2, &f.2)).count();
            let close = chosen.iter().any(|g| same(&g.2, &f.2) && (g.1 - f.1).norm() < 2.0 * radius);
            if same_dir == round && !close {
                chosen.push(*f);
            }
        }
    }
    let slide = round6(0.6 * radius);
    let grasps = chosen
        .iter()
        .enumerate()
        .map(|(k, (arm, c, n))| {
            let rot = UnitQuaternion::from_matrix(&Matrix3::from_columns(&suction_axes(n)));
            let (r, p, w) = rot.euler_angles();
            KgfFile {
                name: Some(format!(
                    "suction on the face towards ({:+.2}, {:+.2}, {:+.2}), {:.1} mm from the centre of mass",
                    n.x,
                    n.y,
                    n.z,
                    arm * 1e3
                )),
                position: [round6(c.x), round6(c.y), round6(c.z)],
                rpy: [round6(r), round6(p), round6(w)],
                opening: 0.0,
                priority: k as i32,
                // A slide across the face, either way, by 60 % of the lip's radius: room to
                // step off a neighbour's edge or a hole that the scan shows under the lip.
                dofs: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
                    .map(|axis| dof(DofKind::Translation, axis, -slide, slide, slide / 2.0))
                    .to_vec(),
            }
        })
        .collect();
    Ok(GraspsFile { part: None, grasps })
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

    #[test]
    fn a_suction_cup_goes_on_flat_faces_near_the_centre() {
        let cup = Gripper::sample_suction();
        // A 60 x 30 x 8 mm box: every face but the 8 mm-wide ends and sides (the 10 mm lip
        // and the margin overhang them) takes the cup, first at the middles of the two large
        // faces.
        let block = Mesh::cuboid(Vector3::new(0.03, 0.015, 0.004));
        let f = propose_kgfs(&block, &cup, &ProposeOptions::default()).unwrap();
        let kgfs = f.clone().into_kgfs(&cup).unwrap();
        assert!(kgfs.len() >= 6, "{}", kgfs.len());
        for k in &kgfs[..2] {
            let z = k.base.rotation * Vector3::z();
            let c = k.base.translation.vector;
            assert!(z.z.abs() > 0.999 && (c.z.abs() - 0.004).abs() < 1e-6 && c.xy().norm() < 3e-3, "{z:?} {c:?}");
            // Approach into the face: z points at the box's inside.
            assert!(z.dot(&c) < 0.0);
        }
        for k in &kgfs {
            let (z, c) = (k.base.rotation * Vector3::z(), k.base.translation.vector);
            assert!(z.z.abs() > 0.999, "no frame on the 8 mm ends and sides: {z:?} at {c:?}");
            // The lip, grown by the 1.5 mm margin, inside the face: 6.5 mm from each edge, less
            // the 15 % overhang allowed.
            assert!(c.x.abs() <= 0.03 - 0.0055 && c.y.abs() <= 0.015 - 0.0055, "{c:?}");
        }
        // A 15 x 30 x 14 mm box: all six faces take it, the first six frames one on each.
        let bar = Mesh::cuboid(Vector3::new(0.0075, 0.015, 0.007));
        let faces = propose_kgfs(&bar, &cup, &ProposeOptions::default()).unwrap().into_kgfs(&cup).unwrap();
        let dirs: Vec<Vector3> = faces[..6].iter().map(|k| k.base.rotation * Vector3::z()).collect();
        for (i, a) in dirs.iter().enumerate() {
            assert!(a.amax() > 0.999 && dirs[..i].iter().all(|b| a.dot(b) < 0.5), "{dirs:?}");
        }
        // A 8 mm rod: no face takes a 10 mm lip.
        let rod = cylinder(0.004, 0.03, 48);
        assert!(propose_kgfs(&rod, &cup, &ProposeOptions::default()).unwrap_err().to_string().contains("lip"));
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
