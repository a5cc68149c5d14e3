//! Direct least-squares ellipse fitting (Fitzgibbon, Pilu & Fisher 1999), in the numerically
//! stable form of Halíř & Flusser (1998) — stage 4 of the pistons paper's detector.
//!
//! The fit minimises the algebraic distance `Σ (aᵀ d(p))²` of the conic `a` over the points'
//! design vectors `d = [x², xy, y², x, y, 1]` subject to `4ac − b² = 1`, which makes every
//! solution an ellipse. Halíř–Flusser split the scatter matrix into its quadratic and linear
//! blocks and eliminate the linear part, leaving a 3x3 eigenproblem whose one eigenvector with
//! `4ac − b² > 0` is the answer; unlike the original 6x6 generalised problem it stays well
//! conditioned when the points lie exactly on an ellipse.
//!
//! Choices the papers leave open: points are first moved to their centroid and scaled to unit
//! RMS distance (so that pixel coordinates in the thousands do not square to 1e12 beside 1);
//! the 3x3 eigenvalues come in closed form (a real Schur decomposition when two nearly
//! coincide) and each eigenvector from the null space of `M − λI`, computed as the largest
//! cross product of two of its rows.

use binpick_core::{Conic, Ellipse, Matrix3, Point2, Real, Vector3};

use crate::error::VisionError;

/// The ellipse that best fits `points` in the direct least-squares sense.
///
/// # Errors
/// [`VisionError::NotEnoughPoints`] for fewer than 5 points, [`VisionError::Degenerate`] for
/// non-finite points or points that determine no ellipse (all on a line, or too few distinct).
///
/// # Example
/// ```
/// use binpick_core::{Ellipse, Point2};
/// let truth = Ellipse::new(100.0, 80.0, 30.0, 12.0, 0.4).unwrap();
/// let pts: Vec<Point2> = (0..20).map(|k| truth.point_at(k as f64 * 0.3)).collect();
/// let fit = binpick_vision::fit_ellipse_direct(&pts).unwrap();
/// assert!((fit.a - 30.0).abs() < 1e-9 && (fit.cx - 100.0).abs() < 1e-9);
/// ```
pub fn fit_ellipse_direct(points: &[Point2]) -> Result<Ellipse, VisionError> {
    fit_conic_direct(points)?
        .to_ellipse()
        .map_err(|e| VisionError::Degenerate { what: "direct ellipse fit", why: e.to_string() })
}

