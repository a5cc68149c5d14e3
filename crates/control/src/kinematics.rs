//! Serial chains: forward kinematics, the geometric Jacobian, damped-least-squares IK.
//!
//! A chain is a base transform, then for each joint a fixed transform to the joint's frame,
//! the joint's motion (rotation about or translation along its unit axis, plus an offset),
//! and finally a tool transform to the flange. A standard DH link `(θ, d, a, α)` is the joint
//! `Rz(q + offset)` followed by the fixed `Tz(d)·Tx(a)·Rx(α)`, which is the next joint's
//! fixed transform — DH tables and URDF files build the same structure.
//!
//! The Jacobian maps joint rates to the flange's linear velocity (rows 0–2) and angular
//! velocity (rows 3–5), both in the base frame (Corke's `jacob0`).
//!
//! IK: Levenberg-style damped least squares, `Δq = Jᵀ(JJᵀ + λ²I)⁻¹ e` with the error `e` =
//! (position error, axis-angle of `R_goal·Rᵀ`) and λ fading with the error, each step clamped
//! to the joint limits;
//! restarts from seeded joint vectors within the limits until one converges.

use binpick_core::{Pose, Real, Translation3, UnitQuaternion, Vector3};

use crate::error::{ControlError, Result};

type Matrix6 = binpick_core::nalgebra::Matrix6<Real>;
type Vector6 = binpick_core::nalgebra::Vector6<Real>;
/// A 6 x n Jacobian.
pub type Jacobian = binpick_core::nalgebra::Matrix6xX<Real>;

/// Revolute or prismatic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, radians.
    Revolute,
    /// Translation along the axis, metres.
    Prismatic,
}

/// One joint of a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Its name.
    pub name: String,
    /// The fixed transform from the previous joint's moving frame (or the base) to this one.
    pub origin: Pose,
    /// Unit axis in this joint's frame.
    pub axis: Vector3,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Added to the joint value.
    pub offset: Real,
    /// Lower and upper limit of the joint value.
    pub limits: [Real; 2],
}

impl Joint {
    /// The joint's motion at value `q`.
    #[inline]
    pub fn motion(&self, q: Real) -> Pose {
        let v = q + self.offset;
        match self.kind {
            JointKind::Revolute => {
                Pose::from_parts(Translation3::identity(), UnitQuaternion::from_scaled_axis(self.axis * v))
            }
            JointKind::Prismatic => Pose::from_parts(Translation3::from(self.axis * v), UnitQuaternion::identity()),
        }
    }
}

/// A standard Denavit–Hartenberg link (revolute).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhLink {
    /// Offset along the previous z, metres.
    pub d: Real,
    /// Length along the new x, metres.
    pub a: Real,
    /// Twist about the new x, radians.
    pub alpha: Real,
    /// Joint angle offset, radians.
    pub offset: Real,
    /// Joint limits, radians.
    pub limits: [Real; 2],
}

/// A serial chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// Its name.
    pub name: String,
    /// Base transform (world → first joint's frame).
    pub base: Pose,
    /// The joints, base to tip.
    pub joints: Vec<Joint>,
    /// The transform from the last joint's moving frame to the flange.
    pub tool: Pose,
}

fn dh_fixed(l: &DhLink) -> Pose {
    Pose::from_parts(Translation3::new(0.0, 0.0, l.d), UnitQuaternion::identity())
        * Pose::from_parts(
            Translation3::new(l.a, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), l.alpha),
        )
}

impl Chain {
    /// A chain from a standard DH table: joint i is `Rz(q_i + offset_i)` then
    /// `Tz(d_i)·Tx(a_i)·Rx(α_i)`.
    pub fn from_dh(name: &str, links: &[DhLink]) -> Chain {
        let mut joints = Vec::with_capacity(links.len());
        let mut origin = Pose::identity();
        for (i, l) in links.iter().enumerate() {
            joints.push(Joint {
                name: format!("q{}", i + 1),
                origin,
                axis: Vector3::z(),
                kind: JointKind::Revolute,
                offset: l.offset,
                limits: l.limits,
            });
            origin = dh_fixed(l);
        }
        Chain { name: name.into(), base: Pose::identity(), joints, tool: origin }
    }

