//! Ellipses, general conics, and the exact image of a 3-D circle.
//!
//! Conventions (DESIGN.md): centre `(cx, cy)` in pixels, semi-axes `a ≥ b > 0`, `angle` of the
//! a-axis measured from +x towards +y in image coordinates, radians, in `(−π/2, π/2]`. A circle
//! (`a == b`) has angle 0.
//!
//! A [`Conic`] is `A x² + B xy + C y² + D x + E y + F = 0`. Conversions normalise the
//! coefficients to unit norm so that they stay well conditioned whatever the image size.
//!
//! [`Ellipse::iou`] is exact up to root finding: the intersection points are found on the
//! first ellipse's parametrisation (512 samples, sign changes refined by bisection to machine
//! precision), the intersection's boundary is the union of the arcs of each ellipse inside the
//! other, and its area is Green's theorem integrated over those arcs in closed form. A pair of
//! crossings closer than 2π/512 of the parameter (a near-tangency) can be missed; the area it
//! encloses is then below 1e-6 of the smaller ellipse.
//!
//! [`circle_image`] is the conic projection of a circle through an ideal pinhole: the plane of
//! the circle maps to the image by the homography `H = K [e1 e2 c]`, so the circle's conic
//! `diag(1, 1, −r²)` maps to `H⁻ᵀ diag(1, 1, −r²) H⁻¹`. The projected centre of the circle is
//! not the centre of the image ellipse; the pose estimates of the piston cell rely on that.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use crate::camera::CameraIntrinsics;
use crate::error::{CoreError, Result};
use crate::math::{Matrix3, Point2, Point3, Real, Vector2, Vector3};

/// An ellipse in image coordinates (see the module docs for the conventions).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Centre x, pixels.
    pub cx: Real,
    /// Centre y, pixels.
    pub cy: Real,
    /// Semi-major axis, pixels.
    pub a: Real,
    /// Semi-minor axis, pixels.
    pub b: Real,
    /// Angle of the major axis from +x towards +y, radians, in (−π/2, π/2].
    pub angle: Real,
}

/// A general conic `A x² + B xy + C y² + D x + E y + F = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conic {
    /// Coefficients `[A, B, C, D, E, F]`.
    pub coeffs: [Real; 6],
}

/// Normalises an angle of an axis (defined modulo π) into (−π/2, π/2].
pub fn normalize_axis_angle(angle: Real) -> Real {
    let mut t = angle.rem_euclid(PI);
    if t > FRAC_PI_2 {
        t -= PI;
    }
    t
}

