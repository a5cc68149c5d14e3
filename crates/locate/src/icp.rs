//! Point-to-plane ICP with a robust kernel and trimmed correspondences.
//!
//! Each iteration pairs every model point that faces the sensor (its normal towards the
//! origin of the camera frame) with its nearest scan point; pairs farther than the trim
//! distance, or whose normals disagree, are dropped; the rest give the linearised
//! point-to-plane system `Σ w (nᵀ(R p + t − s))²`, solved for a small motion about their
//! centroid with Huber weights `w`. The trim distance shrinks from `start_distance` to
//! `end_distance` (both in sample spacings) over the first half of the iterations (at most
//! six), so that a coarse hypothesis is pulled in before the fit tightens. Once it has, the
//! iterations stop when a step turns the part by less than 10⁻⁴ rad and moves it by less than
//! 0.5 % of the sample spacing: far below the sensor's noise.

use binpick_core::{Point3, Pose, Real, Translation3, UnitQuaternion, Vector3};

type Matrix6 = binpick_core::nalgebra::Matrix6<Real>;
type Vector6 = binpick_core::nalgebra::Vector6<Real>;
use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// ICP settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IcpOptions {
    /// Most iterations (default 25).
    pub iterations: usize,
    /// Trim distance of the first iteration, in sample spacings (default 2).
    pub start_distance: Real,
    /// Trim distance from mid-way on, in sample spacings (default 0.8).
    pub end_distance: Real,
    /// Huber threshold, in sample spacings (default 0.15).
    pub huber: Real,
    /// Smallest cosine between a model normal and its scan point's normal (default 0.7).
    pub min_normal_cos: Real,
    /// Weight of the point-to-point term beside the point-to-plane one: on a part seen mostly
    /// as planes facing the sensor (a flat gear's top face), only the outline holds the pose
    /// in the plane, and only point-to-point pairs feel the outline (default 0).
    pub point_weight: Real,
    /// Levenberg damping, relative to the number of pairs (default 0.01).
    pub damping: Real,
}

impl Default for IcpOptions {
    fn default() -> Self {
        Self {
            iterations: 25,
            start_distance: 2.0,
            end_distance: 0.8,
            huber: 0.15,
            min_normal_cos: 0.7,
            point_weight: 0.0,
            damping: 0.01,
        }
    }
}

/// The result of [`icp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpResult {
    /// The refined `T_cam_part`.
    pub pose: Pose,
    /// Root mean square point-to-plane residual of the last iteration's pairs, metres.
    pub rms: Real,
    /// Pairs in the last iteration.
    pub pairs: usize,
    /// Iterations run.
    pub iterations: usize,
}

