//! Least-squares rigid alignment of corresponding point sets (Kabsch / Umeyama, without scale).
//!
//! Minimises `Σ wᵢ |R pᵢ + t − qᵢ|²`: weighted centroids, the SVD of the weighted
//! cross-covariance, and Umeyama's sign correction so that the result is a rotation, never a
//! reflection. Used by ICP, hand-eye checks and the tests of every pose estimator.

use crate::error::{CoreError, Result};
use crate::math::{Matrix3, Point3, Pose, Real, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The result of [`rigid_fit`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidFit {
    /// The transform taking the source points onto the target points (`T_dst_src`).
    pub pose: Pose,
    /// Weighted root-mean-square residual after alignment, in the points' units.
    pub rmse: Real,
}

/// The rigid transform that best maps `src[i]` onto `dst[i]`, optionally weighted.
///
/// # Errors
/// [`CoreError::LengthMismatch`] for sets (or weights) of different lengths,
/// [`CoreError::NotEnoughPoints`] for fewer than 3 pairs, [`CoreError::NonFinite`] for NaN
/// inputs, [`CoreError::InvalidParameter`] for a negative weight or zero total weight, and
/// [`CoreError::Degenerate`] when the (weighted) source points are collinear, so that the
/// rotation about their line is not determined.
pub fn rigid_fit(src: &[Point3], dst: &[Point3], weights: Option<&[Real]>) -> Result<RigidFit> {
    if src.len() != dst.len() {
        return Err(CoreError::LengthMismatch { what: "rigid fit", left: src.len(), right: dst.len() });
    }
    if let Some(w) = weights {
        if w.len() != src.len() {
            return Err(CoreError::LengthMismatch { what: "rigid fit weights", left: src.len(), right: w.len() });
        }
        if let Some(&bad) = w.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
            return Err(CoreError::InvalidParameter {
                name: "weight",
                value: bad,
                reason: "weights must be finite and >= 0",
            });
        }
    }
    if src.len() < 3 {
        return Err(CoreError::NotEnoughPoints { what: "rigid fit", needed: 3, got: src.len() });
    }
    if src.iter().chain(dst).any(|p| !p.coords.iter().all(|v| v.is_finite())) {
        return Err(CoreError::NonFinite { what: "rigid fit point" });
    }
    let w = |i: usize| weights.map_or(1.0, |w| w[i]);
    let total: Real = (0..src.len()).map(w).sum();
    if !(total > 0.0) {
        return Err(CoreError::InvalidParameter { name: "total weight", value: total, reason: "must be > 0" });
    }
    let mut cs = Vector3::zeros();
    let mut cd = Vector3::zeros();
    for i in 0..src.len() {
        cs += w(i) * src[i].coords;
        cd += w(i) * dst[i].coords;
    }
    cs /= total;
    cd /= total;
    let mut h = Matrix3::zeros();
    let mut spread = 0.0;
    for i in 0..src.len() {
        let a = src[i].coords - cs;
        h += w(i) * (dst[i].coords - cd) * a.transpose();
        spread += w(i) * a.norm_squared();
    }
    // Collinearity test on the source's own scatter, independent of the target.
    let mut scatter = Matrix3::zeros();
    for (i, p) in src.iter().enumerate() {
        let a = p.coords - cs;
        scatter += w(i) * a * a.transpose();
    }
    let ev = scatter.symmetric_eigenvalues();
    let mut ev: Vec<Real> = ev.iter().copied().collect();
    ev.sort_by(Real::total_cmp);
    if !(spread > 0.0) || ev[1] <= 1e-12 * ev[2] {
        return Err(CoreError::Degenerate { what: "rigid fit", why: "source points are collinear or coincide".into() });
    }
    let svd = h.svd(true, true);
    let (u, vt) = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => (u, vt),
        _ => return Err(CoreError::Degenerate { what: "rigid fit", why: "SVD failed".into() }),
    };
    let d = (u * vt).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = cd - rot * cs;
    let pose = Pose::from_parts(Translation3::from(t), rot);
    let sse: Real = (0..src.len()).map(|i| w(i) * (pose * src[i] - dst[i]).norm_squared()).sum();
    Ok(RigidFit { pose, rmse: (sse / total).sqrt() })
}

