//! Camera intrinsics from views of a planar board: Zhang's closed form, then
//! Levenberg–Marquardt on the reprojection error with Brown–Conrady distortion.
//!
//! 1. **Closed form** (Zhang 2000): a homography per view, the image of the absolute conic
//!    `B = K⁻ᵀK⁻¹` from the two constraints each view gives on it (zero skew added as a third),
//!    then each view's pose from `K⁻¹H`. Pixels are first scaled to unit size about the image
//!    centre, which keeps the 6x6 system well conditioned. When fewer than three views or
//!    nearly parallel ones leave `B` indefinite, the principal point is fixed at the image
//!    centre and the two focal lengths come from the same constraints (what OpenCV does always).
//! 2. **Refinement**: focal lengths, principal point, `k1 k2 p1 p2 k3` and every view's pose
//!    minimise the squared pixel distances between detected and projected points.
//! 3. **Circle centres** (Heikkilä 2000): the image of a circle's centre is not the centre of
//!    the circle's image ellipse; the offset grows with the dot's size and the board's tilt (up
//!    to a pixel on ordinary boards). With the refined model, each dot's offset is predicted
//!    from its pose and radius (measured from the images when not given), removed from the
//!    detection, and the refinement repeated.
//!
//! Uncertainty: the standard deviations are `σ √diag((JᵀJ)⁻¹)` with `σ²` the residual variance
//! (what OpenCV's `calibrateCameraExtended` reports), so the two can be compared.

use binpick_core::{circle_image, BrownConrady, CameraIntrinsics, Ellipse, Homography, Point2, Point3, Pose, Real};
use nalgebra::{DMatrix, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::board::Board;
use crate::error::{CalibError, Result};
use crate::lm::{self, Problem};

/// One view of the board: the detected points in board order, and for circle boards the
/// dots' image ellipses.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Detected image points (pixels), one per board point, in board order.
    pub points: Vec<Point2>,
    /// The dots' image ellipses (circle boards), in board order; empty otherwise.
    pub ellipses: Vec<Ellipse>,
}

/// What the refinement estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntrinsicsOptions {
    /// Keep `k3` at 0 (default: estimated, as OpenCV does).
    pub fix_k3: bool,
    /// Keep `p1`, `p2` at 0 (default: estimated).
    pub fix_tangential: bool,
    /// Estimate no distortion at all (default: false).
    pub no_distortion: bool,
    /// Remove the perspective bias of circle centres (default: true; circle boards only).
    pub correct_circle_bias: bool,
    /// Levenberg–Marquardt iterations per round (default: 100).
    pub max_iterations: usize,
}

impl Default for IntrinsicsOptions {
    fn default() -> Self {
        Self {
            fix_k3: false,
            fix_tangential: false,
            no_distortion: false,
            correct_circle_bias: true,
            max_iterations: 100,
        }
    }
}

/// A camera calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraCalibration {
    /// The camera, with its distortion.
    pub camera: CameraIntrinsics,
    /// RMS reprojection error over every point, pixels (`√(Σ|e|² / N)`, OpenCV's figure).
    pub rms: Real,
    /// RMS reprojection error of each view, pixels.
    pub view_rms: Vec<Real>,
    /// The board's pose in the camera of each view.
    pub t_cam_board: Vec<Pose>,
    /// Standard deviations of `fx fy cx cy k1 k2 p1 p2 k3` (0 for fixed ones).
    pub std_dev: [Real; 9],
    /// The dots' radius used to correct circle centres, metres (circle boards).
    pub radius: Option<Real>,
    /// The points the refinement fitted, per view: the detections, with circle centres
    /// corrected for perspective.
    pub points: Vec<Vec<Point2>>,
}

const N_CAM: usize = 9;

/// The camera of a parameter vector's first nine entries.
fn camera_of(p: &[f64], width: u32, height: u32) -> CameraIntrinsics {
    CameraIntrinsics {
        fx: p[0],
        fy: p[1],
        cx: p[2],
        cy: p[3],
        width,
        height,
        distortion: Some(BrownConrady { k1: p[4], k2: p[5], p1: p[6], p2: p[7], k3: p[8] }),
    }
}

/// A pose from a rotation vector and a translation.
pub(crate) fn pose_of(p: &[f64]) -> Pose {
    let r = UnitQuaternion::from_scaled_axis(Vector3::new(p[0], p[1], p[2]));
    Pose::from_parts(Translation3::new(p[3], p[4], p[5]), r)
}

