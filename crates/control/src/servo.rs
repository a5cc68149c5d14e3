//! The eye-in-hand servoing laws of [`crate::automaton::servoing_task`] and the damped
//! least squares that turns a twist into joint rates.
//!
//! - **Four-point IBVS** (Chaumette and Hutchinson): all six camera velocities from the image
//!   errors of a known face's four corners, with the mean of the current and the goal
//!   interaction matrices ([`ibvs_four_points`]).
//! - **The paper's centroid law** (eqs. 6–7): pitch and yaw to centre the part, advance along
//!   the optical axis until its image area reaches the pre-grasp area; then the tool is turned
//!   perpendicular to the table while re-centring by translation (eqs. 8–9).
//! - **The paper's pre-grasp** as it wrote it ([`crate::automaton::paper_servoing_task`]):
//!   the wrist's joints 4 and 5 driven in joint space to the tool perpendicular to the table
//!   (eq. 9: θ₄ → 0, θ₅ → −π − θ₂ − θ₃ in binpick's Puma 560 model), the part re-centred by
//!   translation alone (eq. 8) in a mode of its own.
//! - Shift the gripper to where the camera saw the part, descend until contact, close along
//!   the part's major axis.
//!
//! [`servo_command`] gives each mode's twist; [`flange_twist`] moves it to the flange and
//! [`dls_joint_rates`] solves the Jacobian with joints locked at a margin from their limits.
//! The simulator (`binpick_sim::servo`) only renders, senses and steps.

use binpick_core::{wrap_angle, CameraIntrinsics, Point3, Pose, Real, UnitQuaternion, Vector3};

use crate::error::{ControlError, Result};
use crate::kinematics::Chain;

type Matrix6 = binpick_core::nalgebra::Matrix6<Real>;
/// A twist (v, ω) or a 6-vector of joint-space quantities.
pub type Vector6 = binpick_core::nalgebra::Vector6<Real>;

/// How close to a limit a joint may come in one control step, radians (metres for a prismatic
/// joint).
const LIMIT_MARGIN: Real = 0.02;

/// Whether joint `k` moving at `rate` from `q` would pass within [`LIMIT_MARGIN`] of one of its
/// limits, towards it, in the next `dt`.
fn heads_past_limit(chain: &Chain, q: &[Real], k: usize, rate: Real, dt: Real) -> bool {
    let next = q[k] + rate * dt;
    let [lo, hi] = chain.joints[k].limits;
    (rate < 0.0 && next < lo + LIMIT_MARGIN) || (rate > 0.0 && next > hi - LIMIT_MARGIN)
}

/// The joint rates of a law's command: a joint-space law's own rates, each joint that would
/// pass within 0.02 rad of a limit in the next `dt` stopped; else the twist at the flange
/// ([`flange_twist`]) through [`dls_joint_rates`]. With whether any joint was held.
pub fn command_joint_rates(
    cmd: &ServoCommand,
    chain: &Chain,
    q: &[Real],
    (t_world_flange, t_world_cam, tcp): (&Pose, &Pose, &Point3),
    dt: Real,
) -> (Vec<Real>, bool) {
    let Some(rates) = cmd.joint_rates else {
        return dls_joint_rates(chain, q, &flange_twist(cmd, t_world_flange, t_world_cam, tcp), dt);
    };
    let mut limited = false;
    let dq = (0..q.len())
        .map(|k| {
            let r = rates.get(k).copied().unwrap_or(0.0);
            let stop = heads_past_limit(chain, q, k, r, dt);
            limited |= stop;
            if stop {
                0.0
            } else {
                r
            }
        })
        .collect();
    (dq, limited)
}

