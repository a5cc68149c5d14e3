//! Plane-to-plane homographies by the normalised direct linear transform.
//!
//! Hartley's normalisation (translate each point set to its centroid, scale to mean distance
//! √2) before the DLT, the null vector of the 2n×9 system from its SVD, then denormalisation;
//! the result is scaled so that `h33 = 1` where possible (else unit Frobenius norm). With
//! exactly four correspondences the system is 8×9 and is padded with a zero row, which leaves
//! the null space unchanged and gives the SVD its full right basis.

use crate::error::{CoreError, Result};
use crate::math::{Matrix3, Point2, Real};
use nalgebra::DMatrix;

/// A projective map of the plane, `p' ~ H p`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Homography {
    /// The 3x3 matrix.
    pub matrix: Matrix3,
}

/// Similarity that moves points to their centroid and scales them to mean distance √2.
fn normalizer(points: &[Point2]) -> Result<Matrix3> {
    let n = points.len() as Real;
    let c = points.iter().fold(nalgebra::Vector2::zeros(), |acc, p| acc + p.coords) / n;
    let mean = points.iter().map(|p| (p.coords - c).norm()).sum::<Real>() / n;
    if !(mean > 1e-300) || !mean.is_finite() {
        return Err(CoreError::Degenerate { what: "homography", why: "all points coincide".into() });
    }
    let s = std::f64::consts::SQRT_2 / mean;
    Ok(Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0))
}

/// The matrix scaled to `h33 = 1` when `|h33|` is not tiny relative to its norm.
fn scaled(m: Matrix3) -> Matrix3 {
    if m[(2, 2)].abs() > 1e-8 * m.norm() {
        m / m[(2, 2)]
    } else {
        m
    }
}

fn apply(m: &Matrix3, p: &Point2) -> Point2 {
    let v = m * nalgebra::Vector3::new(p.x, p.y, 1.0);
    Point2::new(v.x / v.z, v.y / v.z)
}

impl Homography {
    /// The identity map.
    pub fn identity() -> Self {
        Self { matrix: Matrix3::identity() }
    }