/// A pose's rotation vector and translation.
pub(crate) fn params_of(pose: &Pose) -> [f64; 6] {
    let r = pose.rotation.scaled_axis();
    let t = pose.translation.vector;
    [r.x, r.y, r.z, t.x, t.y, t.z]
}

/// Reprojection of every view's board points.
struct Reprojection<'a> {
    object: &'a [Point3],
    points: &'a [Vec<Point2>],
    width: u32,
    height: u32,
}

impl Problem for Reprojection<'_> {
    fn blocks(&self) -> usize {
        self.points.len()
    }
    fn block_params(&self, b: usize, out: &mut Vec<usize>) {
        out.extend(0..N_CAM);
        out.extend(N_CAM + 6 * b..N_CAM + 6 * b + 6);
    }
    fn block_residuals(&self, b: usize, p: &[f64], out: &mut Vec<f64>) {
        let cam = camera_of(p, self.width, self.height);
        let pose = pose_of(&p[N_CAM + 6 * b..]);
        for (o, m) in self.object.iter().zip(&self.points[b]) {
            match cam.project(&(pose * o)) {
                Some(q) => {
                    out.push(q.x - m.x);
                    out.push(q.y - m.y);
                }
                None => {
                    out.push(1e3);
                    out.push(1e3);
                }
            }
        }
    }
}

/// Every view has one finite point per board point.
fn check_views(board: &Board, views: &[View]) -> Result<()> {
    for v in views {
        if v.points.len() != board.len() {
            return Err(CalibError::LengthMismatch {
                what: "view points against the board's",
                a: v.points.len(),
                b: board.len(),
            });
        }
        if v.points.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(CalibError::Degenerate {
                what: "camera calibration",
                why: "a detected point is not finite".into(),
            });
        }
    }
    Ok(())
}

/// Calibrates a camera from views of a board.
///
/// # Errors
/// [`CalibError::TooFew`] for fewer than 2 views (3 to estimate the principal point),
/// [`CalibError::LengthMismatch`] when a view's point count is not the board's,
/// [`CalibError::Degenerate`] when the views do not determine the camera (all parallel to the
/// image, or the refinement diverges).
pub fn calibrate_camera(
    board: &Board,
    views: &[View],
    width: u32,
    height: u32,
    options: &IntrinsicsOptions,
) -> Result<CameraCalibration> {
    if views.len() < 2 {
        return Err(CalibError::TooFew { what: "camera calibration: views of the board", needed: 2, got: views.len() });
    }
    check_views(board, views)?;
    if width == 0 || height == 0 {
        return Err(CalibError::InvalidParameter { name: "image size", value: 0.0, reason: "must be > 0" });
    }
    let plane = board.plane_points();
    let homographies = views
        .iter()
        .map(|v| Homography::from_correspondences(&plane, &v.points).map(|h| h.matrix))
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| CalibError::Degenerate { what: "board homography", why: e.to_string() })?;
    let k = closed_form_k(&homographies, width, height)?;
    let mut params = vec![k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)], 0.0, 0.0, 0.0, 0.0, 0.0];
    for h in &homographies {
        params.extend(params_of(&pose_from_homography(&k, h)));
    }
    let mut fixed = vec![false; params.len()];
    if options.no_distortion {
        fixed[4..9].iter_mut().for_each(|f| *f = true);
    }
    if options.fix_tangential {
        fixed[6] = true;
        fixed[7] = true;
    }
    if options.fix_k3 {
        fixed[8] = true;
    }
    refine_rounds(board, views, width, height, params, &fixed, options)
}

/// The board's pose in each view for a camera already calibrated (its intrinsics held): a
/// homography of the undistorted points, then the reprojection error minimised, with circle
/// centres corrected as in [`calibrate_camera`].
///
/// # Errors
/// As [`calibrate_camera`], for one view or more.
pub fn board_poses(
    board: &Board,
    views: &[View],
    camera: &CameraIntrinsics,
    options: &IntrinsicsOptions,
) -> Result<CameraCalibration> {
    if views.is_empty() {
        return Err(CalibError::TooFew { what: "board poses: views", needed: 1, got: 0 });
    }
    check_views(board, views)?;
    camera.validate().map_err(CalibError::from)?;
    let plane = board.plane_points();
    let d = camera.distortion.unwrap_or_default();
    let mut params = vec![camera.fx, camera.fy, camera.cx, camera.cy, d.k1, d.k2, d.p1, d.p2, d.k3];
    for v in views {
        let ideal: Vec<Point2> = v.points.iter().map(|p| camera.undistort_pixel(p).unwrap_or(*p)).collect();
        let h = Homography::from_correspondences(&plane, &ideal)
            .map_err(|e| CalibError::Degenerate { what: "board homography", why: e.to_string() })?;
        params.extend(params_of(&pose_from_homography(&camera.k_matrix(), &h.matrix)));
    }
    let mut fixed = vec![false; params.len()];
    fixed[..N_CAM].iter_mut().for_each(|f| *f = true);
    refine_rounds(board, views, camera.width, camera.height, params, &fixed, options)
}

