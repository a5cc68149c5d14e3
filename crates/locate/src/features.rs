//! Dipole (oriented point pair) and tripole (point triangle) features.
//!
//! A dipole `(p_u, n_u), (p_v, n_v)` has four invariants under rigid motion (the paper's
//! Fig. 1): the distance `d`, the angles `α` and `β` of the two normals to the unit vector
//! `e` from `p_u` to `p_v`, and the dihedral angle `δ` between the planes spanned by `e` and
//! each normal, signed about `e`. Each dipole also defines a frame (origin `p_u`, x along `e`,
//! y along `n_u`'s part orthogonal to `e`), so that two dipoles with equal invariants give the
//! motion that maps one onto the other. A tripole's invariants are its three side lengths in
//! a canonical (sorted) order; its frame comes from the sorted vertices.

use binpick_core::{Matrix3, Point3, Pose, Real, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The four invariants of a dipole, radians and metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DipoleInvariants {
    /// Distance between the points.
    pub d: Real,
    /// Angle between `n_u` and the direction from `p_u` to `p_v`, in [0, π].
    pub alpha: Real,
    /// Angle between `n_v` and the same direction, in [0, π].
    pub beta: Real,
    /// Signed dihedral angle from `n_u` to `n_v` about that direction, in (−π, π].
    pub delta: Real,
}

/// The invariants of the dipole; `None` when the points coincide.
#[inline]
pub fn dipole_invariants(pu: &Point3, nu: &Vector3, pv: &Point3, nv: &Vector3) -> Option<DipoleInvariants> {
    let e = pv - pu;
    let d = e.norm();
    if !(d > 1e-12) {
        return None;
    }
    let x = e / d;
    let cu = nu.dot(&x).clamp(-1.0, 1.0);
    let cv = nv.dot(&x).clamp(-1.0, 1.0);
    let a = nu - x * cu;
    let b = nv - x * cv;
    let delta = x.dot(&a.cross(&b)).atan2(a.dot(&b));
    Some(DipoleInvariants { d, alpha: cu.acos(), beta: cv.acos(), delta })
}

/// The frame of a dipole: origin `p_u`, x from `p_u` to `p_v`, y along `n_u` made orthogonal
/// to x (or along `n_v` when `n_u` is parallel to x). `None` when it is degenerate.
#[inline]
pub fn dipole_frame(pu: &Point3, nu: &Vector3, pv: &Point3, nv: &Vector3) -> Option<Pose> {
    let x = (pv - pu).try_normalize(1e-12)?;
    let y = (nu - x * nu.dot(&x)).try_normalize(0.05).or_else(|| (nv - x * nv.dot(&x)).try_normalize(0.05))?;
    let z = x.cross(&y);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Some(Pose::from_parts(Translation3::from(pu.coords), UnitQuaternion::from_rotation_matrix(&r)))
}

/// Quantisation of dipole invariants into the cells of a dense 4D relation table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DipoleGrid {
    /// Width of a distance cell, metres.
    pub d_step: Real,
    /// Width of an angle cell, radians.
    pub angle_step: Real,
    /// Number of distance cells (distances beyond fall into none).
    pub d_cells: u32,
    /// Number of cells over [0, π].
    pub a_cells: u32,
    /// Number of cells over (−π, π].
    pub delta_cells: u32,
}

impl DipoleGrid {
    /// A grid for distances up to `max_d` in steps of `d_step` and angles in steps of
    /// `angle_step`.
    pub fn new(d_step: Real, max_d: Real, angle_step: Real) -> Self {
        let a_cells = (std::f64::consts::PI / angle_step).ceil().max(1.0) as u32;
        let delta_cells = (std::f64::consts::TAU / angle_step).ceil().max(1.0) as u32;
        let d_cells = (max_d / d_step).floor() as u32 + 1;
        Self { d_step, angle_step, d_cells, a_cells, delta_cells }
    }

    /// The number of cells.
    pub fn len(&self) -> usize {
        self.d_cells as usize * self.a_cells as usize * self.a_cells as usize * self.delta_cells as usize
    }

    /// Whether the grid has no cells (never true for a grid made by [`Self::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cell of the invariants; `None` beyond the largest distance.
    #[inline]
    pub fn cell(&self, f: &DipoleInvariants) -> Option<u32> {
        let kd = (f.d / self.d_step) as u32;
        if kd >= self.d_cells {
            return None;
        }
        let q = |v: Real, cells: u32| ((v / self.angle_step) as u32).min(cells - 1);
        let ka = q(f.alpha, self.a_cells);
        let kb = q(f.beta, self.a_cells);
        let kdel = q(f.delta + std::f64::consts::PI, self.delta_cells);
        Some(((kd * self.a_cells + ka) * self.a_cells + kb) * self.delta_cells + kdel)
    }
}

