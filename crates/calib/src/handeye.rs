//! Hand-eye calibration: the camera's pose on the robot's flange (eye-in-hand) or in the
//! robot's base (eye-to-hand) from robot poses and the board's pose seen at each of them.
//!
//! With `A_i = T_base_flange` and `B_i = T_cam_board` at station i, an eye-in-hand camera
//! `X = T_flange_cam` keeps `A_i X B_i = T_base_board` constant; each pair of stations gives
//! `A X = X B` with `A = A_j⁻¹ A_i`, `B = B_j B_i⁻¹`. An eye-to-hand camera `X = T_base_cam`
//! with the board on the flange is the same problem with `A_i = T_flange_base`.
//! Every pair of stations whose relative rotation exceeds 2° is used.
//!
//! Three closed forms solve the rotation of `A X = X B`, and least squares its translation:
//! - **Tsai–Lenz** (1989): modified Rodrigues vectors, `[Pa + Pb]× P' = Pb − Pa`;
//! - **Park–Martin** (1994): `R = (MᵀM)^(−½) Mᵀ` with `M = Σ log(Rb) log(Ra)ᵀ`;
//! - **Daniilidis** (1999): rotation and translation at once, from the two-dimensional null
//!   space of the dual-quaternion equations.
//!
//! [`refine`] then estimates `X`, the board's pose and every station's flange pose by maximum
//! likelihood: the board points' reprojection errors and the robot's reported poses, each
//! weighed by its noise.

use binpick_core::{CameraIntrinsics, Point2, Point3, Pose, Real};
use nalgebra::{DMatrix, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::error::{CalibError, Result};
use crate::intrinsics::{nearest_rotation, params_of, pose_of};
use crate::lm::{self, Problem};

/// Where the camera is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mount {
    /// On the robot's flange, looking at a fixed board: the result is `T_flange_cam`.
    EyeInHand,
    /// Fixed, looking at a board carried by the flange: the result is `T_base_cam`.
    EyeToHand,
}

/// A closed-form solver of `A X = X B`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Tsai and Lenz's modified Rodrigues vectors.
    TsaiLenz,
    /// Park and Martin's Lie-group least squares.
    ParkMartin,
    /// Daniilidis's dual quaternions.
    Daniilidis,
}

impl Method {
    /// Every method.
    pub const ALL: [Method; 3] = [Method::TsaiLenz, Method::ParkMartin, Method::Daniilidis];

    /// The method's name (`tsai-lenz`, `park-martin`, `daniilidis`).
    pub fn name(self) -> &'static str {
        match self {
            Method::TsaiLenz => "tsai-lenz",
            Method::ParkMartin => "park-martin",
            Method::Daniilidis => "daniilidis",
        }
    }
}

/// A hand-eye estimate with its residuals per station.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEye {
    /// `T_flange_cam` (eye-in-hand) or `T_base_cam` (eye-to-hand).
    pub x: Pose,
    /// The board's fixed pose: `T_base_board` (eye-in-hand) or `T_flange_board` (eye-to-hand).
    pub board: Pose,
    /// Per station: how far that station's board pose (`A_i X B_i`) lies from [`Self::board`],
    /// metres and degrees.
    pub station_residuals: Vec<(Real, Real)>,
    /// Per station: RMS reprojection error of the board's points, pixels (after [`refine`]).
    pub station_rms: Vec<Real>,
}

/// The robot side of each station in the form `A_i X B_i = const`.
fn robot_side(mount: Mount, t_base_flange: &[Pose]) -> Vec<Pose> {
    match mount {
        Mount::EyeInHand => t_base_flange.to_vec(),
        Mount::EyeToHand => t_base_flange.iter().map(|p| p.inverse()).collect(),
    }
}