/// The refinement rounds: Levenberg–Marquardt, then (circle boards) the centres' bias
/// removed and the refinement repeated.
fn refine_rounds(
    board: &Board,
    views: &[View],
    width: u32,
    height: u32,
    mut params: Vec<f64>,
    fixed: &[bool],
    options: &IntrinsicsOptions,
) -> Result<CameraCalibration> {
    let object = board.object_points();
    let mut points: Vec<Vec<Point2>> = views.iter().map(|v| v.points.clone()).collect();
    let circles = board.pattern.is_circles()
        && options.correct_circle_bias
        && views.iter().all(|v| v.ellipses.len() == board.len());
    let rounds = if circles { 3 } else { 1 };
    let mut radius = None;
    let mut sol = None;
    for round in 0..rounds {
        if round > 0 {
            let cam = camera_of(&params, width, height);
            let poses: Vec<Pose> = (0..views.len()).map(|v| pose_of(&params[N_CAM + 6 * v..])).collect();
            let r = match (board.radius, radius) {
                (Some(r), _) => r,
                (None, Some(r)) => r,
                (None, None) => estimate_radius(board, views, &cam, &poses, &object).unwrap_or(board.dot_radius()),
            };
            radius = Some(r);
            for (v, view) in views.iter().enumerate() {
                for (k, o) in object.iter().enumerate() {
                    let bias = centre_bias(&cam, &poses[v], o, r).unwrap_or(Point2::origin().coords);
                    points[v][k] = view.points[k] - bias;
                }
            }
        }
        let problem = Reprojection { object: &object, points: &points, width, height };
        let s = lm::minimize(&problem, &params, fixed, options.max_iterations);
        params.clone_from(&s.params);
        sol = Some(s);
    }
    let Some(sol) = sol else {
        return Err(CalibError::Degenerate { what: "camera calibration", why: "no refinement ran".into() });
    };
    let camera = camera_of(&params, width, height);
    if camera.validate().is_err() || !(camera.fx > 0.0 && camera.fy > 0.0) {
        return Err(CalibError::Degenerate {
            what: "camera calibration",
            why: format!(
                "the refinement diverged (fx {:.1}, fy {:.1}); are the views varied enough?",
                camera.fx, camera.fy
            ),
        });
    }
    let problem = Reprojection { object: &object, points: &points, width, height };
    let r = lm::residuals(&problem, &params);
    let per = 2 * board.len();
    let view_rms: Vec<Real> =
        r.chunks(per).map(|c| (c.iter().map(|v| v * v).sum::<f64>() / board.len() as f64).sqrt()).collect();
    let rms = (sol.cost / (views.len() * board.len()) as f64).sqrt();
    let dof = sol.residuals.saturating_sub(sol.free.len()).max(1) as f64;
    let sigma2 = sol.cost / dof;
    let mut std_dev = [0.0; 9];
    if let Some(cov) = &sol.covariance {
        for (k, &i) in sol.free.iter().enumerate() {
            if i < N_CAM {
                std_dev[i] = (cov[(k, k)] * sigma2).max(0.0).sqrt();
            }
        }
    }
    let t_cam_board = (0..views.len()).map(|v| pose_of(&params[N_CAM + 6 * v..])).collect();
    let camera = camera.with_distortion(camera.distortion);
    Ok(CameraCalibration { camera, rms, view_rms, t_cam_board, std_dev, radius, points })
}