/// The conic of [`fit_ellipse_direct`] (unit-norm coefficients).
///
/// # Errors
/// As [`fit_ellipse_direct`].
pub fn fit_conic_direct(points: &[Point2]) -> Result<Conic, VisionError> {
    let what = "direct ellipse fit";
    if points.len() < 5 {
        return Err(VisionError::NotEnoughPoints { what, needed: 5, got: points.len() });
    }
    if points.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(VisionError::Degenerate { what, why: "non-finite point".into() });
    }
    let n = points.len() as Real;
    // Centroid and RMS distance from it in one pass, about the first point (which keeps the
    // sums small: no cancellation for image coordinates far from the origin).
    let o = points[0];
    let (sx, sy, sxx) = points.iter().fold((0.0, 0.0, 0.0), |(sx, sy, sxx), p| {
        let (x, y) = (p.x - o.x, p.y - o.y);
        (sx + x, sy + y, sxx + x * x + y * y)
    });
    let (dx, dy) = (sx / n, sy / n);
    let (mx, my) = (o.x + dx, o.y + dy);
    let scale = (sxx / n - dx * dx - dy * dy).max(0.0).sqrt();
    if !(scale > 0.0) {
        return Err(VisionError::Degenerate { what, why: "all points coincide".into() });
    }
    // Scatter blocks: S1 = D1ᵀD1, S2 = D1ᵀD2, S3 = D2ᵀD2 with D1 = [x², xy, y²], D2 = [x, y, 1],
    // from the 14 moments Σ xⁱyʲ (1 ≤ i + j ≤ 4) of the normalised points and their count.
    let mut mom = [0.0; 14];
    for p in points {
        let (x, y) = ((p.x - mx) / scale, (p.y - my) / scale);
        let (x2, xy, y2) = (x * x, x * y, y * y);
        let terms = [x, y, x2, xy, y2, x2 * x, x2 * y, x * y2, y2 * y, x2 * x2, x2 * xy, x2 * y2, xy * y2, y2 * y2];
        for (m, t) in mom.iter_mut().zip(terms) {
            *m += t;
        }
    }
    let [m10, m01, m20, m11, m02, m30, m21, m12, m03, m40, m31, m22, m13, m04] = mom;
    let s1 = Matrix3::new(m40, m31, m22, m31, m22, m13, m22, m13, m04);
    let s2 = Matrix3::new(m30, m21, m20, m21, m12, m11, m12, m03, m02);
    let s3 = Matrix3::new(m20, m11, m10, m11, m02, m01, m10, m01, n);
    let s3_inv =
        s3.try_inverse().ok_or_else(|| VisionError::Degenerate { what, why: "points are collinear".into() })?;
    let t = -s3_inv * s2.transpose();
    let m = s1 + s2 * t;
    // Premultiply by C1⁻¹ of the constraint matrix C1 = [[0, 0, 2], [0, −1, 0], [2, 0, 0]].
    let m = Matrix3::new(
        m[(2, 0)] / 2.0,
        m[(2, 1)] / 2.0,
        m[(2, 2)] / 2.0,
        -m[(1, 0)],
        -m[(1, 1)],
        -m[(1, 2)],
        m[(0, 0)] / 2.0,
        m[(0, 1)] / 2.0,
        m[(0, 2)] / 2.0,
    );
    let (roots, near_double) = cubic_eigenvalues(&m);
    let best = elliptic_eigenvector(&m, &roots).or_else(|| {
        // The closed form may have merged a nearly repeated pair of roots: the iterative
        // solver then.
        if !near_double {
            return None;
        }
        let eig = m.eigenvalues().map(|e| vec![e[0], e[1], e[2]]).or_else(|| real_eigenvalues(&m))?;
        elliptic_eigenvector(&m, &eig)
    });
    let a1 = best.ok_or_else(|| VisionError::Degenerate { what, why: "no elliptic solution".into() })?;
    let a2 = t * a1;
    let normalised = Conic::new([a1[0], a1[1], a1[2], a2[0], a2[1], a2[2]]);
    // Back to pixels: p' = N p with N = [[1/s, 0, −mx/s], [0, 1/s, −my/s], [0, 0, 1]].
    let nmat = Matrix3::new(1.0 / scale, 0.0, -mx / scale, 0.0, 1.0 / scale, -my / scale, 0.0, 0.0, 1.0);
    let q = nmat.transpose() * normalised.matrix() * nmat;
    Ok(Conic::from_matrix(&q).normalized())
}

/// Root-mean-square Sampson distance of points to a conic (infinite for no points).
pub(crate) fn rms_residual(conic: &Conic, points: &[Point2]) -> Real {
    if points.is_empty() {
        return Real::INFINITY;
    }
    (points.iter().map(|p| conic.sampson_distance(p).powi(2)).sum::<Real>() / points.len() as Real).sqrt()
}

/// Of the eigenvectors of `m` for these eigenvalues, the one that describes an ellipse
/// (4ac − b² > 0), scaled so that 4ac − b² = 1; the smallest eigenvalue's if several.
fn elliptic_eigenvector(m: &Matrix3, eigenvalues: &[Real]) -> Option<Vector3> {
    let mut best: Option<(Real, Vector3)> = None;
    for &lambda in eigenvalues {
        let Some(v) = null_vector(&(m - Matrix3::identity() * lambda)) else { continue };
        let cond = 4.0 * v[0] * v[2] - v[1] * v[1];
        if cond > 0.0 {
            // Scale so that 4ac − b² = 1; keep the smallest such eigenvalue if several.
            let v = v / cond.sqrt();
            if best.as_ref().is_none_or(|(l, _)| lambda.abs() < l.abs()) {
                best = Some((lambda, v));
            }
        }
    }
    best.map(|(_, v)| v)
}