impl Ellipse {
    /// An ellipse from any semi-axes and angle, brought to the conventions: the axes are
    /// swapped if `a < b`, the angle normalised, and a circle gets angle 0.
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] for NaN or infinite values, [`CoreError::InvalidParameter`] for
    /// a semi-axis ≤ 0.
    pub fn new(cx: Real, cy: Real, a: Real, b: Real, angle: Real) -> Result<Self> {
        if ![cx, cy, a, b, angle].iter().all(|v| v.is_finite()) {
            return Err(CoreError::NonFinite { what: "ellipse parameter" });
        }
        for (name, v) in [("a", a), ("b", b)] {
            if v <= 0.0 {
                return Err(CoreError::InvalidParameter { name, value: v, reason: "semi-axes must be > 0" });
            }
        }
        let (a, b, angle) = if a >= b { (a, b, angle) } else { (b, a, angle + FRAC_PI_2) };
        let angle = if a == b { 0.0 } else { normalize_axis_angle(angle) };
        Ok(Self { cx, cy, a, b, angle })
    }

    /// A circle.
    ///
    /// # Errors
    /// As [`Self::new`].
    pub fn circle(cx: Real, cy: Real, r: Real) -> Result<Self> {
        Self::new(cx, cy, r, r, 0.0)
    }

    /// The centre.
    pub fn center(&self) -> Point2 {
        Point2::new(self.cx, self.cy)
    }

    /// Area, square pixels.
    pub fn area(&self) -> Real {
        PI * self.a * self.b
    }

    /// Perimeter, pixels (Ramanujan's second approximation: relative error below 1e-9 for
    /// b/a > 0.1, 4e-5 for a degenerate ellipse).
    pub fn perimeter(&self) -> Real {
        let h = ((self.a - self.b) / (self.a + self.b)).powi(2);
        PI * (self.a + self.b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()))
    }

    /// The point at parameter `t`: centre + R(angle) (a cos t, b sin t).
    pub fn point_at(&self, t: Real) -> Point2 {
        let (s, c) = self.angle.sin_cos();
        let (x, y) = (self.a * t.cos(), self.b * t.sin());
        Point2::new(self.cx + c * x - s * y, self.cy + s * x + c * y)
    }

    /// The parameter `t` of the point of the ellipse in the direction of `p` from the centre
    /// (the inverse of [`Self::point_at`] for points on the ellipse).
    pub fn parameter_of(&self, p: &Point2) -> Real {
        let (s, c) = self.angle.sin_cos();
        let (dx, dy) = (p.x - self.cx, p.y - self.cy);
        let (x, y) = (c * dx + s * dy, -s * dx + c * dy);
        (y / self.b).atan2(x / self.a)
    }

    /// Whether a point lies inside or on the ellipse.
    pub fn contains(&self, p: &Point2) -> bool {
        self.implicit(p) <= 0.0
    }

    /// `(x'/a)² + (y'/b)² − 1` in the ellipse's own frame: negative inside, 0 on, positive out.
    pub fn implicit(&self, p: &Point2) -> Real {
        let (s, c) = self.angle.sin_cos();
        let (dx, dy) = (p.x - self.cx, p.y - self.cy);
        let (x, y) = ((c * dx + s * dy) / self.a, (-s * dx + c * dy) / self.b);
        x * x + y * y - 1.0
    }

    /// The ellipse as a conic with unit-norm coefficients, negative inside.
    pub fn to_conic(&self) -> Conic {
        let (s, c) = self.angle.sin_cos();
        let (a2, b2) = (self.a * self.a, self.b * self.b);
        let ca = a2 * s * s + b2 * c * c;
        let cb = 2.0 * (b2 - a2) * s * c;
        let cc = a2 * c * c + b2 * s * s;
        let (x0, y0) = (self.cx, self.cy);
        let cd = -2.0 * ca * x0 - cb * y0;
        let ce = -cb * x0 - 2.0 * cc * y0;
        let cf = ca * x0 * x0 + cb * x0 * y0 + cc * y0 * y0 - a2 * b2;
        Conic::new([ca, cb, cc, cd, ce, cf]).normalized()
    }

    /// Sampson distance of a point to the ellipse, pixels: the algebraic distance divided by
    /// the norm of its gradient, a first-order approximation of the geometric distance that
    /// fitting and validation use.
    pub fn sampson_distance(&self, p: &Point2) -> Real {
        self.to_conic().sampson_distance(p)
    }

    /// Intersection over union of the filled ellipses, exact to about 1e-9 (module docs).
    pub fn iou(&self, other: &Ellipse) -> Real {
        let inter = intersection_area(self, other);
        let union = self.area() + other.area() - inter;
        if union <= 0.0 {
            return 0.0;
        }
        (inter / union).clamp(0.0, 1.0)
    }

    /// Area of the intersection of the filled ellipses, square pixels.
    pub fn intersection_area(&self, other: &Ellipse) -> Real {
        intersection_area(self, other)
    }
}

impl Conic {
    /// A conic from `[A, B, C, D, E, F]`.
    pub fn new(coeffs: [Real; 6]) -> Self {
        Self { coeffs }
    }

    /// The symmetric 3x3 matrix `Q` with `[x y 1] Q [x y 1]ᵀ = 0`.
    pub fn matrix(&self) -> Matrix3 {
        let [a, b, c, d, e, f] = self.coeffs;
        Matrix3::new(a, b / 2.0, d / 2.0, b / 2.0, c, e / 2.0, d / 2.0, e / 2.0, f)
    }