    /// The Unimation Puma 560 with the standard DH parameters of Corke's Robotics Toolbox
    /// (`models.DH.Puma560`: the base height is in `d1`), the arm of the servoing paper.
    pub fn puma560() -> Chain {
        let deg = std::f64::consts::PI / 180.0;
        let half_pi = std::f64::consts::FRAC_PI_2;
        let l = |d: Real, a: Real, alpha: Real, lo: Real, hi: Real| DhLink {
            d,
            a,
            alpha,
            offset: 0.0,
            limits: [lo * deg, hi * deg],
        };
        Chain::from_dh(
            "puma560",
            &[
                l(0.67183, 0.0, half_pi, -160.0, 160.0),
                l(0.0, 0.4318, 0.0, -45.0, 225.0),
                l(0.15005, 0.0203, -half_pi, -225.0, 45.0),
                l(0.4318, 0.0, half_pi, -110.0, 170.0),
                l(0.0, 0.0, -half_pi, -100.0, 100.0),
                l(0.0, 0.0, 0.0, -266.0, 266.0),
            ],
        )
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    fn check(&self, q: &[Real], what: &'static str) -> Result<()> {
        if q.len() != self.joints.len() {
            return Err(ControlError::JointCount { what, expected: self.joints.len(), got: q.len() });
        }
        if q.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::NonFinite { what });
        }
        Ok(())
    }

    /// `T_base_flange` (base transform included).
    ///
    /// # Errors
    /// A joint vector of the wrong length or with NaN.
    pub fn fk(&self, q: &[Real]) -> Result<Pose> {
        self.check(q, "forward kinematics")?;
        let mut t = self.base;
        for (j, &v) in self.joints.iter().zip(q) {
            t = t * j.origin * j.motion(v);
        }
        Ok(t * self.tool)
    }

    /// The base-frame geometric Jacobian of the flange (linear velocity rows 0–2, angular
    /// velocity rows 3–5).
    ///
    /// # Errors
    /// As [`Self::fk`].
    pub fn jacobian(&self, q: &[Real]) -> Result<Jacobian> {
        self.check(q, "jacobian")?;
        let mut frames = Vec::with_capacity(q.len());
        let mut t = self.base;
        for (j, &v) in self.joints.iter().zip(q) {
            let at = t * j.origin;
            frames.push((at.translation.vector, at.rotation * j.axis, j.kind));
            t = at * j.motion(v);
        }
        let p_end = (t * self.tool).translation.vector;
        let mut jac = Jacobian::zeros(q.len());
        for (k, (o, z, kind)) in frames.into_iter().enumerate() {
            let (lin, ang) = match kind {
                JointKind::Revolute => (z.cross(&(p_end - o)), z),
                JointKind::Prismatic => (z, Vector3::zeros()),
            };
            for r in 0..3 {
                jac[(r, k)] = lin[r];
                jac[(r + 3, k)] = ang[r];
            }
        }
        Ok(jac)
    }

    /// Whether `q` lies within the joint limits.
    pub fn within_limits(&self, q: &[Real]) -> bool {
        q.len() == self.joints.len() && self.joints.iter().zip(q).all(|(j, &v)| v >= j.limits[0] && v <= j.limits[1])
    }

    /// Damped-least-squares inverse kinematics for the flange pose `goal` (base frame),
    /// starting from `seed` (or the middle of the limits) and then from seeded random joint
    /// vectors.
    ///
    /// # Errors
    /// [`ControlError::Unreachable`] when no start converges within the limits; a bad seed.
    pub fn ik(&self, goal: &Pose, seed: Option<&[Real]>, o: &IkOptions) -> Result<IkSolution> {
        if !goal.to_homogeneous().iter().all(|v| v.is_finite()) {
            return Err(ControlError::NonFinite { what: "inverse-kinematics goal" });
        }
        if let Some(s) = seed {
            self.check(s, "inverse-kinematics seed")?;
        }
        let n = self.joints.len();
        let mid: Vec<Real> = self.joints.iter().map(|j| 0.5 * (j.limits[0] + j.limits[1])).collect();
        let mut rng = o.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let mut next = move || {
            // xorshift64*: a seeded, dependency-free generator for the restarts.
            rng ^= rng >> 12;
            rng ^= rng << 25;
            rng ^= rng >> 27;
            (rng.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as Real / (1u64 << 53) as Real
        };
        let mut best: Option<(Real, Real, Vec<Real>)> = None;
        for attempt in 0..o.restarts.max(1) {
            let mut q: Vec<Real> = match (attempt, seed) {
                (0, Some(s)) => s.iter().zip(&self.joints).map(|(&v, j)| v.clamp(j.limits[0], j.limits[1])).collect(),
                (0, None) => mid.clone(),
                _ => self.joints.iter().map(|j| j.limits[0] + (j.limits[1] - j.limits[0]) * next()).collect(),
            };
            for it in 0..o.iterations {
                let t = self.fk(&q)?;
                let e_p = goal.translation.vector - t.translation.vector;
                let e_r = (goal.rotation * t.rotation.inverse()).scaled_axis();
                if e_p.norm() < o.position_tolerance && e_r.norm() < o.orientation_tolerance {
                    return Ok(IkSolution {
                        q,
                        iterations: it,
                        attempts: attempt + 1,
                        position_error: e_p.norm(),
                        orientation_error: e_r.norm(),
                    });
                }
                let j = self.jacobian(&q)?;
                let e = Vector6::new(e_p.x, e_p.y, e_p.z, e_r.x, e_r.y, e_r.z);
                // The damping fades as the error does: full damping far away (and near
                // singularities), Gauss–Newton's quadratic convergence at the end.
                let lambda = o.damping * (e.norm() / 0.01).min(1.0);
                let a: Matrix6 = &j * j.transpose() + Matrix6::identity() * (lambda * lambda);
                let Some(chol) = a.cholesky() else { break };
                let dq = j.transpose() * chol.solve(&e);
                for (k, v) in q.iter_mut().enumerate().take(n) {
                    *v = (*v + dq[k]).clamp(self.joints[k].limits[0], self.joints[k].limits[1]);
                }
            }
            let t = self.fk(&q)?;
            let (ep, er) = (
                (goal.translation.vector - t.translation.vector).norm(),
                (goal.rotation * t.rotation.inverse()).angle(),
            );
            if best.as_ref().is_none_or(|b| ep + er * 0.1 < b.0 + b.1 * 0.1) {
                best = Some((ep, er, q));
            }
        }
        let (ep, er, _) = best.unwrap_or((Real::INFINITY, Real::INFINITY, Vec::new()));
        Err(ControlError::Unreachable { position_error: ep, orientation_error: er, attempts: o.restarts.max(1) })
    }
}