fn check_inputs(a: &[Pose], b: &[Pose]) -> Result<()> {
    if a.len() != b.len() {
        return Err(CalibError::LengthMismatch { what: "robot poses against board poses", a: a.len(), b: b.len() });
    }
    if a.len() < 3 {
        return Err(CalibError::TooFew { what: "hand-eye calibration: stations", needed: 3, got: a.len() });
    }
    let finite = |p: &Pose| p.translation.vector.iter().chain(p.rotation.coords.iter()).all(|v| v.is_finite());
    if !a.iter().chain(b).all(finite) {
        return Err(CalibError::Degenerate { what: "hand-eye calibration", why: "a pose is not finite".into() });
    }
    Ok(())
}

/// The motion pairs `(A, B)` with relative rotations over 2°.
fn motions(a: &[Pose], b: &[Pose]) -> Result<Vec<(Pose, Pose)>> {
    let mut out = Vec::new();
    let mut scatter = Matrix3::zeros();
    for i in 0..a.len() {
        for j in i + 1..a.len() {
            let ma = a[j].inverse() * a[i];
            let mb = b[j] * b[i].inverse();
            let angle = ma.rotation.angle();
            if angle > 2f64.to_radians() {
                let axis = ma.rotation.scaled_axis() / angle;
                scatter += axis * axis.transpose();
                out.push((ma, mb));
            }
        }
    }
    if out.len() < 2 {
        return Err(CalibError::Degenerate {
            what: "hand-eye calibration",
            why: format!(
                "only {} pairs of stations rotate the flange by more than 2°: rotate it between stations",
                out.len()
            ),
        });
    }
    let mut ev: Vec<f64> = scatter.symmetric_eigen().eigenvalues.iter().copied().collect();
    ev.sort_by(|x, y| y.total_cmp(x));
    if ev[1] < 1e-3 * ev[0] {
        return Err(CalibError::Degenerate {
            what: "hand-eye calibration",
            why: "every robot motion rotates about the same axis: the camera's offset along it is not determined; \
                  rotate about at least two different axes"
                .into(),
        });
    }
    Ok(out)
}

/// Least-squares translation of `A X = X B` given its rotation: `(Ra − I) t = R tb − ta`.
fn translation(pairs: &[(Pose, Pose)], r: &UnitQuaternion<f64>) -> Result<Vector3<f64>> {
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (a, b) in pairs {
        let m = a.rotation.to_rotation_matrix().into_inner() - Matrix3::identity();
        let rhs = r * b.translation.vector - a.translation.vector;
        ata += m.transpose() * m;
        atb += m.transpose() * rhs;
    }
    ata.try_inverse().map(|inv| inv * atb).ok_or_else(|| CalibError::Degenerate {
        what: "hand-eye translation",
        why: "the rotations do not determine it".into(),
    })
}

fn tsai_lenz(pairs: &[(Pose, Pose)]) -> Result<Pose> {
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (a, b) in pairs {
        let pa = rodrigues_modified(&a.rotation);
        let pb = rodrigues_modified(&b.rotation);
        let m = (pa + pb).cross_matrix();
        ata += m.transpose() * m;
        atb += m.transpose() * (pb - pa);
    }
    let p_prime = ata
        .try_inverse()
        .map(|inv| inv * atb)
        .ok_or_else(|| CalibError::Degenerate { what: "Tsai–Lenz rotation", why: "singular system".into() })?;
    // P' = tan(θ/2) u.
    let n = p_prime.norm();
    let r = if n < 1e-15 {
        UnitQuaternion::identity()
    } else {
        UnitQuaternion::from_scaled_axis(p_prime / n * 2.0 * n.atan())
    };
    let t = translation(pairs, &r)?;
    Ok(Pose::from_parts(Translation3::from(t), r))
}

/// `2 sin(θ/2) u` of a rotation.
fn rodrigues_modified(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let angle = q.angle();
    if angle < 1e-15 {
        return Vector3::zeros();
    }
    q.scaled_axis() / angle * 2.0 * (angle / 2.0).sin()
}