/// The real eigenvalues of a 3x3 matrix in closed form: the roots of its characteristic
/// polynomial (trigonometric form for three real roots, Cardano's for one), each polished by
/// two Newton steps, and whether a pair of roots is nearly repeated (the discriminant close to
/// zero, where rounding may have merged two real roots into a complex pair). Much cheaper than
/// an iterative Schur decomposition for the one small matrix of each fit.
fn cubic_eigenvalues(m: &Matrix3) -> (Vec<Real>, bool) {
    // λ³ + c2 λ² + c1 λ + c0 = 0.
    let c2 = -m.trace();
    let c1 = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)] + m[(0, 0)] * m[(2, 2)] - m[(0, 2)] * m[(2, 0)]
        + m[(1, 1)] * m[(2, 2)]
        - m[(1, 2)] * m[(2, 1)];
    let c0 = -m.determinant();
    let f = |l: Real| ((l + c2) * l + c1) * l + c0;
    let df = |l: Real| (3.0 * l + 2.0 * c2) * l + c1;
    // Depressed: λ = t − c2/3, t³ + p t + q = 0.
    let shift = c2 / 3.0;
    let p = c1 - c2 * shift;
    let q = (2.0 * shift * shift - c1) * shift + c0;
    let mut roots = Vec::with_capacity(3);
    let disc = (q / 2.0).powi(2) + (p / 3.0).powi(3);
    let near_double = disc.abs() <= 1e-6 * ((q / 2.0).powi(2) + (p / 3.0).powi(3).abs());
    if disc < 0.0 {
        let r = (-p / 3.0).sqrt();
        let phi = (-q / (2.0 * r * r * r)).clamp(-1.0, 1.0).acos() / 3.0;
        for k in 0..3 {
            roots.push(2.0 * r * (phi - k as Real * std::f64::consts::TAU / 3.0).cos() - shift);
        }
    } else {
        let sq = disc.sqrt();
        roots.push((-q / 2.0 + sq).cbrt() + (-q / 2.0 - sq).cbrt() - shift);
    }
    for l in &mut roots {
        for _ in 0..2 {
            let d = df(*l);
            if d != 0.0 && d.is_finite() {
                let step = f(*l) / d;
                if step.is_finite() {
                    *l -= step;
                }
            }
        }
    }
    roots.retain(|l| l.is_finite());
    (roots, near_double)
}

/// Real eigenvalues of a 3x3 matrix from its real Schur form (when `eigenvalues()` declines
/// because some are complex).
fn real_eigenvalues(m: &Matrix3) -> Option<Vec<Real>> {
    let schur = nalgebra::Schur::new(*m);
    let c = schur.complex_eigenvalues();
    let real: Vec<Real> = c.iter().filter(|z| z.im.abs() <= 1e-12 * (1.0 + z.re.abs())).map(|z| z.re).collect();
    (!real.is_empty()).then_some(real)
}