/// Joint rates that realise the flange twist `twist` (base frame; v then ω) by the damped
/// pseudo-inverse of the Jacobian (damping 10⁻⁴), within the joint limits: a joint that would
/// pass within 0.02 rad of a limit in the next `dt` while moving towards it is locked (its
/// column removed) and the rest solved again. Returns the rates and whether any joint was
/// locked; zero rates where the Jacobian cannot be computed.
pub fn dls_joint_rates(chain: &Chain, q: &[Real], twist: &Vector6, dt: Real) -> (Vec<Real>, bool) {
    let Ok(j) = chain.jacobian(q) else { return (vec![0.0; q.len()], false) };
    let mut locked = vec![false; q.len()];
    let mut any = false;
    loop {
        let mut jl = j.clone();
        for (k, &l) in locked.iter().enumerate() {
            if l {
                jl.column_mut(k).fill(0.0);
            }
        }
        let a: Matrix6 = &jl * jl.transpose() + Matrix6::identity() * 1e-4;
        let Some(ch) = a.cholesky() else { return (vec![0.0; q.len()], any) };
        let dq: Vec<Real> = (jl.transpose() * ch.solve(twist)).iter().copied().collect();
        let mut new_lock = false;
        for k in 0..chain.joints.len() {
            if !locked[k] && heads_past_limit(chain, q, k, dq[k], dt) {
                locked[k] = true;
                new_lock = true;
            }
        }
        if !new_lock {
            return (dq, any);
        }
        any = true;
    }
}

/// The classic image-based law on four points (Chaumette and Hutchinson): the camera twist
/// (v, ω, camera frame) that moves the points `s` (pixels, depths `z`) to `goal` (depths
/// `z_goal`) with gain `gain`, using the mean of the current and the goal interaction
/// matrices, which behaves well for large rotations about the optical axis.
pub fn ibvs_four_points(
    camera: &CameraIntrinsics,
    s: &[(Real, Real); 4],
    z: Real,
    goal: &[(Real, Real); 4],
    z_goal: Real,
    gain: Real,
) -> Vector6 {
    let mut l = binpick_core::nalgebra::SMatrix::<Real, 8, 6>::zeros();
    let mut e = binpick_core::nalgebra::SVector::<Real, 8>::zeros();
    let norm = |p: (Real, Real)| ((p.0 - camera.cx) / camera.fx, (p.1 - camera.cy) / camera.fy);
    for i in 0..4 {
        let (x, y) = norm(s[i]);
        let (xg, yg) = norm(goal[i]);
        for ((px, py), depth) in [((x, y), z), ((xg, yg), z_goal)] {
            let rows = [
                [-1.0 / depth, 0.0, px / depth, px * py, -(1.0 + px * px), py],
                [0.0, -1.0 / depth, py / depth, 1.0 + py * py, -px * py, -px],
            ];
            for (r, row) in rows.iter().enumerate() {
                for (c, &value) in row.iter().enumerate() {
                    l[(2 * i + r, c)] += 0.5 * value;
                }
            }
        }
        e[2 * i] = x - xg;
        e[2 * i + 1] = y - yg;
    }
    let lt = l.transpose();
    let Some(ch) = (lt * l + Matrix6::identity() * 1e-9).cholesky() else { return Vector6::zeros() };
    -gain * ch.solve(&(lt * e))
}

/// The four-point goal: a known face centred in the image at a depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FourPointGoal {
    /// The face's corners in the goal image, pixels, in the vision's order.
    pub corners: [(Real, Real); 4],
    /// The face's depth at the goal, metres.
    pub depth: Real,
}