fn park_martin(pairs: &[(Pose, Pose)]) -> Result<Pose> {
    let mut m = Matrix3::zeros();
    for (a, b) in pairs {
        m += b.rotation.scaled_axis() * a.rotation.scaled_axis().transpose();
    }
    let mtm = m.transpose() * m;
    let eig = mtm.symmetric_eigen();
    if eig.eigenvalues.iter().any(|&l| !(l > 1e-300)) {
        return Err(CalibError::Degenerate {
            what: "Park–Martin rotation",
            why: "the motions' axes span less than 3-D".into(),
        });
    }
    let inv_sqrt = eig.eigenvectors
        * Matrix3::from_diagonal(&eig.eigenvalues.map(|l| 1.0 / l.sqrt()))
        * eig.eigenvectors.transpose();
    let rot = nearest_rotation(&(inv_sqrt * m.transpose()));
    let r = UnitQuaternion::from_rotation_matrix(&rot);
    let t = translation(pairs, &r)?;
    Ok(Pose::from_parts(Translation3::from(t), r))
}

fn daniilidis(pairs: &[(Pose, Pose)]) -> Result<Pose> {
    let mut rows: Vec<[f64; 8]> = Vec::new();
    for (a, b) in pairs {
        let (qa, mut qb) = (*a.rotation.quaternion(), *b.rotation.quaternion());
        if qa.w * qb.w < 0.0 {
            qb = -qb;
        }
        let dual = |q: &Quaternion<f64>, t: &Vector3<f64>| Quaternion::new(0.0, t.x, t.y, t.z) * q * 0.5;
        let (da, db) = (dual(&qa, &a.translation.vector), dual(&qb, &b.translation.vector));
        let (va, vb) = (qa.imag(), qb.imag());
        let (vda, vdb) = (da.imag(), db.imag());
        let s1 = (va + vb).cross_matrix();
        let s2 = (vda + vdb).cross_matrix();
        let d1 = va - vb;
        let d2 = vda - vdb;
        for r in 0..3 {
            rows.push([d1[r], s1[(r, 0)], s1[(r, 1)], s1[(r, 2)], 0.0, 0.0, 0.0, 0.0]);
            rows.push([d2[r], s2[(r, 0)], s2[(r, 1)], s2[(r, 2)], d1[r], s1[(r, 0)], s1[(r, 1)], s1[(r, 2)]]);
        }
    }
    let t = DMatrix::from_fn(rows.len(), 8, |r, c| rows[r][c]);
    let eig = (t.transpose() * &t).symmetric_eigen();
    let mut order: Vec<usize> = (0..8).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let (v1, v2) = (eig.eigenvectors.column(order[0]).into_owned(), eig.eigenvectors.column(order[1]).into_owned());
    let (u1, w1) = (v1.rows(0, 4).into_owned(), v1.rows(4, 4).into_owned());
    let (u2, w2) = (v2.rows(0, 4).into_owned(), v2.rows(4, 4).into_owned());
    // λ1 v1 + λ2 v2 with |q| = 1 and q·q' = 0: s = λ1/λ2 solves a quadratic.
    let (a, b, c) = (u1.dot(&w1), u1.dot(&w2) + u2.dot(&w1), u2.dot(&w2));
    let norm = |s: f64| s * s * u1.dot(&u1) + 2.0 * s * u1.dot(&u2) + u2.dot(&u2);
    let candidates: Vec<f64> = if a.abs() < 1e-12 {
        if b.abs() < 1e-300 {
            vec![]
        } else {
            vec![-c / b]
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            vec![]
        } else {
            vec![(-b + disc.sqrt()) / (2.0 * a), (-b - disc.sqrt()) / (2.0 * a)]
        }
    };
    let mut best: Option<(f64, f64)> = None;
    for s in candidates {
        let v = norm(s);
        if v > 0.0 && best.is_none_or(|(_, bv)| v > bv) {
            best = Some((s, v));
        }
    }
    // The second null vector alone (λ1 = 0) when the quadratic has no useful root.
    let (l1, l2) = match best {
        Some((s, v)) => {
            let l2 = 1.0 / v.sqrt();
            (s * l2, l2)
        }
        None => (0.0, 1.0 / u2.norm().max(1e-300)),
    };
    let q = &u1 * l1 + &u2 * l2;
    let qd = &w1 * l1 + &w2 * l2;
    let rq = Quaternion::new(q[0], q[1], q[2], q[3]);
    let dq = Quaternion::new(qd[0], qd[1], qd[2], qd[3]);
    if !(rq.norm() > 0.5) {
        return Err(CalibError::Degenerate {
            what: "Daniilidis hand-eye",
            why: "no unit dual quaternion in the null space".into(),
        });
    }
    let t = dq * rq.conjugate() * 2.0;
    let r = UnitQuaternion::from_quaternion(rq);
    Ok(Pose::from_parts(Translation3::new(t.i, t.j, t.k), r))
}