    /// Estimates the homography mapping each `src[i]` to `dst[i]` (least squares in the
    /// algebraic error for more than 4 points).
    ///
    /// # Errors
    /// [`CoreError::LengthMismatch`], [`CoreError::NotEnoughPoints`] (fewer than 4),
    /// [`CoreError::NonFinite`], or [`CoreError::Degenerate`] when three or more points of
    /// either set are collinear so that no unique homography exists.
    pub fn from_correspondences(src: &[Point2], dst: &[Point2]) -> Result<Self> {
        if src.len() != dst.len() {
            return Err(CoreError::LengthMismatch { what: "homography", left: src.len(), right: dst.len() });
        }
        if src.len() < 4 {
            return Err(CoreError::NotEnoughPoints { what: "homography", needed: 4, got: src.len() });
        }
        if src.iter().chain(dst).any(|p| !p.x.is_finite() || !p.y.is_finite()) {
            return Err(CoreError::NonFinite { what: "homography point" });
        }
        let ts = normalizer(src)?;
        let td = normalizer(dst)?;
        let rows = (2 * src.len()).max(9);
        let mut a = DMatrix::<Real>::zeros(rows, 9);
        for (i, (s, d)) in src.iter().zip(dst).enumerate() {
            let s = apply(&ts, s);
            let d = apply(&td, d);
            let (x, y, u, v) = (s.x, s.y, d.x, d.y);
            let r = 2 * i;
            a.row_mut(r).copy_from_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
            a.row_mut(r + 1).copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u]);
        }
        let svd = a.svd(false, true);
        let vt = svd.v_t.ok_or_else(|| CoreError::Degenerate { what: "homography", why: "SVD failed".into() })?;
        let sv = &svd.singular_values;
        // nalgebra sorts singular values in decreasing order; a second null vector means the
        // correspondences do not fix the map.
        if !(sv[7] > 1e-10 * sv[0]) {
            return Err(CoreError::Degenerate {
                what: "homography",
                why: "points are (nearly) collinear: the solution is not unique".into(),
            });
        }
        let h = vt.row(8);
        let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
        let td_inv = td
            .try_inverse()
            .ok_or_else(|| CoreError::Degenerate { what: "homography", why: "normalisation".into() })?;
        let m = td_inv * hn * ts;
        let hom = Self::from_matrix(m)?;
        // A homography that sends a source point to infinity cannot map it to a finite target.
        for (s, d) in src.iter().zip(dst) {
            if hom.apply(s).is_none_or(|q| !q.x.is_finite() || (q - d).norm().is_nan()) {
                return Err(CoreError::Degenerate {
                    what: "homography",
                    why: "a point maps to infinity (collinear configuration)".into(),
                });
            }
        }
        Ok(hom)
    }

    /// A homography from a matrix, scaled to `h33 = 1` when `|h33|` is not tiny.
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] or [`CoreError::Degenerate`] for a singular matrix.
    pub fn from_matrix(m: Matrix3) -> Result<Self> {
        if m.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::NonFinite { what: "homography matrix" });
        }
        let norm = m.norm();
        if !(norm > 0.0) {
            return Err(CoreError::Degenerate { what: "homography", why: "zero matrix".into() });
        }
        let m = m / norm;
        if m.determinant().abs() < 1e-12 {
            return Err(CoreError::Degenerate { what: "homography", why: "singular matrix".into() });
        }
        Ok(Self { matrix: scaled(m) })
    }

    /// Maps a point; `None` when it maps to infinity.
    pub fn apply(&self, p: &Point2) -> Option<Point2> {
        let v = self.matrix * nalgebra::Vector3::new(p.x, p.y, 1.0);
        if v.z.abs() <= Real::EPSILON * v.norm() {
            return None;
        }
        Some(Point2::new(v.x / v.z, v.y / v.z))
    }

    /// The inverse map; `None` when the matrix is singular (possible only for a matrix set by
    /// hand: the constructors refuse singular ones).
    pub fn inverse(&self) -> Option<Self> {
        let inv = self.matrix.try_inverse()?;
        inv.iter().all(|v| v.is_finite()).then(|| Self { matrix: scaled(inv) })
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Homography) -> Self {
        Self { matrix: scaled(self.matrix * other.matrix) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Heckbert's closed form of the map from the unit square (0,0),(1,0),(1,1),(0,1) to a quad.
    fn square_to_quad(q: &[Point2; 4]) -> Matrix3 {
        let (x0, y0, x1, y1, x2, y2, x3, y3) = (q[0].x, q[0].y, q[1].x, q[1].y, q[2].x, q[2].y, q[3].x, q[3].y);
        let sx = x0 - x1 + x2 - x3;
        let sy = y0 - y1 + y2 - y3;
        let (dx1, dx2, dy1, dy2) = (x1 - x2, x3 - x2, y1 - y2, y3 - y2);
        let den = dx1 * dy2 - dx2 * dy1;
        let g = (sx * dy2 - dx2 * sy) / den;
        let h = (dx1 * sy - sx * dy1) / den;
        Matrix3::new(x1 - x0 + g * x1, x3 - x0 + h * x3, x0, y1 - y0 + g * y1, y3 - y0 + h * y3, y0, g, h, 1.0)
    }

    fn convex_quad() -> impl Strategy<Value = [Point2; 4]> {
        // Perturbed square corners stay convex and non-degenerate.
        proptest::array::uniform8(-0.3f64..0.3).prop_map(|d| {
            let s = 200.0;
            [
                Point2::new(100.0 + s * d[0], 100.0 + s * d[1]),
                Point2::new(500.0 + s * d[2], 120.0 + s * d[3]),
                Point2::new(480.0 + s * d[4], 420.0 + s * d[5]),
                Point2::new(90.0 + s * d[6], 400.0 + s * d[7]),
            ]
        })
    }

    proptest! {
        #[test]
        fn four_points_map_exactly_and_match_closed_form(q in convex_quad()) {
            let square = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), Point2::new(1.0, 1.0), Point2::new(0.0, 1.0)];
            let h = Homography::from_correspondences(&square, &q).unwrap();
            for (s, d) in square.iter().zip(&q) {
                let m = h.apply(s).unwrap();
                prop_assert!((m - d).norm() < 1e-9, "{} vs {}", m, d);
            }
            let reference = square_to_quad(&q);
            prop_assert!((h.matrix - reference).abs().max() < 1e-9 * reference.abs().max());
            // The inverse maps back.
            let inv = h.inverse().unwrap();
            for (s, d) in square.iter().zip(&q) {
                prop_assert!((inv.apply(d).unwrap() - s).norm() < 1e-9);
            }
        }

        #[test]
        fn many_noisy_points_recover_the_map(q in convex_quad(), seed in 0u64..1000) {
            let square = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), Point2::new(1.0, 1.0), Point2::new(0.0, 1.0)];
            let truth = Homography::from_correspondences(&square, &q).unwrap();
            let mut src = Vec::new();
            let mut dst = Vec::new();
            for i in 0..50u64 {
                let s = Point2::new(((i * 37 + seed) % 50) as f64 / 50.0, ((i * 11 + seed * 3) % 47) as f64 / 47.0);
                let mut d = truth.apply(&s).unwrap();
                // deterministic "noise" of ±0.01 px
                d.x += 0.01 * (((i * 7919 + seed) % 13) as f64 / 6.0 - 1.0);
                d.y += 0.01 * (((i * 104729 + seed) % 17) as f64 / 8.0 - 1.0);
                src.push(s);
                dst.push(d);
            }
            let est = Homography::from_correspondences(&src, &dst).unwrap();
            for s in &square {
                prop_assert!((est.apply(s).unwrap() - truth.apply(s).unwrap()).norm() < 0.05);
            }
        }
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let p = |x: f64, y: f64| Point2::new(x, y);
        let line = [p(0.0, 0.0), p(1.0, 1.0), p(2.0, 2.0), p(3.0, 3.0)];
        let sq = [p(0.0, 0.0), p(1.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)];
        assert!(Homography::from_correspondences(&line, &sq).is_err());
        assert!(Homography::from_correspondences(&sq, &line).is_err());
        assert!(Homography::from_correspondences(&sq[..3], &sq[..3]).is_err());
        assert!(Homography::from_correspondences(&sq, &sq[..3]).is_err());
        let mut bad = sq;
        bad[2].x = f64::NAN;
        assert!(Homography::from_correspondences(&bad, &sq).is_err());
        let h = Homography::from_correspondences(&sq, &sq).unwrap();
        assert!((h.matrix - Matrix3::identity()).abs().max() < 1e-12);
        // A singular matrix set by hand has no inverse; composing keeps the scale convention.
        assert!(Homography { matrix: Matrix3::zeros() }.inverse().is_none());
        let c = h.compose(&Homography { matrix: Matrix3::identity() * 3.0 });
        assert!((c.matrix - Matrix3::identity()).abs().max() < 1e-12);
    }
}