    /// The conic of a symmetric 3x3 matrix.
    pub fn from_matrix(q: &Matrix3) -> Self {
        let s = (q + q.transpose()) / 2.0;
        Self::new([s[(0, 0)], 2.0 * s[(0, 1)], s[(1, 1)], 2.0 * s[(0, 2)], 2.0 * s[(1, 2)], s[(2, 2)]])
    }

    /// The same conic with unit-norm coefficients (unchanged if all are zero).
    pub fn normalized(&self) -> Self {
        let n = self.coeffs.iter().map(|c| c * c).sum::<Real>().sqrt();
        if n > 0.0 && n.is_finite() {
            Self::new(self.coeffs.map(|c| c / n))
        } else {
            *self
        }
    }

    /// The algebraic value at a point.
    #[inline]
    pub fn eval(&self, p: &Point2) -> Real {
        let [a, b, c, d, e, f] = self.coeffs;
        let (x, y) = (p.x, p.y);
        a * x * x + b * x * y + c * y * y + d * x + e * y + f
    }

    /// The gradient of [`Self::eval`] at a point: normal to the conic there, pointing to
    /// where the value grows (outwards for an ellipse, whose inside is negative).
    #[inline]
    pub fn gradient(&self, p: &Point2) -> Vector2 {
        let [a, b, c, d, e, _] = self.coeffs;
        Vector2::new(2.0 * a * p.x + b * p.y + d, b * p.x + 2.0 * c * p.y + e)
    }

    /// Sampson distance of a point, in the units of the coordinates.
    #[inline]
    pub fn sampson_distance(&self, p: &Point2) -> Real {
        let g = self.gradient(p).norm();
        let v = self.eval(p).abs();
        if g > 0.0 {
            v / g
        } else if v == 0.0 {
            0.0
        } else {
            Real::INFINITY
        }
    }

    /// The ellipse this conic describes.
    ///
    /// # Errors
    /// [`CoreError::NotAnEllipse`] for a hyperbola or parabola (B² − 4AC ≥ 0), an imaginary
    /// ellipse (no real points) or a degenerate one (a single point), and
    /// [`CoreError::NonFinite`] for NaN coefficients.
    pub fn to_ellipse(&self) -> Result<Ellipse> {
        if self.coeffs.iter().any(|c| !c.is_finite()) {
            return Err(CoreError::NonFinite { what: "conic coefficient" });
        }
        let [a, b, c, d, e, f] = self.normalized().coeffs;
        let det = 4.0 * a * c - b * b;
        // Relative test: the quadratic part must be definite, not merely by rounding.
        if !(det > 1e-14 * (a * a + b * b + c * c)) {
            return Err(CoreError::NotAnEllipse { why: "quadratic part is not definite (B² − 4AC ≥ 0)" });
        }
        let x0 = (b * e - 2.0 * c * d) / det;
        let y0 = (b * d - 2.0 * a * e) / det;
        let f0 = a * x0 * x0 + b * x0 * y0 + c * y0 * y0 + d * x0 + e * y0 + f;
        // Eigenvalues of [[a, b/2], [b/2, c]].
        let mean = (a + c) / 2.0;
        let diff = (((a - c) / 2.0).powi(2) + (b / 2.0).powi(2)).sqrt();
        let (l_small, l_big) = (mean - diff, mean + diff);
        // Both eigenvalues share the sign of `mean` (definite); real points need −f0 of that sign.
        let (l_small, l_big, f0) = if mean < 0.0 { (-l_big, -l_small, -f0) } else { (l_small, l_big, f0) };
        if !(f0 < 0.0) {
            return Err(CoreError::NotAnEllipse { why: "no real points (imaginary or point ellipse)" });
        }
        let semi_a = (-f0 / l_small).sqrt();
        let semi_b = (-f0 / l_big).sqrt();
        // The eigenvector of the larger eigenvalue of the quadratic form points along the minor
        // axis (for `mean > 0`; the sign flip above swapped the roles otherwise).
        let minor = if mean < 0.0 { 0.5 * (-b).atan2(c - a) } else { 0.5 * b.atan2(a - c) };
        Ellipse::new(x0, y0, semi_a, semi_b, minor + FRAC_PI_2)
    }
}