/// Solves `A X = X B` for the stations' robot poses (`T_base_flange`) and board poses
/// (`T_cam_board`) with a closed-form method.
///
/// # Errors
/// [`CalibError::LengthMismatch`], [`CalibError::TooFew`] (under 3 stations), and
/// [`CalibError::Degenerate`] for motions that leave the result undetermined (no rotation,
/// or rotations about one axis only).
pub fn solve(mount: Mount, method: Method, t_base_flange: &[Pose], t_cam_board: &[Pose]) -> Result<HandEye> {
    check_inputs(t_base_flange, t_cam_board)?;
    let a = robot_side(mount, t_base_flange);
    let pairs = motions(&a, t_cam_board)?;
    let x = match method {
        Method::TsaiLenz => tsai_lenz(&pairs)?,
        Method::ParkMartin => park_martin(&pairs)?,
        Method::Daniilidis => daniilidis(&pairs)?,
    };
    let board = mean_pose(&a.iter().zip(t_cam_board).map(|(a, b)| a * x * b).collect::<Vec<_>>());
    let station_residuals = residuals(&a, t_cam_board, &x, &board);
    Ok(HandEye { x, board, station_residuals, station_rms: Vec::new() })
}

fn residuals(a: &[Pose], b: &[Pose], x: &Pose, board: &Pose) -> Vec<(Real, Real)> {
    a.iter()
        .zip(b)
        .map(|(a, b)| {
            let d = board.inverse() * (a * x * b);
            (d.translation.vector.norm(), d.rotation.angle().to_degrees())
        })
        .collect()
}

/// The chordal mean of poses: mean translation, nearest rotation to the mean matrix.
fn mean_pose(poses: &[Pose]) -> Pose {
    let n = poses.len().max(1) as f64;
    let t = poses.iter().fold(Vector3::zeros(), |s, p| s + p.translation.vector) / n;
    let m = poses.iter().fold(Matrix3::zeros(), |s, p| s + p.rotation.to_rotation_matrix().into_inner());
    let r = UnitQuaternion::from_rotation_matrix(&nearest_rotation(&m));
    Pose::from_parts(Translation3::from(t), r)
}

/// How far the measurements are trusted in [`refine`] (standard deviations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Image points, pixels per coordinate (e.g. the camera calibration's RMS / √2).
    pub pixel: Real,
    /// The robot's reported flange position, metres per axis.
    pub robot_m: Real,
    /// The robot's reported flange orientation, degrees per axis.
    pub robot_deg: Real,
}

impl Default for Noise {
    fn default() -> Self {
        Self { pixel: 0.1, robot_m: 1e-4, robot_deg: 0.01 }
    }
}

/// Reprojection of the board's points at every station through `X`, the board's pose and
/// each station's corrected flange pose, with the corrections' priors.
struct Stations<'a> {
    mount: Mount,
    flange: &'a [Pose],
    object: &'a [Point3],
    points: &'a [Vec<Point2>],
    camera: &'a CameraIntrinsics,
    noise: Noise,
}

impl Stations<'_> {
    fn corrected(&self, i: usize, p: &[f64]) -> Pose {
        let a = self.flange[i] * pose_of(&p[12 + 6 * i..]);
        match self.mount {
            Mount::EyeInHand => a,
            Mount::EyeToHand => a.inverse(),
        }
    }
}