/// A tripole's vertices in canonical order and its three side lengths: the vertices are
/// ordered so that the sides opposite them are sorted descending (`s[0] ≥ s[1] ≥ s[2]`,
/// `s[k]` the side opposite vertex k). `None` for a degenerate (near-collinear) triangle.
#[inline]
pub fn tripole_canonical(p: [Point3; 3]) -> Option<([Point3; 3], [Real; 3])> {
    let side = |i: usize| (p[(i + 1) % 3] - p[(i + 2) % 3]).norm();
    let mut idx = [0usize, 1, 2];
    let s = [side(0), side(1), side(2)];
    idx.sort_by(|&a, &b| s[b].total_cmp(&s[a]));
    let q = [p[idx[0]], p[idx[1]], p[idx[2]]];
    let sides = [s[idx[0]], s[idx[1]], s[idx[2]]];
    // Reject slivers: the height on the longest side must be a fair share of it.
    let area2 = (q[1] - q[0]).cross(&(q[2] - q[0])).norm();
    if !(area2 > 0.1 * sides[0] * sides[0]) {
        return None;
    }
    Some((q, sides))
}

/// The frame of a canonical tripole: origin at its first vertex, x towards the second, z
/// along the triangle's normal.
#[inline]
pub fn tripole_frame(q: &[Point3; 3]) -> Option<Pose> {
    let x = (q[1] - q[0]).try_normalize(1e-12)?;
    let z = x.cross(&(q[2] - q[0])).try_normalize(1e-12)?;
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Some(Pose::from_parts(Translation3::from(q[0].coords), UnitQuaternion::from_rotation_matrix(&r)))
}

/// Quantisation of tripole side lengths into a dense 3D table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TripoleGrid {
    /// Width of a cell, metres.
    pub step: Real,
    /// Cells per side length.
    pub cells: u32,
}

impl TripoleGrid {
    /// The number of cells.
    pub fn len(&self) -> usize {
        (self.cells as usize).pow(3)
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.cells == 0
    }

    /// The cell of sorted side lengths; `None` beyond the largest.
    #[inline]
    pub fn cell(&self, s: &[Real; 3]) -> Option<u32> {
        let k = |v: Real| (v / self.step) as u32;
        let (a, b, c) = (k(s[0]), k(s[1]), k(s[2]));
        if a >= self.cells {
            return None;
        }
        Some((a * self.cells + b) * self.cells + c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rand_pose(k: Real) -> Pose {
        Pose::from_parts(
            Translation3::new(0.1 * k, -0.3, 0.7 + k),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.3 * k, -1.1, 0.4 + k)),
        )
    }

    #[test]
    fn invariants_are_invariant_and_frames_map_dipoles() {
        let (pu, nu) = (Point3::new(0.01, 0.02, 0.0), Vector3::new(0.2, 0.1, 1.0).normalize());
        let (pv, nv) = (Point3::new(0.05, -0.01, 0.02), Vector3::new(-0.5, 0.3, 0.8).normalize());
        let f0 = dipole_invariants(&pu, &nu, &pv, &nv).unwrap();
        for k in 0..5 {
            let t = rand_pose(k as Real * 0.37);
            let f = dipole_invariants(&(t * pu), &(t * nu), &(t * pv), &(t * nv)).unwrap();
            assert!((f.d - f0.d).abs() < 1e-12 && (f.alpha - f0.alpha).abs() < 1e-12);
            assert!((f.beta - f0.beta).abs() < 1e-12 && (f.delta - f0.delta).abs() < 1e-12);
            // The motion from the frames recovers t exactly.
            let fm = dipole_frame(&pu, &nu, &pv, &nv).unwrap();
            let fs = dipole_frame(&(t * pu), &(t * nu), &(t * pv), &(t * nv)).unwrap();
            let est = fs * fm.inverse();
            assert!((est.translation.vector - t.translation.vector).norm() < 1e-12);
            assert!(est.rotation.angle_to(&t.rotation) < 1e-9);
        }
        // Mirroring flips the sign of δ (the invariants tell a part from its mirror image).
        let m = |p: Vector3| Vector3::new(-p.x, p.y, p.z);
        let fm = dipole_invariants(&Point3::from(m(pu.coords)), &m(nu), &Point3::from(m(pv.coords)), &m(nv)).unwrap();
        assert!((fm.delta + f0.delta).abs() < 1e-12);
        assert!(dipole_invariants(&pu, &nu, &pu, &nv).is_none());
    }

    #[test]
    fn tripoles_are_canonical_under_permutation_and_motion() {
        let p = [Point3::new(0.0, 0.0, 0.0), Point3::new(0.05, 0.0, 0.0), Point3::new(0.012, 0.03, 0.0)];
        let (q0, s0) = tripole_canonical(p).unwrap();
        let t = rand_pose(0.5);
        let (q1, s1) = tripole_canonical([t * p[2], t * p[0], t * p[1]]).unwrap();
        for k in 0..3 {
            assert!((s0[k] - s1[k]).abs() < 1e-12);
        }
        assert!(s0[0] >= s0[1] && s0[1] >= s0[2]);
        let est = tripole_frame(&q1).unwrap() * tripole_frame(&q0).unwrap().inverse();
        assert!((est.translation.vector - t.translation.vector).norm() < 1e-12);
        assert!(tripole_canonical([p[0], p[1], Point3::new(0.1, 1e-6, 0.0)]).is_none());
    }

    #[test]
    fn grid_cells_are_in_range() {
        let g = DipoleGrid::new(0.003, 0.07, 12f64.to_radians());
        let f = DipoleInvariants { d: 0.07, alpha: std::f64::consts::PI, beta: 0.0, delta: std::f64::consts::PI };
        assert!((g.cell(&f).unwrap() as usize) < g.len());
        assert!(g.cell(&DipoleInvariants { d: 0.08, ..f }).is_none());
    }
}