/// Number of samples of the first ellipse's parameter when searching for crossings.
const IOU_SAMPLES: usize = 512;

fn intersection_area(e1: &Ellipse, e2: &Ellipse) -> Real {
    // Crossings: sign changes of e2's implicit function along e1.
    let g = |t: Real| e2.implicit(&e1.point_at(t));
    let step = TAU / IOU_SAMPLES as Real;
    let mut roots: Vec<Real> = Vec::new();
    let mut t_prev = 0.0;
    let mut g_prev = g(0.0);
    let mut all_inside = g_prev <= 0.0;
    for k in 1..=IOU_SAMPLES {
        let t = k as Real * step;
        let gt = g(t);
        all_inside &= gt <= 0.0;
        if (g_prev <= 0.0) != (gt <= 0.0) {
            let (mut lo, mut hi) = (t_prev, t);
            let lo_inside = g_prev <= 0.0;
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if (g(mid) <= 0.0) == lo_inside {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            roots.push(0.5 * (lo + hi));
        }
        t_prev = t;
        g_prev = gt;
    }
    if roots.len() < 2 {
        if all_inside {
            return e1.area();
        }
        // No crossing: e2 inside e1, or disjoint.
        return if e1.contains(&e2.point_at(0.0)) && e1.contains(&e2.center()) { e2.area() } else { 0.0 };
    }
    let points: Vec<Point2> = roots.iter().map(|&t| e1.point_at(t)).collect();
    let mut t2: Vec<Real> = points.iter().map(|p| e2.parameter_of(p)).collect();
    t2.sort_by(Real::total_cmp);
    let twice_area = arcs_inside(e1, &roots, e2) + arcs_inside(e2, &t2, e1);
    (0.5 * twice_area).clamp(0.0, e1.area().min(e2.area()))
}

/// Twice the Green's-theorem area contribution of the arcs of `e` between consecutive sorted
/// parameters `ts` whose midpoints lie inside `other`.
fn arcs_inside(e: &Ellipse, ts: &[Real], other: &Ellipse) -> Real {
    let mut sum = 0.0;
    for i in 0..ts.len() {
        let t0 = ts[i];
        let t1 = if i + 1 < ts.len() { ts[i + 1] } else { ts[0] + TAU };
        if t1 - t0 <= 0.0 {
            continue;
        }
        if other.contains(&e.point_at(0.5 * (t0 + t1))) {
            sum += arc_integral(e, t0, t1);
        }
    }
    sum
}

/// ∫ (x dy − y dx) along `e` from `t0` to `t1`, in closed form.
fn arc_integral(e: &Ellipse, t0: Real, t1: Real) -> Real {
    let (s, c) = e.angle.sin_cos();
    let u = |t: Real| {
        let (x, y) = (e.a * t.cos(), e.b * t.sin());
        (c * x - s * y, s * x + c * y)
    };
    let (ux0, uy0) = u(t0);
    let (ux1, uy1) = u(t1);
    e.a * e.b * (t1 - t0) + e.cx * (uy1 - uy0) - e.cy * (ux1 - ux0)
}

/// The conic of the image of a 3-D circle through the camera's ideal pinhole (the lens
/// distortion, if any, is not applied: the result is the ellipse in undistorted pixels).
///
/// `center` and `normal` are in the camera frame, metres; `radius` in metres.
///
/// # Errors
/// [`CoreError::InvalidParameter`] for a radius ≤ 0, [`CoreError::Degenerate`] for a zero
/// normal or a circle whose plane passes through the camera centre (it images as a segment).
pub fn circle_image_conic(camera: &CameraIntrinsics, center: &Point3, normal: &Vector3, radius: Real) -> Result<Conic> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(CoreError::InvalidParameter { name: "radius", value: radius, reason: "must be finite and > 0" });
    }
    if !center.coords.iter().chain(normal.iter()).all(|v| v.is_finite()) {
        return Err(CoreError::NonFinite { what: "circle centre or normal" });
    }
    let n = normal
        .try_normalize(1e-12)
        .ok_or_else(|| CoreError::Degenerate { what: "circle image", why: "zero normal".into() })?;
    // Any unit vector perpendicular to n, then the third by the cross product.
    let helper = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let e1 = n.cross(&helper).normalize();
    let e2 = n.cross(&e1);
    let h = camera.k_matrix() * Matrix3::from_columns(&[e1, e2, center.coords]);
    let h_inv = h.try_inverse().filter(|m| m.iter().all(|v| v.is_finite())).ok_or_else(|| CoreError::Degenerate {
        what: "circle image",
        why: "the circle's plane passes through the camera centre".into(),
    })?;
    let q = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -radius * radius));
    Ok(Conic::from_matrix(&(h_inv.transpose() * q * h_inv)).normalized())
}