impl Problem for Stations<'_> {
    fn blocks(&self) -> usize {
        2 * self.flange.len()
    }
    fn block_params(&self, b: usize, out: &mut Vec<usize>) {
        let n = self.flange.len();
        let i = b % n;
        if b < n {
            out.extend(0..12);
        }
        out.extend(12 + 6 * i..18 + 6 * i);
    }
    fn block_residuals(&self, b: usize, p: &[f64], out: &mut Vec<f64>) {
        let n = self.flange.len();
        if b >= n {
            let d = &p[12 + 6 * (b - n)..18 + 6 * (b - n)];
            let (sr, st) = (self.noise.robot_deg.to_radians().max(1e-12), self.noise.robot_m.max(1e-12));
            out.extend([d[0] / sr, d[1] / sr, d[2] / sr, d[3] / st, d[4] / st, d[5] / st]);
            return;
        }
        let (x, board) = (pose_of(&p[0..6]), pose_of(&p[6..12]));
        let t_cam_board = x.inverse() * self.corrected(b, p).inverse() * board;
        let s = self.noise.pixel.max(1e-12);
        for (o, m) in self.object.iter().zip(&self.points[b]) {
            match self.camera.project(&(t_cam_board * o)) {
                Some(q) => {
                    out.push((q.x - m.x) / s);
                    out.push((q.y - m.y) / s);
                }
                None => {
                    out.push(1e3);
                    out.push(1e3);
                }
            }
        }
    }
}