/// The centroid of points; `None` for an empty slice.
pub fn centroid(points: &[Point3]) -> Option<Point3> {
    if points.is_empty() {
        return None;
    }
    let s = points.iter().fold(Vector3::zeros(), |acc, p| acc + p.coords);
    Some(Point3::from(s / points.len() as Real))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};

    fn pose_strategy() -> impl Strategy<Value = Pose> {
        (proptest::array::uniform3(-1.0f64..1.0), proptest::array::uniform3(-3.0f64..3.0))
            .prop_map(|(t, r)| Pose::new(Vector3::from(t), Vector3::from(r)))
    }

    fn cloud(seed: u64, n: usize) -> Vec<Point3> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Point3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), rng.random_range(-0.05..0.05))
            })
            .collect()
    }

    proptest! {
        #[test]
        fn recovers_exact_pose(pose in pose_strategy(), seed in 0u64..1000) {
            let src = cloud(seed, 30);
            let dst: Vec<_> = src.iter().map(|p| pose * p).collect();
            let fit = rigid_fit(&src, &dst, None).unwrap();
            prop_assert!((fit.pose.to_homogeneous() - pose.to_homogeneous()).abs().max() < 1e-9);
            prop_assert!(fit.rmse < 1e-9);
        }

        #[test]
        fn close_with_noise(pose in pose_strategy(), seed in 0u64..1000) {
            let src = cloud(seed, 200);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 1);
            let sigma = 0.001;
            let dst: Vec<_> = src.iter().map(|p| {
                let n = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * sigma * 3f64.sqrt();
                pose * p + n
            }).collect();
            let fit = rigid_fit(&src, &dst, None).unwrap();
            let err = fit.pose.inverse() * pose;
            prop_assert!(err.translation.vector.norm() < 1e-3, "{}", err.translation.vector.norm());
            prop_assert!(err.rotation.angle() < 0.5f64.to_radians());
            prop_assert!((fit.rmse - sigma * 3f64.sqrt()).abs() < 0.5 * sigma * 3f64.sqrt());
        }
    }

    #[test]
    fn weights_ignore_outliers() {
        let src = cloud(3, 20);
        let pose = Pose::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.0, 0.5, 0.0));
        let mut dst: Vec<_> = src.iter().map(|p| pose * p).collect();
        dst[0] += Vector3::new(5.0, 0.0, 0.0);
        let mut w = vec![1.0; 20];
        w[0] = 0.0;
        let fit = rigid_fit(&src, &dst, Some(&w)).unwrap();
        assert!((fit.pose.to_homogeneous() - pose.to_homogeneous()).abs().max() < 1e-9);
        assert!(rigid_fit(&src, &dst, None).unwrap().rmse > 0.1);
    }

    #[test]
    fn bad_inputs() {
        let line: Vec<_> = (0..5).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert!(matches!(rigid_fit(&line, &line, None), Err(CoreError::Degenerate { .. })));
        let pts = cloud(1, 4);
        assert!(rigid_fit(&pts[..2], &pts[..2], None).is_err());
        assert!(rigid_fit(&pts, &pts[..3], None).is_err());
        assert!(rigid_fit(&pts, &pts, Some(&[1.0, -1.0, 1.0, 1.0])).is_err());
        assert!(rigid_fit(&pts, &pts, Some(&[0.0; 4])).is_err());
        let mut bad = pts.clone();
        bad[1].x = f64::NAN;
        assert!(rigid_fit(&bad, &pts, None).is_err());
        // Mirror images are fit by a rotation, never a reflection.
        let mirrored: Vec<_> = pts.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
        let fit = rigid_fit(&pts, &mirrored, None).unwrap();
        assert!((fit.pose.rotation.to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-12);
        assert_eq!(centroid(&[]), None);
    }
}