/// The image ellipse of a 3-D circle seen by the camera's ideal pinhole (see
/// [`circle_image_conic`]).
///
/// # Errors
/// As [`circle_image_conic`], and [`CoreError::NotAnEllipse`] when the circle is not wholly in
/// front of the camera (its image is then a parabola or hyperbola).
pub fn circle_image(camera: &CameraIntrinsics, center: &Point3, normal: &Vector3, radius: Real) -> Result<Ellipse> {
    let conic = circle_image_conic(camera, center, normal, radius)?;
    // The conic of a circle partly behind the camera can still be an ellipse (through the
    // points behind it); require every point of the circle in front.
    let n = normal.normalize();
    let nz_perp = (1.0 - n.z * n.z).max(0.0).sqrt();
    if center.z - radius * nz_perp <= 0.0 {
        return Err(CoreError::NotAnEllipse { why: "the circle is not wholly in front of the camera" });
    }
    conic.to_ellipse()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn angle_diff(a: Real, b: Real) -> Real {
        let d = (a - b).rem_euclid(PI);
        d.min(PI - d)
    }

    #[test]
    fn conventions() {
        let e = Ellipse::new(0.0, 0.0, 2.0, 5.0, 0.3).unwrap();
        assert_eq!((e.a, e.b), (5.0, 2.0));
        assert!((e.angle - (0.3 + FRAC_PI_2 - PI)).abs() < 1e-15);
        assert_eq!(Ellipse::new(0.0, 0.0, 3.0, 1.0, FRAC_PI_2).unwrap().angle, FRAC_PI_2);
        assert_eq!(Ellipse::new(0.0, 0.0, 3.0, 1.0, -FRAC_PI_2).unwrap().angle, FRAC_PI_2);
        assert_eq!(Ellipse::circle(1.0, 1.0, 2.0).unwrap().angle, 0.0);
        assert!(Ellipse::new(0.0, 0.0, 0.0, 1.0, 0.0).is_err());
        assert!(Ellipse::new(f64::NAN, 0.0, 2.0, 1.0, 0.0).is_err());
        // +y is down in images: angle π/4 points the major axis towards the lower right.
        let e = Ellipse::new(10.0, 10.0, 4.0, 1.0, PI / 4.0).unwrap();
        let p = e.point_at(0.0);
        assert!((p.x - (10.0 + 4.0 / 2f64.sqrt())).abs() < 1e-12 && p.y > 10.0);
    }

    #[test]
    fn non_ellipses_are_rejected() {
        // hyperbola x² − y² − 1
        assert!(Conic::new([1.0, 0.0, -1.0, 0.0, 0.0, -1.0]).to_ellipse().is_err());
        // parabola y − x²
        assert!(Conic::new([1.0, 0.0, 0.0, 0.0, -1.0, 0.0]).to_ellipse().is_err());
        // imaginary x² + y² + 1
        assert!(Conic::new([1.0, 0.0, 1.0, 0.0, 0.0, 1.0]).to_ellipse().is_err());
        // the negated conic of a real ellipse is the same ellipse
        let e = Conic::new([-1.0, 0.0, -4.0, 0.0, 0.0, 4.0]).to_ellipse().unwrap();
        assert!((e.a - 2.0).abs() < 1e-12 && (e.b - 1.0).abs() < 1e-12 && e.angle.abs() < 1e-12);
        assert!(Conic::new([f64::NAN, 0.0, 1.0, 0.0, 0.0, -1.0]).to_ellipse().is_err());
    }

    #[test]
    fn sampson_distance_of_circle_is_near_geometric() {
        let c = Ellipse::circle(0.0, 0.0, 10.0).unwrap();
        // For a circle the Sampson distance is (r² − R²) / (2r): close to r − R near the curve.
        let d = c.sampson_distance(&Point2::new(10.5, 0.0));
        assert!((d - (110.25 - 100.0) / 21.0).abs() < 1e-12);
        assert!(c.sampson_distance(&Point2::new(0.0, 10.0)) < 1e-12);
    }

    /// Area of the lens of two circles of radii r, s at distance d (closed form).
    fn lens_area(r: Real, s: Real, d: Real) -> Real {
        if d >= r + s {
            return 0.0;
        }
        if d <= (r - s).abs() {
            return PI * r.min(s).powi(2);
        }
        let a1 = ((d * d + r * r - s * s) / (2.0 * d * r)).acos();
        let a2 = ((d * d + s * s - r * r) / (2.0 * d * s)).acos();
        r * r * a1 + s * s * a2 - 0.5 * ((-d + r + s) * (d + r - s) * (d - r + s) * (d + r + s)).sqrt()
    }

    #[test]
    fn iou_of_circles_matches_closed_form() {
        for &(r, s, d) in
            &[(10.0, 10.0, 5.0), (10.0, 4.0, 8.0), (3.0, 7.0, 9.5), (5.0, 5.0, 0.0), (5.0, 2.0, 1.0), (4.0, 4.0, 9.0)]
        {
            let a = Ellipse::circle(0.0, 0.0, r).unwrap();
            let b = Ellipse::circle(d * 0.6, d * 0.8, s).unwrap();
            let got = a.intersection_area(&b);
            let want = lens_area(r, s, d);
            assert!((got - want).abs() < 1e-9 * PI * r * s, "r {r} s {s} d {d}: {got} vs {want}");
            assert!((a.iou(&b) - b.iou(&a)).abs() < 1e-12);
        }
    }

    /// Reference: area of the intersection by dense polygon clipping (Sutherland–Hodgman).
    fn polygon_intersection(e1: &Ellipse, e2: &Ellipse, n: usize) -> Real {
        let poly = |e: &Ellipse| (0..n).map(|k| e.point_at(TAU * k as Real / n as Real)).collect::<Vec<_>>();
        let mut out = poly(e1);
        let clip = poly(e2);
        for i in 0..n {
            let (a, b) = (clip[i], clip[(i + 1) % n]);
            let side = |p: &Point2| (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
            let input = std::mem::take(&mut out);
            for j in 0..input.len() {
                let (p, q) = (input[j], input[(j + 1) % input.len()]);
                let (sp, sq) = (side(&p), side(&q));
                if sp >= 0.0 {
                    out.push(p);
                }
                if (sp >= 0.0) != (sq >= 0.0) {
                    let t = sp / (sp - sq);
                    out.push(p + (q - p) * t);
                }
            }
            if out.is_empty() {
                return 0.0;
            }
        }
        let m = out.len();
        0.5 * (0..m).map(|i| out[i].x * out[(i + 1) % m].y - out[(i + 1) % m].x * out[i].y).sum::<Real>()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn ellipse_conic_round_trip(cx in -500.0f64..1500.0, cy in -500.0f64..1500.0,
                                    a in 1.0f64..400.0, ratio in 0.05f64..1.0, angle in -3.2f64..3.2) {
            let e = Ellipse::new(cx, cy, a, a * ratio, angle).unwrap();
            let back = e.to_conic().to_ellipse().unwrap();
            let tol = 1e-7 * (1.0 + cx.abs() + cy.abs() + a);
            prop_assert!((back.cx - e.cx).abs() < tol && (back.cy - e.cy).abs() < tol, "{:?} {:?}", e, back);
            prop_assert!((back.a - e.a).abs() < tol && (back.b - e.b).abs() < tol, "{:?} {:?}", e, back);
            if ratio < 0.999 {
                prop_assert!(angle_diff(back.angle, e.angle) < 1e-6, "{:?} {:?}", e, back);
            }
            prop_assert!(back.angle > -FRAC_PI_2 && back.angle <= FRAC_PI_2);
            // Points of the ellipse are on its conic.
            for k in 0..8 {
                prop_assert!(e.sampson_distance(&e.point_at(k as f64)) < 1e-7 * (1.0 + a));
            }
        }

        #[test]
        fn iou_matches_polygon_reference(dx in -30.0f64..30.0, dy in -30.0f64..30.0,
                                          a1 in 5.0f64..40.0, r1 in 0.2f64..1.0, t1 in -1.6f64..1.6,
                                          a2 in 5.0f64..40.0, r2 in 0.2f64..1.0, t2 in -1.6f64..1.6) {
            let e1 = Ellipse::new(100.0, 100.0, a1, a1 * r1, t1).unwrap();
            let e2 = Ellipse::new(100.0 + dx, 100.0 + dy, a2, a2 * r2, t2).unwrap();
            let reference = polygon_intersection(&e1, &e2, 1024);
            let got = e1.intersection_area(&e2);
            // The inscribed 1024-gons lose ~6e-6 of each area; the IoU target is 1e-3.
            let union = e1.area() + e2.area() - got;
            prop_assert!((got - reference).abs() / union < 5e-5, "{} vs {}", got, reference);
        }

        #[test]
        fn projected_circle_points_lie_on_conic(x in -0.3f64..0.3, y in -0.3f64..0.3, z in 0.4f64..3.0,
                                                 nx in -1.0f64..1.0, ny in -1.0f64..1.0, r in 0.005f64..0.1) {
            let cam = CameraIntrinsics::new(1100.0, 1090.0, 515.5, 385.5, 1032, 772).unwrap();
            let normal = Vector3::new(nx, ny, -1.0);
            let center = Point3::new(x, y, z);
            let e = circle_image(&cam, &center, &normal, r).unwrap();
            let n = normal.normalize();
            let e1 = n.cross(&Vector3::x()).normalize();
            let e2 = n.cross(&e1);
            for k in 0..16 {
                let t = TAU * k as f64 / 16.0;
                let p = center + r * (t.cos() * e1 + t.sin() * e2);
                let px = cam.project(&p).unwrap();
                // Rounding of a conic evaluated at pixel coordinates near 1000, worse the
                // thinner the ellipse: a 5 mm circle seen nearly edge-on at the image's corner
                // (a 13.7 px by 0.002 px ellipse) gave 1.2e-6 px. The bound grows with the
                // distance from the origin and with a / b; a wrong conic misses by far more.
                let tol = 1e-10 * (1.0 + e.cx.abs() + e.cy.abs()) * (e.a / e.b).max(1.0);
                prop_assert!(e.sampson_distance(&px) < tol, "{} vs {}", e.sampson_distance(&px), tol);
            }
        }
    }

    #[test]
    fn fronto_parallel_circle_images_as_circle() {
        let cam = CameraIntrinsics::new(1000.0, 1000.0, 500.0, 400.0, 1000, 800).unwrap();
        let e = circle_image(&cam, &Point3::new(0.1, -0.05, 2.0), &Vector3::z(), 0.04).unwrap();
        assert!((e.a - 20.0).abs() < 1e-9 && (e.b - 20.0).abs() < 1e-9);
        assert!((e.cx - 550.0).abs() < 1e-9 && (e.cy - 375.0).abs() < 1e-9);
        // A tilted circle's image centre is not the projection of its centre.
        let c = Point3::new(0.0, 0.0, 1.0);
        let e = circle_image(&cam, &c, &Vector3::new(0.0, 1.0, -1.0), 0.2).unwrap();
        assert!((e.cy - 400.0).abs() > 1.0);
        // Through the camera centre: degenerate; straddling the camera plane: not an ellipse.
        assert!(circle_image(&cam, &c, &Vector3::x(), 0.2).is_err());
        assert!(circle_image(&cam, &Point3::new(0.0, 0.0, 0.1), &Vector3::y(), 0.2).is_err());
    }
}