/// What a servoing law reads: the vision's features of the part and where the arm is.
#[derive(Debug, Clone, Copy)]
pub struct ServoInputs<'a> {
    /// The flange camera.
    pub camera: &'a CameraIntrinsics,
    /// The part's image area, pixels (0 when not seen).
    pub area: Real,
    /// Its centroid, pixels (the image centre when not seen).
    pub centroid: (Real, Real),
    /// The known face's four corners, when the whole face is in view.
    pub corners: Option<[(Real, Real); 4]>,
    /// The part's depth from its image area, metres.
    pub depth: Real,
    /// The four-point goal.
    pub goal: &'a FourPointGoal,
    /// The image area at which pre-grasp begins, pixels.
    pub area_goal: Real,
    /// `T_world_flange`.
    pub t_world_flange: Pose,
    /// `T_world_cam`.
    pub t_world_cam: Pose,
    /// The tool centre point, world frame.
    pub tcp: Point3,
    /// Where the gripper is to go and the jaws' yaw there (set on entering `shift`).
    pub shift_target: Option<(Point3, Real)>,
    /// The arm's joint values (the joint-space law reads θ₂ to θ₅ of a Puma 560).
    pub q: &'a [Real],
}

/// Which point a command's linear velocity is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TwistPoint {
    /// The camera's centre.
    Camera,
    /// The tool centre point.
    Tool,
}

/// A law's output: a world-frame twist of `at` (or joint rates), and whether to close the
/// gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoCommand {
    /// Joint rates, rad/s, for a law that works in joint space; the twist is then zero.
    pub joint_rates: Option<Vector6>,
    /// Linear velocity of `at`, m/s.
    pub v: Vector3,
    /// Angular velocity, rad/s.
    pub w: Vector3,
    /// The point `v` is for.
    pub at: TwistPoint,
    /// Close the jaws.
    pub close: bool,
}