/// Refines `init` by point-to-plane ICP (see the module docs). `spacing` scales the
/// distances.
#[allow(clippy::too_many_arguments)]
pub fn icp(
    model_points: &[Point3],
    model_normals: &[Vector3],
    tree: &ImmutableKdTree<Real, 3>,
    scan_points: &[Point3],
    scan_normals: &[Vector3],
    init: &Pose,
    spacing: Real,
    o: &IcpOptions,
) -> IcpResult {
    let mut pose = *init;
    let mut last = IcpResult { pose, rms: Real::INFINITY, pairs: 0, iterations: 0 };
    if scan_points.is_empty() {
        return last;
    }
    let huber = o.huber * spacing;
    let mut pairs: Vec<(Vector3, Vector3, Real, Vector3)> = Vec::with_capacity(model_points.len());
    for it in 0..o.iterations {
        let f = (it as Real / (o.iterations as Real / 2.0).clamp(1.0, 6.0)).min(1.0);
        let trim = spacing * (o.start_distance + (o.end_distance - o.start_distance) * f);
        let trim2 = trim * trim;
        let r = pose.rotation.to_rotation_matrix();
        let t = pose.translation.vector;
        pairs.clear();
        for (p, n) in model_points.iter().zip(model_normals) {
            let q = r * p.coords + t;
            let nq = r * n;
            if !crate::search::faces(&nq, &-q) {
                continue;
            }
            let nn = tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]);
            if nn.distance > trim2 {
                continue;
            }
            let k = nn.item as usize;
            let ns = scan_normals[k];
            if ns.dot(&nq) < o.min_normal_cos {
                continue;
            }
            let e = q - scan_points[k].coords;
            pairs.push((q, ns, ns.dot(&e), e));
        }
        if pairs.len() < 6 {
            return last;
        }
        let c = pairs.iter().fold(Vector3::zeros(), |a, p| a + p.0) / pairs.len() as Real;
        let mut h = Matrix6::zeros();
        let mut g = Vector6::zeros();
        let mut sq = 0.0;
        let lambda = o.point_weight;
        for (q, n, res, e) in &pairs {
            let w = if res.abs() <= huber { 1.0 } else { huber / res.abs() };
            let a = q - c;
            let j = {
                let m = a.cross(n);
                Vector6::new(m.x, m.y, m.z, n.x, n.y, n.z)
            };
            h += j * j.transpose() * w;
            g += j * (w * res);
            if lambda > 0.0 {
                // Rows of d(q − s)/d(ω, τ): (a × e_k, e_k) for each axis e_k.
                for k in 0..3 {
                    let ek = Vector3::ith(k, 1.0);
                    let m = a.cross(&ek);
                    let jk = Vector6::new(m.x, m.y, m.z, ek.x, ek.y, ek.z);
                    h += jk * jk.transpose() * lambda;
                    g += jk * (lambda * e[k]);
                }
            }
            sq += res * res;
        }
        last = IcpResult { pose, rms: (sq / pairs.len() as Real).sqrt(), pairs: pairs.len(), iterations: it + 1 };
        // Levenberg damping: directions the data do not constrain (a plane's in-plane slide)
        // stay put instead of following noise through a near-singular system.
        let np = pairs.len() as Real;
        let arm = 10.0 * spacing;
        for k in 0..3 {
            h[(k, k)] += o.damping * np * arm * arm;
            h[(k + 3, k + 3)] += o.damping * np;
        }
        let Some(chol) = h.cholesky() else { return last };
        let x = -chol.solve(&g);
        let w = Vector3::new(x[0], x[1], x[2]);
        let tau = Vector3::new(x[3], x[4], x[5]);
        let dr = UnitQuaternion::from_scaled_axis(w);
        // q' = dR (q − c) + c + τ
        let step = Pose::from_parts(Translation3::from(c + tau - (dr * c)), dr);
        pose = step * pose;
        last.pose = pose;
        if w.norm() < 1e-4 && tau.norm() < 0.005 * spacing && f >= 1.0 {
            break;
        }
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::tree_of;

    #[test]
    fn icp_recovers_a_small_offset_on_a_curved_surface() {
        // A bowl with unequal curvatures and a twist, facing the camera at 0.8 m: every motion
        // is observable. Scan: dense, part frame = camera frame moved by `truth`; model: a
        // third of the points, in the part frame.
        let surf = |x: Real, y: Real| 12.0 * x * x + 30.0 * y * y + 200.0 * x * x * y;
        let truth = Pose::from_parts(
            Translation3::new(0.01, -0.004, 0.8),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.05, 0.3)),
        );
        let (mut scan, mut scan_n, mut model, mut model_n) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for i in 0..80 {
            for j in 0..80 {
                let (x, y) = (-0.03 + i as Real * 0.00075, -0.03 + j as Real * 0.00075);
                let p = Point3::new(x, y, surf(x, y));
                // Outward (towards the camera, −z in the part frame) normal of z = f(x, y).
                let n = Vector3::new(24.0 * x + 400.0 * x * y, 60.0 * y + 200.0 * x * x, -1.0).normalize();
                scan.push(truth * p);
                scan_n.push(truth * n);
                if (i + 2 * j) % 3 == 0 {
                    model.push(p);
                    model_n.push(n);
                }
            }
        }
        let init = truth
            * Pose::from_parts(
                Translation3::new(0.002, -0.003, 0.001),
                UnitQuaternion::from_scaled_axis(Vector3::new(0.03, 0.0, 0.02)),
            );
        let tree = tree_of(&scan);
        let r = icp(&model, &model_n, &tree, &scan, &scan_n, &init, 0.003, &IcpOptions::default());
        let err = (r.pose.translation.vector - truth.translation.vector).norm();
        assert!(err < 1e-4, "{err} after {} iterations", r.iterations);
    }
}