/// Refines a hand-eye estimate by maximum likelihood over everything measured: `X`, the
/// board's fixed pose and a correction of every reported flange pose, weighing the
/// reprojection errors of the board's points and the corrections by their standard
/// deviations (`noise`); the camera's intrinsics are held.
///
/// Reprojection error alone would take the robot's poses as exact: its rotation noise (0.01°
/// swings a board 0.6 m away by 0.2 px, ten times the corners' noise) would then pass into
/// `X`, and the refined estimate could be worse than the closed form's.
///
/// `t_cam_board[i]` is the board's pose measured at station i (for the residuals),
/// `points[i]` its detected image points in board order, `object` the board's points in its
/// frame.
///
/// # Errors
/// [`CalibError::LengthMismatch`] when the stations, points and board do not match.
#[allow(clippy::too_many_arguments)]
pub fn refine(
    mount: Mount,
    start: &HandEye,
    t_base_flange: &[Pose],
    t_cam_board: &[Pose],
    camera: &CameraIntrinsics,
    object: &[Point3],
    points: &[Vec<Point2>],
    noise: &Noise,
) -> Result<HandEye> {
    check_inputs(t_base_flange, t_cam_board)?;
    if points.len() != t_base_flange.len() {
        return Err(CalibError::LengthMismatch {
            what: "stations' points against robot poses",
            a: points.len(),
            b: t_base_flange.len(),
        });
    }
    if let Some(p) = points.iter().find(|p| p.len() != object.len()) {
        return Err(CalibError::LengthMismatch {
            what: "a station's points against the board's",
            a: p.len(),
            b: object.len(),
        });
    }
    for (name, v) in
        [("pixel noise", noise.pixel), ("robot noise (m)", noise.robot_m), ("robot noise (deg)", noise.robot_deg)]
    {
        if !(v.is_finite() && v > 0.0) {
            return Err(CalibError::InvalidParameter { name, value: v, reason: "must be finite and > 0" });
        }
    }
    let mut params = params_of(&start.x).to_vec();
    params.extend(params_of(&start.board));
    params.extend(std::iter::repeat_n(0.0, 6 * t_base_flange.len()));
    let problem = Stations { mount, flange: t_base_flange, object, points, camera, noise: *noise };
    let sol = lm::minimize(&problem, &params, &[], 100);
    let (x, board) = (pose_of(&sol.params[0..6]), pose_of(&sol.params[6..12]));
    let r = lm::residuals(&problem, &sol.params);
    let per = 2 * object.len();
    let station_rms = r[..per * t_base_flange.len()]
        .chunks(per)
        .map(|c| noise.pixel * (c.iter().map(|v| v * v).sum::<f64>() / object.len() as f64).sqrt())
        .collect();
    let a = robot_side(mount, t_base_flange);
    let station_residuals = residuals(&a, t_cam_board, &x, &board);
    Ok(HandEye { x, board, station_residuals, station_rms })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stations(n: usize) -> (Pose, Pose, Vec<Pose>, Vec<Pose>) {
        let x =
            Pose::from_parts(Translation3::new(0.03, -0.02, 0.09), UnitQuaternion::from_euler_angles(0.1, -0.2, 1.4));
        let board =
            Pose::from_parts(Translation3::new(0.6, 0.1, 0.0), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3));
        let mut flange = Vec::new();
        let mut cam = Vec::new();
        for k in 0..n {
            let a = k as f64;
            let f = Pose::from_parts(
                Translation3::new(0.5 + 0.1 * (0.7 * a).sin(), 0.1 * (1.3 * a).cos(), 0.5 + 0.05 * a.sin()),
                UnitQuaternion::from_euler_angles(3.1 + 0.3 * (0.9 * a).sin(), 0.3 * (1.7 * a).cos(), 0.5 * a),
            );
            flange.push(f);
            cam.push((f * x).inverse() * board);
        }
        (x, board, flange, cam)
    }

    #[test]
    fn every_method_solves_exact_stations() {
        let (x, board, flange, cam) = stations(8);
        for m in Method::ALL {
            let h = solve(Mount::EyeInHand, m, &flange, &cam).unwrap();
            let d = x.inverse() * h.x;
            assert!(d.translation.vector.norm() < 1e-9 && d.rotation.angle() < 1e-9, "{m:?}: {d:?}");
            assert!((board.inverse() * h.board).translation.vector.norm() < 1e-9);
            assert!(h.station_residuals.iter().all(|r| r.0 < 1e-9));
        }
    }

    #[test]
    fn eye_to_hand_is_the_inverse_problem() {
        // A fixed camera at X = T_base_cam, the board on the flange at T_flange_board.
        let (x, t_flange_board, flange, _) = stations(8);
        let cam: Vec<Pose> = flange.iter().map(|f| x.inverse() * f * t_flange_board).collect();
        for m in Method::ALL {
            let h = solve(Mount::EyeToHand, m, &flange, &cam).unwrap();
            assert!((x.inverse() * h.x).translation.vector.norm() < 1e-9, "{m:?}");
        }
    }

    #[test]
    fn degenerate_motions_are_named() {
        let (_, _, flange, cam) = stations(8);
        // Pure translations of the flange.
        let still: Vec<Pose> = flange.iter().map(|f| Pose::from_parts(f.translation, flange[0].rotation)).collect();
        let e = solve(Mount::EyeInHand, Method::TsaiLenz, &still, &cam).unwrap_err();
        assert!(e.to_string().contains("rotate"), "{e}");
        // Rotations about one axis.
        let one: Vec<Pose> = (0..6)
            .map(|k| {
                Pose::from_parts(
                    Translation3::new(0.1 * k as f64, 0.0, 0.5),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3 * k as f64),
                )
            })
            .collect();
        let e = solve(Mount::EyeInHand, Method::ParkMartin, &one, &cam[..6]).unwrap_err();
        assert!(e.to_string().contains("same axis"), "{e}");
        assert!(matches!(
            solve(Mount::EyeInHand, Method::Daniilidis, &flange[..2], &cam[..2]),
            Err(CalibError::TooFew { .. })
        ));
        assert!(matches!(
            solve(Mount::EyeInHand, Method::Daniilidis, &flange[..4], &cam[..3]),
            Err(CalibError::LengthMismatch { .. })
        ));
    }
}