/// The offset of a dot's image-ellipse centre from the image of its centre (pixels).
///
/// Through a distorting lens a circle's image is not an ellipse; what a detector measures is
/// the centre of the ellipse fitted to its outline. So the ideal image ellipse's outline is
/// sampled, each point distorted, and an ellipse fitted to them (distorting the ideal centre
/// alone leaves an error of about 0.05 px for 20 px dots near the corners of an ordinary lens).
pub fn centre_bias(
    camera: &CameraIntrinsics,
    t_cam_board: &Pose,
    centre: &Point3,
    radius: Real,
) -> Option<nalgebra::Vector2<Real>> {
    let c = t_cam_board * centre;
    let n = t_cam_board.rotation * Vector3::z();
    let e = circle_image(&camera.pinhole(), &c, &n, radius).ok()?;
    let image_of_centre = camera.project(&c)?;
    let measured_centre = if camera.distortion.is_some() {
        let outline: Vec<Point2> =
            (0..32).map(|k| camera.distort_pixel(&e.point_at(k as Real * std::f64::consts::TAU / 32.0))).collect();
        binpick_vision::fit::fit_ellipse_direct(&outline).ok()?.center()
    } else {
        e.center()
    };
    Some(measured_centre - image_of_centre)
}

/// The dots' radius that makes the predicted ellipses as large as the measured ones (median
/// over dots, the measured sizes mapped through the lens distortion's local scale).
fn estimate_radius(
    board: &Board,
    views: &[View],
    cam: &CameraIntrinsics,
    poses: &[Pose],
    object: &[Point3],
) -> Option<Real> {
    let r0 = board.dot_radius();
    let pin = cam.pinhole();
    let mut ratios = Vec::new();
    for (v, view) in views.iter().enumerate() {
        for (k, o) in object.iter().enumerate() {
            let Some(m) = view.ellipses.get(k) else { continue };
            let c = poses[v] * o;
            let n = poses[v].rotation * Vector3::z();
            let Ok(e) = circle_image(&pin, &c, &n, r0) else { continue };
            // Local area scale of the distortion at the ellipse's centre.
            let p = e.center();
            let h = 0.5;
            let dx = (cam.distort_pixel(&Point2::new(p.x + h, p.y)) - cam.distort_pixel(&Point2::new(p.x - h, p.y)))
                / (2.0 * h);
            let dy = (cam.distort_pixel(&Point2::new(p.x, p.y + h)) - cam.distort_pixel(&Point2::new(p.x, p.y - h)))
                / (2.0 * h);
            let det = (dx.x * dy.y - dx.y * dy.x).abs();
            if !(det > 1e-6) {
                continue;
            }
            let measured = (m.a * m.b / det).sqrt();
            let predicted = (e.a * e.b).sqrt();
            if predicted > 0.0 && measured.is_finite() {
                ratios.push(measured / predicted);
            }
        }
    }
    if ratios.is_empty() {
        return None;
    }
    ratios.sort_by(f64::total_cmp);
    Some(r0 * ratios[ratios.len() / 2])
}

/// `v_ij` of Zhang's paper for columns i, j of H.
fn v_row(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let (a, b) = (h.column(i), h.column(j));
    [
        a[0] * b[0],
        a[0] * b[1] + a[1] * b[0],
        a[1] * b[1],
        a[2] * b[0] + a[0] * b[2],
        a[2] * b[1] + a[1] * b[2],
        a[2] * b[2],
    ]
}

/// K from the homographies (see the module docs).
fn closed_form_k(homographies: &[Matrix3<f64>], width: u32, height: u32) -> Result<Matrix3<f64>> {
    // Pixels scaled to unit size about the image centre.
    let s = 0.5 * (width + height) as f64;
    let (c0x, c0y) = (0.5 * (width as f64 - 1.0), 0.5 * (height as f64 - 1.0));
    let t = Matrix3::new(1.0 / s, 0.0, -c0x / s, 0.0, 1.0 / s, -c0y / s, 0.0, 0.0, 1.0);
    let t_inv = Matrix3::new(s, 0.0, c0x, 0.0, s, c0y, 0.0, 0.0, 1.0);
    let hs: Vec<Matrix3<f64>> = homographies.iter().map(|h| t * h).collect();
    let zhang = (hs.len() >= 3).then(|| zhang_k(&hs)).flatten();
    let kn = match zhang {
        Some(k) => k,
        None => centred_k(&hs).ok_or_else(|| CalibError::Degenerate {
            what: "camera calibration",
            why: "the views do not determine the focal length (is the board seen face-on in every view?)".into(),
        })?,
    };
    Ok(t_inv * kn)
}