/// IK settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Iterations per start.
    pub iterations: usize,
    /// Starts (the seed first, then random joint vectors within the limits).
    pub restarts: usize,
    /// Damping λ.
    pub damping: Real,
    /// Position tolerance, metres.
    pub position_tolerance: Real,
    /// Orientation tolerance, radians.
    pub orientation_tolerance: Real,
    /// Seed of the restarts.
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            iterations: 200,
            restarts: 30,
            damping: 0.02,
            position_tolerance: 1e-9,
            orientation_tolerance: 1e-9,
            seed: 0,
        }
    }
}

/// An IK solution.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint values.
    pub q: Vec<Real>,
    /// Iterations of the converged start.
    pub iterations: usize,
    /// Starts used.
    pub attempts: usize,
    /// Final position error, metres.
    pub position_error: Real,
    /// Final orientation error, radians.
    pub orientation_error: Real,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_finite_differences() {
        let c = Chain::puma560();
        let q = [0.3, 0.9, -1.1, 0.4, 0.7, -0.2];
        let j = c.jacobian(&q).unwrap();
        let h = 1e-7;
        for k in 0..6 {
            let mut qp = q;
            qp[k] += h;
            let (a, b) = (c.fk(&q).unwrap(), c.fk(&qp).unwrap());
            let dv = (b.translation.vector - a.translation.vector) / h;
            let dw = (b.rotation * a.rotation.inverse()).scaled_axis() / h;
            for r in 0..3 {
                assert!((j[(r, k)] - dv[r]).abs() < 1e-5, "linear {r},{k}");
                assert!((j[(r + 3, k)] - dw[r]).abs() < 1e-5, "angular {r},{k}");
            }
        }
    }

    #[test]
    fn ik_round_trips_and_reports_unreachable_poses() {
        let c = Chain::puma560();
        let q = [0.2, 0.7, -0.9, 0.3, 0.6, 0.1];
        let goal = c.fk(&q).unwrap();
        let s = c.ik(&goal, None, &IkOptions::default()).unwrap();
        let back = c.fk(&s.q).unwrap();
        assert!((back.translation.vector - goal.translation.vector).norm() < 1e-9);
        assert!(back.rotation.angle_to(&goal.rotation) < 1e-8);
        assert!(c.within_limits(&s.q));
        let far = Pose::translation(3.0, 0.0, 0.5);
        assert!(matches!(
            c.ik(&far, None, &IkOptions { restarts: 3, ..Default::default() }),
            Err(ControlError::Unreachable { .. })
        ));
        assert!(c.fk(&[0.0; 5]).is_err());
        assert!(c.fk(&[0.0, 0.0, 0.0, 0.0, 0.0, Real::NAN]).is_err());
    }
}