/// A unit vector spanning the null space of a rank-2 3x3 matrix: the largest cross product of
/// two of its rows.
fn null_vector(a: &Matrix3) -> Option<Vector3> {
    let r = [a.row(0).transpose(), a.row(1).transpose(), a.row(2).transpose()];
    let c = [r[0].cross(&r[1]), r[0].cross(&r[2]), r[1].cross(&r[2])];
    let best = c.iter().max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?;
    best.try_normalize(1e-300)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn exact_points_give_the_ellipse_back(cx in -200.0f64..1500.0, cy in -200.0f64..1500.0, a in 3.0f64..400.0,
                                               ratio in 0.1f64..0.99, angle in -1.5f64..1.5, t0 in 0.0f64..6.3, span in 1.5f64..6.3) {
            let e = Ellipse::new(cx, cy, a, a * ratio, angle).unwrap();
            let pts: Vec<Point2> = (0..40).map(|k| e.point_at(t0 + span * k as f64 / 39.0)).collect();
            let f = fit_ellipse_direct(&pts).unwrap();
            let tol = 1e-6 * (1.0 + cx.abs() + cy.abs() + a);
            prop_assert!((f.cx - e.cx).abs() < tol && (f.cy - e.cy).abs() < tol, "{:?} vs {:?}", f, e);
            prop_assert!((f.a - e.a).abs() < tol && (f.b - e.b).abs() < tol, "{:?} vs {:?}", f, e);
            let d = (f.angle - e.angle).rem_euclid(std::f64::consts::PI);
            prop_assert!(d.min(std::f64::consts::PI - d) < 1e-6, "{:?} vs {:?}", f, e);
        }
    }

    proptest! {
        #[test]
        fn closed_form_eigenvalues_are_the_matrixs(d in proptest::array::uniform3(-50.0f64..50.0),
                                                    p in proptest::array::uniform9(-2.0f64..2.0)) {
            // M = P D P⁻¹ has eigenvalues D.
            let pm = Matrix3::from_row_slice(&p) + Matrix3::identity() * 3.0;
            let Some(inv) = pm.try_inverse() else { return Ok(()) };
            // A characteristic polynomial loses the small eigenvalues of a matrix with huge
            // entries: with cond(P) 3e5, ‖M‖ is 6e6 and a zero eigenvalue came back as −0.6.
            // The fit's matrices come from normalised points: over 5,700 fits on the real
            // photographs and in the unit tests ‖M‖ was at most 222 and the closed form within
            // 4e-8 of the Schur form. The claim here is for eigenvector bases with cond(P) ≤ 1000.
            if pm.norm() * inv.norm() > 1e3 {
                return Ok(());
            }
            let m = pm * Matrix3::from_diagonal(&Vector3::new(d[0], d[1], d[2])) * inv;
            let (mut ours, _) = cubic_eigenvalues(&m);
            let mut want = d.to_vec();
            want.sort_by(f64::total_cmp);
            ours.sort_by(f64::total_cmp);
            let spread = want[2] - want[0];
            // Three well-separated roots come back; nearly repeated ones may merge (the fit
            // then falls back to the iterative solver).
            if want[1] - want[0] > 1e-3 * spread.max(1.0) && want[2] - want[1] > 1e-3 * spread.max(1.0) {
                prop_assert_eq!(ours.len(), 3, "{:?} vs {:?}", ours, want);
                // M itself is rounded: its entries carry errors of about ε‖M‖, which move an
                // eigenvalue by up to cond(P) times that. A badly conditioned P makes ‖M‖ large
                // (4e5 for cond 2e4 in a case once drawn), so the bound grows with ‖M‖.
                let tol = 1e-7 * (1.0 + spread) + 1e-9 * m.norm();
                for (o, w) in ours.iter().zip(&want) {
                    prop_assert!((o - w).abs() < tol, "{:?} vs {:?}", ours, want);
                }
            }
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let line: Vec<Point2> = (0..10).map(|k| Point2::new(k as f64, 2.0 * k as f64)).collect();
        assert!(fit_ellipse_direct(&line).is_err());
        assert!(fit_ellipse_direct(&line[..4]).is_err());
        assert!(fit_ellipse_direct(&[Point2::new(1.0, 1.0); 8]).is_err());
        let mut pts: Vec<Point2> = (0..10).map(|k| Point2::new((k as f64).cos(), (k as f64).sin())).collect();
        pts[3].x = f64::NAN;
        assert!(fit_ellipse_direct(&pts).is_err());
    }
}