fn zhang_k(hs: &[Matrix3<f64>]) -> Option<Matrix3<f64>> {
    let mut rows: Vec<[f64; 6]> = Vec::new();
    for h in hs {
        let hn = h / h.norm();
        rows.push(v_row(&hn, 0, 1));
        let (a, b) = (v_row(&hn, 0, 0), v_row(&hn, 1, 1));
        rows.push(std::array::from_fn(|k| a[k] - b[k]));
    }
    // Zero skew, weighted like one view's rows.
    rows.push([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    let v = DMatrix::from_fn(rows.len(), 6, |r, c| rows[r][c]);
    let svd = (v.transpose() * &v).symmetric_eigen();
    let (imin, _) = svd.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let b = svd.eigenvectors.column(imin);
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    let den = b11 * b22 - b12 * b12;
    if den.abs() < 1e-300 || b11.abs() < 1e-300 {
        return None;
    }
    let v0 = (b12 * b13 - b11 * b23) / den;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    let alpha2 = lambda / b11;
    let beta2 = lambda * b11 / den;
    if !(alpha2 > 0.0 && beta2 > 0.0) {
        return None;
    }
    let (alpha, beta) = (alpha2.sqrt(), beta2.sqrt());
    let u0 = -b13 * alpha2 / lambda;
    // Principal points far outside the image mean the views did not fix it.
    if !(u0.abs() < 0.6 && v0.abs() < 0.6 && alpha.is_finite() && beta.is_finite()) {
        return None;
    }
    Some(Matrix3::new(alpha, 0.0, u0, 0.0, beta, v0, 0.0, 0.0, 1.0))
}

/// Focal lengths with the principal point at the (normalised) image centre.
fn centred_k(hs: &[Matrix3<f64>]) -> Option<Matrix3<f64>> {
    // With c = 0, B = diag(a, b, 1) for a = 1/fx², b = 1/fy².
    let mut ata = nalgebra::Matrix2::<f64>::zeros();
    let mut atb = nalgebra::Vector2::<f64>::zeros();
    for h in hs {
        let hn = h / h.norm();
        let (h1, h2) = (hn.column(0), hn.column(1));
        let eqs = [
            ([h1[0] * h2[0], h1[1] * h2[1]], -h1[2] * h2[2]),
            ([h1[0] * h1[0] - h2[0] * h2[0], h1[1] * h1[1] - h2[1] * h2[1]], -(h1[2] * h1[2] - h2[2] * h2[2])),
        ];
        for (a, b) in eqs {
            let a = nalgebra::Vector2::new(a[0], a[1]);
            ata += a * a.transpose();
            atb += a * b;
        }
    }
    let x = ata.try_inverse()? * atb;
    if !(x[0] > 0.0 && x[1] > 0.0) {
        return None;
    }
    Some(Matrix3::new(1.0 / x[0].sqrt(), 0.0, 0.0, 0.0, 1.0 / x[1].sqrt(), 0.0, 0.0, 0.0, 1.0))
}

/// The board's pose from its homography and K (the nearest rotation to `K⁻¹[h1 h2]`).
pub(crate) fn pose_from_homography(k: &Matrix3<f64>, h: &Matrix3<f64>) -> Pose {
    let Some(k_inv) = k.try_inverse() else { return Pose::identity() };
    let m = k_inv * h;
    let mut lambda = 1.0 / m.column(0).norm();
    if m[(2, 2)] * lambda < 0.0 {
        lambda = -lambda;
    }
    let r1 = m.column(0) * lambda;
    let r2 = m.column(1) * lambda;
    let r3 = r1.cross(&r2);
    let t = m.column(2) * lambda;
    let r = Matrix3::from_columns(&[r1, r2, r3]);
    let rot = nearest_rotation(&r);
    Pose::from_parts(Translation3::from(t), UnitQuaternion::from_rotation_matrix(&rot))
}

/// The rotation nearest a 3x3 matrix in the Frobenius norm.
pub(crate) fn nearest_rotation(m: &Matrix3<f64>) -> Rotation3<f64> {
    let svd = m.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return Rotation3::identity() };
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Rotation3::from_matrix_unchecked(u * d * vt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::board::Pattern;

    fn truth() -> CameraIntrinsics {
        CameraIntrinsics::new(800.0, 805.0, 330.0, 235.0, 640, 480).unwrap().with_distortion(Some(BrownConrady {
            k1: -0.2,
            k2: 0.1,
            p1: 0.001,
            p2: -0.0005,
            k3: 0.0,
        }))
    }

    fn views(board: &Board, cam: &CameraIntrinsics, poses: &[Pose]) -> Vec<View> {
        poses
            .iter()
            .map(|p| View {
                points: board.object_points().iter().map(|o| cam.project(&(p * o)).unwrap()).collect(),
                ellipses: Vec::new(),
            })
            .collect()
    }

    fn poses() -> Vec<Pose> {
        (0..8)
            .map(|k| {
                let a = k as f64 * 0.8;
                let tilt = UnitQuaternion::from_scaled_axis(Vector3::new(0.4 * a.cos(), 0.4 * a.sin(), 0.3 * a.sin()));
                Pose::from_parts(Translation3::new(-0.1 + 0.02 * a.cos(), -0.07, 0.5 + 0.05 * a.sin()), tilt)
            })
            .collect()
    }

    #[test]
    fn recovers_exact_projections() {
        let board = Board::new(Pattern::Chessboard, 9, 6, 0.025, None).unwrap();
        let cam = truth();
        let v = views(&board, &cam, &poses());
        let c = calibrate_camera(&board, &v, 640, 480, &IntrinsicsOptions::default()).unwrap();
        assert!(c.rms < 1e-6, "rms {}", c.rms);
        assert!((c.camera.fx - 800.0).abs() < 1e-4 && (c.camera.cy - 235.0).abs() < 1e-4, "{:?}", c.camera);
        let d = c.camera.distortion.unwrap();
        assert!((d.k1 + 0.2).abs() < 1e-6 && (d.p2 + 0.0005).abs() < 1e-8, "{d:?}");
        for (p, q) in c.t_cam_board.iter().zip(poses()) {
            assert!((p.translation.vector - q.translation.vector).norm() < 1e-8);
        }
    }

    #[test]
    fn too_few_or_wrong_views() {
        let board = Board::new(Pattern::Chessboard, 9, 6, 0.025, None).unwrap();
        let v = views(&board, &truth(), &poses()[..1]);
        assert!(matches!(
            calibrate_camera(&board, &v, 640, 480, &IntrinsicsOptions::default()),
            Err(CalibError::TooFew { .. })
        ));
        let mut v = views(&board, &truth(), &poses()[..3]);
        v[1].points.pop();
        assert!(matches!(
            calibrate_camera(&board, &v, 640, 480, &IntrinsicsOptions::default()),
            Err(CalibError::LengthMismatch { .. })
        ));
        // A point that is not finite is refused by the calibration and by the board poses.
        let mut v = views(&board, &truth(), &poses()[..3]);
        v[2].points[5].x = f64::NAN;
        let o = IntrinsicsOptions::default();
        assert!(matches!(calibrate_camera(&board, &v, 640, 480, &o), Err(CalibError::Degenerate { .. })));
        assert!(matches!(board_poses(&board, &v, &truth(), &o), Err(CalibError::Degenerate { .. })));
    }

    #[test]
    fn circle_bias_is_removed() {
        // Exact ellipse centres (biased) of dots on tilted boards: the corrected calibration
        // recovers the camera, the uncorrected one does not as well.
        let board = Board::new(Pattern::Circles, 7, 5, 0.03, None).unwrap();
        let cam = truth().pinhole();
        let r = 0.01;
        let v: Vec<View> = poses()
            .iter()
            .map(|p| {
                let ellipses: Vec<Ellipse> = board
                    .object_points()
                    .iter()
                    .map(|o| circle_image(&cam, &(p * o), &(p.rotation * Vector3::z()), r).unwrap())
                    .collect();
                View { points: ellipses.iter().map(|e| e.center()).collect(), ellipses }
            })
            .collect();
        let opts = IntrinsicsOptions { no_distortion: true, ..Default::default() };
        let c = calibrate_camera(&board, &v, 640, 480, &opts).unwrap();
        let raw =
            calibrate_camera(&board, &v, 640, 480, &IntrinsicsOptions { correct_circle_bias: false, ..opts }).unwrap();
        let err = |c: &CameraCalibration| {
            (c.camera.fx - 800.0).abs() + (c.camera.cx - 330.0).abs() + (c.camera.cy - 235.0).abs()
        };
        assert!(c.rms < 1e-3, "corrected rms {}", c.rms);
        assert!((c.radius.unwrap() - r).abs() < 1e-4, "radius {:?}", c.radius);
        assert!(err(&c) < 0.05 && err(&raw) > 5.0 * err(&c), "corrected {} raw {}", err(&c), err(&raw));
    }
}