/// The jaws' yaw error to `yaw` (mod π, in [−π/2, π/2)) for a tool whose x is `x_tool`.
fn yaw_error(yaw: Real, x_tool: &Vector3) -> Real {
    use std::f64::consts::{FRAC_PI_2, PI};
    (yaw - x_tool.y.atan2(x_tool.x) + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2
}

/// The command of the servoing law `law` (one of [`crate::automaton::SERVOING_LAWS`]).
///
/// # Errors
/// [`ControlError::UnknownLaw`] for a law this module does not implement.
pub fn servo_command(law: &str, i: &ServoInputs) -> Result<ServoCommand> {
    let (c, (cu, cv)) = (i.camera, i.centroid);
    let r_wc: UnitQuaternion = i.t_world_cam.rotation;
    let z_tool = i.t_world_flange.rotation * Vector3::z();
    let upright = z_tool.cross(&-Vector3::z()) * 2.0;
    let (mut v, mut w, mut at, mut close) = (Vector3::zeros(), Vector3::zeros(), TwistPoint::Camera, false);
    match law {
        "ibvs_four_points" => {
            // All six camera velocities from the four corners (none when a corner is lost:
            // the automaton's data transition then falls back to the centroid law).
            if let Some(s) = &i.corners {
                let tw = ibvs_four_points(c, s, i.depth, &i.goal.corners, i.goal.depth, 1.0);
                let (vc, wc) = (Vector3::new(tw[0], tw[1], tw[2]), Vector3::new(tw[3], tw[4], tw[5]));
                v = r_wc * (vc * (0.15 / vc.norm().max(0.15)));
                w = r_wc * (wc * (1.0 / wc.norm().max(1.0)));
            }
        }
        "center_pitch_yaw_advance_z" => {
            // Pitch/yaw to centre (eq. 6), advance along the optical axis (eq. 7).
            w = r_wc * (Vector3::new(-(cv - c.cy) / c.fy, (cu - c.cx) / c.fx, 0.0) * 2.0);
            let advance = 0.12 * (1.0 - i.area / i.area_goal).clamp(0.0, 1.0);
            v = r_wc * Vector3::new(0.0, 0.0, advance);
        }
        "perpendicular_joint_space" => {
            // Eq. 9: θ̇₄₅ = K [θ₅* − θ₅, −θ₄], θ₅* = −π − θ₂ − θ₃ (the tool along −z when
            // θ₄ = 0), on a 6-joint arm.
            let [_, q2, q3, q4, q5, _] = i.q[..] else {
                return Err(ControlError::JointCount {
                    what: "perpendicular_joint_space",
                    expected: 6,
                    got: i.q.len(),
                });
            };
            let e5 = wrap_angle(-std::f64::consts::PI - q2 - q3 - q5);
            let mut rates = Vector6::zeros();
            rates[3] = (-2.0 * wrap_angle(q4)).clamp(-1.0, 1.0);
            rates[4] = (2.0 * e5).clamp(-1.0, 1.0);
            return Ok(ServoCommand { joint_rates: Some(rates), v, w, at, close });
        }
        "recenter_xy" => {
            // Eq. 8: re-centre by translation across the optical axis, orientation held.
            v = r_wc * (Vector3::new((cu - c.cx) / c.fx * i.depth, (cv - c.cy) / c.fy * i.depth, 0.0) * 3.0);
        }
        "perpendicular_and_recenter" => {
            // Turn the tool towards vertical (eq. 9's goal) and re-centre by translation
            // across the optical axis (eq. 8).
            w = upright;
            v = r_wc * (Vector3::new((cu - c.cx) / c.fx * i.depth, (cv - c.cy) / c.fy * i.depth, 0.0) * 3.0);
        }
        "move_gripper_to_camera" => {
            at = TwistPoint::Tool;
            if let Some((p, yaw)) = i.shift_target {
                v = (p.coords - i.tcp.coords) * 4.0;
                v.z = 0.0;
                let x_tool = i.t_world_flange.rotation * Vector3::x();
                w = Vector3::new(0.0, 0.0, 3.0 * yaw_error(yaw, &x_tool)) + upright;
            }
        }
        "descend_until_contact" => {
            at = TwistPoint::Tool;
            v = Vector3::new(0.0, 0.0, -0.05);
            w = upright;
        }
        "close_along_major_axis" => close = true,
        "hold" => {}
        other => {
            return Err(ControlError::UnknownLaw {
                mode: String::new(),
                law: other.into(),
                known: crate::automaton::SERVOING_LAWS.iter().map(|l| (*l).to_string()).collect(),
            })
        }
    }
    Ok(ServoCommand { joint_rates: None, v, w, at, close })
}

/// Where the camera's optical axis meets the part (at `depth`, through the centroid) and the
/// jaws' yaw that lies along the part's image axis `axis` seen from above: the `shift` mode's
/// target, at the tool's current height `tcp_z`.
pub fn shift_target(
    camera: &CameraIntrinsics,
    centroid: (Real, Real),
    depth: Real,
    axis: Real,
    t_world_cam: &Pose,
    tcp_z: Real,
) -> (Point3, Real) {
    let (cu, cv) = centroid;
    let p_cam = Point3::new((cu - camera.cx) / camera.fx * depth, (cv - camera.cy) / camera.fy * depth, depth);
    let p = t_world_cam * p_cam;
    let cam_x = t_world_cam.rotation * Vector3::x();
    let yaw_cam = cam_x.y.atan2(cam_x.x);
    (Point3::new(p.x, p.y, tcp_z), yaw_cam - axis)
}

/// The flange's twist (base frame, v then ω) for `cmd`: the Jacobian is the flange's, so the
/// linear part moves from the command's point to the flange's origin.
pub fn flange_twist(cmd: &ServoCommand, t_world_flange: &Pose, t_world_cam: &Pose, tcp: &Point3) -> Vector6 {
    let ref_point = match cmd.at {
        TwistPoint::Tool => tcp.coords,
        TwistPoint::Camera => t_world_cam.translation.vector,
    };
    let v = cmd.v + cmd.w.cross(&(t_world_flange.translation.vector - ref_point));
    Vector6::new(v.x, v.y, v.z, cmd.w.x, cmd.w.y, cmd.w.z)
}

/// The jaws' roll error (mod π) of a tool whose x is `x_tool` against a part's yaw, radians.
pub fn roll_error(x_tool: &Vector3, part_yaw: Real) -> Real {
    use std::f64::consts::{FRAC_PI_2, PI};
    ((x_tool.y.atan2(x_tool.x) - part_yaw + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2).abs()
}

#[cfg(test)]
mod tests {
    use super::*;
    use binpick_core::Translation3;

    fn camera() -> CameraIntrinsics {
        CameraIntrinsics { fx: 300.0, fy: 300.0, cx: 159.5, cy: 119.5, width: 320, height: 240, distortion: None }
    }

    fn project(c: &CameraIntrinsics, p: &Point3) -> (Real, Real) {
        (c.fx * p.x / p.z + c.cx, c.fy * p.y / p.z + c.cy)
    }

    /// Eq. 9 in joint space drives θ₄ to 0 and θ₅ to −π − θ₂ − θ₃: there, whatever θ₁, θ₂,
    /// θ₃ and θ₆, the Puma's tool looks straight down; followed from a tilted wrist, the law
    /// gets there.
    #[test]
    fn the_joint_space_pregrasp_makes_the_tool_perpendicular() {
        let chain = Chain::puma560();
        let down = |q: &[Real]| (chain.fk(q).unwrap().rotation * Vector3::z()).angle(&-Vector3::z());
        for (q1, q2, q3, q6) in [(0.33, 0.98, -3.58, 0.33), (-0.4, 0.7, -3.2, 1.5), (1.0, 1.2, -3.9, -2.0)] {
            assert!(down(&[q1, q2, q3, 0.0, -std::f64::consts::PI - q2 - q3, q6]) < 1e-9);
        }
        let mut q = vec![0.33, 0.98, -3.58, 0.15, -0.35, 0.33];
        let before = down(&q);
        let (cam, goal) = (camera(), FourPointGoal { corners: [(0.0, 0.0); 4], depth: 0.3 });
        for _ in 0..400 {
            let cmd =
                servo_command("perpendicular_joint_space", &inputs(&cam, &goal, &q, chain.fk(&q).unwrap())).unwrap();
            let rates = cmd.joint_rates.unwrap();
            assert_eq!((cmd.v, cmd.w), (Vector3::zeros(), Vector3::zeros()));
            for (k, qk) in q.iter_mut().enumerate() {
                *qk += rates[k] * 0.01;
            }
        }
        assert!(before > 0.1 && down(&q) < 1e-3, "{before} -> {}", down(&q));
        // A 5-joint arm has no such wrist.
        assert!(servo_command("perpendicular_joint_space", &inputs(&cam, &goal, &q[..5], Pose::identity())).is_err());
    }

    fn inputs<'a>(camera: &'a CameraIntrinsics, goal: &'a FourPointGoal, q: &'a [Real], t: Pose) -> ServoInputs<'a> {
        ServoInputs {
            camera,
            area: 1000.0,
            centroid: (camera.cx, camera.cy),
            corners: None,
            depth: 0.3,
            goal,
            area_goal: 9000.0,
            t_world_flange: t,
            t_world_cam: t,
            tcp: Point3::origin(),
            shift_target: None,
            q,
        }
    }

    /// For a small displacement of the camera from the goal, the four-point law asks for the
    /// displacement back: e ≈ L·δ, so −L⁺e ≈ −δ.
    #[test]
    fn four_point_law_undoes_a_small_camera_displacement() {
        let c = camera();
        let z_goal = 0.13;
        let corners =
            [(0.03, 0.015), (-0.03, 0.015), (-0.03, -0.015), (0.03, -0.015)].map(|(x, y)| Point3::new(x, y, z_goal));
        let goal = corners.map(|p| project(&c, &p));
        for delta in [
            Vector6::new(0.002, 0.0, 0.0, 0.0, 0.0, 0.0),
            Vector6::new(0.0, -0.001, 0.003, 0.0, 0.0, 0.0),
            Vector6::new(0.0, 0.0, 0.0, 0.004, -0.003, 0.01),
            Vector6::new(0.001, 0.001, -0.002, -0.002, 0.003, -0.01),
        ] {
            let t_goal_cam = Pose::from_parts(
                Translation3::new(delta[0], delta[1], delta[2]),
                UnitQuaternion::from_scaled_axis(Vector3::new(delta[3], delta[4], delta[5])),
            );
            let s = corners.map(|p| project(&c, &(t_goal_cam.inverse() * p)));
            let tw = ibvs_four_points(&c, &s, z_goal - delta[2], &goal, z_goal, 1.0);
            let err = (tw + delta).norm();
            assert!(err < 0.08 * delta.norm(), "twist {tw:?} for displacement {delta:?}");
        }
        let still = ibvs_four_points(&c, &goal, z_goal, &goal, z_goal, 1.0);
        assert!(still.norm() < 1e-12);
    }

    #[test]
    fn a_joint_at_its_limit_is_held() {
        let chain = Chain::puma560();
        let mut q = vec![0.33, 0.98, -3.58, 0.0, -0.54, 0.33];
        q[0] = chain.joints[0].limits[1] - 0.01;
        // Turning about the base's z needs q1 to grow.
        let (dq, limited) = dls_joint_rates(&chain, &q, &Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.5), 0.01);
        assert!(limited);
        assert_eq!(dq[0], 0.0);
        let (dq, limited) = dls_joint_rates(&chain, &q, &Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, -0.5), 0.01);
        assert!(!limited);
        assert!(dq[0] < 0.0);
    }

    /// The centroid law turns towards an off-centre part and advances until the area is
    /// reached; the shift moves the tool towards its target; an unknown law is refused.
    #[test]
    fn each_law_moves_the_way_its_equation_says() {
        let c = camera();
        let goal = FourPointGoal { corners: [(0.0, 0.0); 4], depth: 0.2 };
        let i = ServoInputs {
            camera: &c,
            area: 1000.0,
            centroid: (c.cx + 40.0, c.cy),
            corners: None,
            depth: 0.3,
            goal: &goal,
            area_goal: 9000.0,
            t_world_flange: Pose::identity(),
            t_world_cam: Pose::identity(),
            tcp: Point3::origin(),
            shift_target: Some((Point3::new(0.01, 0.0, 0.0), 0.0)),
            q: &[],
        };
        let m = servo_command("center_pitch_yaw_advance_z", &i).unwrap();
        // A part right of centre: yaw about the camera's y towards it, and advance along z.
        assert!(m.w.y > 0.0 && m.w.x.abs() < 1e-12 && m.v.z > 0.0);
        let full = servo_command("center_pitch_yaw_advance_z", &ServoInputs { area: 9000.0, ..i }).unwrap();
        assert_eq!(full.v.z, 0.0);
        let s = servo_command("move_gripper_to_camera", &i).unwrap();
        assert!(s.v.x > 0.0 && s.at == TwistPoint::Tool);
        assert!(servo_command("close_along_major_axis", &i).unwrap().close);
        assert!(matches!(servo_command("ibvs", &i), Err(ControlError::UnknownLaw { .. })));
        // The flange's twist of a pure rotation about the tool point moves the flange.
        let rot = ServoCommand {
            joint_rates: None,
            v: Vector3::zeros(),
            w: Vector3::z(),
            at: TwistPoint::Tool,
            close: false,
        };
        let tw = flange_twist(&rot, &Pose::identity(), &Pose::identity(), &Point3::new(0.0, 0.0, 0.1));
        assert!((tw[1] - 0.0).abs() < 1e-12 && (tw[5] - 1.0).abs() < 1e-12);
        let tw = flange_twist(&rot, &Pose::identity(), &Pose::identity(), &Point3::new(0.1, 0.0, 0.0));
        assert!((tw[1] + 0.1).abs() < 1e-12);
    }
}
