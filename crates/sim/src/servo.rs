//! Eye-in-hand servoing trials (the servoing paper's task, simulated): a Puma 560 with a
//! camera on its flange approaches a flat part on a table, turns its tool perpendicular to the
//! table, moves the gripper to the camera's place, descends until the force sensor reports
//! contact, and closes along the part's major axis. The mode switches run on
//! `binpick_control::automaton` with the paper's task (`servoing_task`).
//!
//! Each control step renders the flange camera's view (binpick's rasteriser), adds image
//! noise, segments the part by its brightness, and takes its centroid, area and second-order
//! moments; the laws (camera-frame twists, proportional as in the paper) become joint rates
//! through the damped pseudo-inverse of the robot Jacobian. The force-torque sensor is a
//! spring: contact force grows with the gripper's penetration of the part's top face.

use std::time::Instant;

use binpick_control::automaton::{servoing_task, Automaton};
use binpick_control::Chain;
use binpick_core::{
    CameraIntrinsics, Matrix3, Mesh, Point3, Pose, Real, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use crate::render::{render, RenderItem, RenderOptions};

type Matrix6 = binpick_core::nalgebra::Matrix6<Real>;
type Vector6 = binpick_core::nalgebra::Vector6<Real>;

/// Settings of the trials.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoOptions {
    /// Control period, seconds.
    pub dt: Real,
    /// Give up after this long, seconds.
    pub timeout: Real,
    /// Image noise, grey levels.
    pub noise: Real,
}

impl Default for ServoOptions {
    fn default() -> Self {
        Self { dt: 0.01, timeout: 20.0, noise: 6.0 }
    }
}

/// The outcome of one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoTrial {
    /// Seed.
    pub seed: u64,
    /// Final horizontal distance from the gripper's centre to the part's, metres.
    pub position_error: Real,
    /// Final angle of the tool axis from vertical, radians.
    pub tilt_error: Real,
    /// Final angle between the jaws and the part's major axis (mod π), radians.
    pub roll_error: Real,
    /// Whether it ended in `done` within the timeout with the errors inside 2 mm, 0.5° and 5°.
    pub success: bool,
    /// Control steps per second of wall time (rendering and vision included).
    pub loop_hz: Real,
    /// Simulated time, seconds.
    pub time: Real,
    /// The mode switches: (time, from, to).
    pub trace: Vec<(Real, String, String)>,
}

fn twist_to_joints(chain: &Chain, q: &[Real], twist: &Vector6) -> Vec<Real> {
    let j = chain.jacobian(q).unwrap_or_else(|_| binpick_control::kinematics::Jacobian::zeros(q.len()));
    let a: Matrix6 = &j * j.transpose() + Matrix6::identity() * 1e-4;
    let Some(ch) = a.cholesky() else { return vec![0.0; q.len()] };
    let dq = j.transpose() * ch.solve(twist);
    dq.iter().copied().collect()
}

/// Runs one trial (see the module docs).
pub fn run_trial(seed: u64, o: &ServoOptions) -> ServoTrial {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let chain = Chain::puma560();
    let t_flange_cam = Pose::from_parts(Translation3::new(0.05, 0.0, 0.0), UnitQuaternion::identity());
    let t_flange_tcp = Pose::from_parts(Translation3::new(0.0, 0.0, 0.12), UnitQuaternion::identity());
    let camera =
        CameraIntrinsics { fx: 300.0, fy: 300.0, cx: 159.5, cy: 119.5, width: 320, height: 240, distortion: None };
    // The table top at z = 0.2 (base frame), a 60 x 30 x 10 mm part on it.
    let table_z = 0.2;
    let half = Vector3::new(0.03, 0.015, 0.005);
    let part_xy = (rng.random_range(0.45..0.6), rng.random_range(-0.12..0.12));
    let part_yaw: Real = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let t_world_part = Pose::from_parts(
        Translation3::new(part_xy.0, part_xy.1, table_z + half.z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), part_yaw),
    );
    let part = Mesh::cuboid(half);
    let table = crate::shapes::plane(2.0);
    let t_world_table = Pose::translation(0.0, 0.0, table_z);
    // Start: the flange 0.45 m above the table near the part, tilted up to 12°, looking down.
    let down = Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0));
    let tilt = UnitQuaternion::from_scaled_axis(Vector3::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.2..0.2),
        rng.random_range(-1.0..1.0),
    ));
    let start = Pose::from_parts(
        Translation3::new(
            part_xy.0 - 0.05 + rng.random_range(-0.04..0.04),
            part_xy.1 + rng.random_range(-0.04..0.04),
            table_z + 0.45,
        ),
        tilt * UnitQuaternion::from_rotation_matrix(&down),
    );
    let mut q = match chain.ik(&start, Some(&[0.0, 0.8, -2.6, 0.0, -0.3, 0.0]), &Default::default()) {
        Ok(s) => s.q,
        Err(_) => vec![0.0, 0.8, -2.6, 0.0, -0.3, 0.0],
    };
    let mut automaton = Automaton::new(&servoing_task()).expect("the built-in task is valid");
    let area_goal = 9000.0;
    let mut shift_target: Option<(Point3, Real)> = None;
    let mut t = 0.0;
    let (mut steps, wall) = (0usize, Instant::now());
    let mut closed = false;
    let mut last_axis = 0.0;
    while t < o.timeout && automaton.mode() != "done" {
        let t_world_flange = chain.fk(&q).unwrap_or_else(|_| Pose::identity());
        let t_world_cam = t_world_flange * t_flange_cam;
        let t_cam_world = t_world_cam.inverse();
        let items = [
            RenderItem { mesh: &part, pose: t_cam_world * t_world_part, id: 1 },
            RenderItem { mesh: &table, pose: t_cam_world * t_world_table, id: 2 },
        ];
        let buf = render(&camera, &items, &RenderOptions::default());
        // The image: a bright part on a dark table, with noise; segmented by brightness.
        let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy, mut zsum) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (k, &id) in buf.instance.iter().enumerate() {
            let base = if id == 1 { 200.0 } else { 70.0 };
            let g: Real = StandardNormal.sample(&mut rng);
            if base + o.noise * g > 135.0 {
                let (u, v) = ((k % 320) as Real, (k / 320) as Real);
                n += 1.0;
                sx += u;
                sy += v;
                sxx += u * u;
                syy += v * v;
                sxy += u * v;
                if buf.depth[k].is_finite() {
                    zsum += buf.depth[k];
                }
            }
        }
        let seen = n > 30.0;
        let (cu, cv) = if seen { (sx / n, sy / n) } else { (camera.cx, camera.cy) };
        let depth = if seen { zsum / n } else { 0.4 };
        // Major axis from the second-order central moments.
        if seen {
            let (mxx, myy, mxy) = (sxx / n - cu * cu, syy / n - cv * cv, sxy / n - cu * cv);
            last_axis = 0.5 * (2.0 * mxy).atan2(mxx - myy);
        }
        let z_tool = t_world_flange.rotation * Vector3::z();
        let tilt_now = z_tool.angle(&-Vector3::z());
        let tcp = t_world_flange * t_flange_tcp;
        let penetration = (table_z + 2.0 * half.z) - (tcp.translation.z);
        let force = (penetration.max(0.0) * 20000.0).min(200.0);
        let offset = ((cu - camera.cx).powi(2) + (cv - camera.cy).powi(2)).sqrt();
        let signals = [
            ("points", if seen { 4.0 } else { 0.0 }),
            ("area", n),
            ("area_grasp", area_goal),
            ("tilt", tilt_now),
            ("offset", offset),
            (
                "arrived",
                shift_target.map_or(0.0, |(p, _)| {
                    if (tcp.translation.vector - p.coords).xy().norm() < 0.0003 {
                        1.0
                    } else {
                        0.0
                    }
                }),
            ),
            ("force", force),
            ("contact_force", 5.0),
            ("closed", if closed { 1.0 } else { 0.0 }),
        ]
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
        if let Ok(Some(s)) = automaton.step(t, &signals) {
            if s.to == "shift" {
                // Where the camera's optical axis meets the part: the gripper's goal.
                let p_cam =
                    Point3::new((cu - camera.cx) / camera.fx * depth, (cv - camera.cy) / camera.fy * depth, depth);
                let p = t_world_cam * p_cam;
                // The jaws (tool x) along the part's major axis, seen from above.
                let cam_x = t_world_cam.rotation * Vector3::x();
                let yaw_cam = cam_x.y.atan2(cam_x.x);
                shift_target = Some((Point3::new(p.x, p.y, tcp.translation.z), yaw_cam - last_axis));
            }
        }
        // The control law of the mode, as a base-frame twist of the flange (v, ω).
        let mut v = Vector3::zeros();
        let mut w = Vector3::zeros();
        let r_wc = t_world_cam.rotation;
        match automaton.law() {
            "ibvs_four_points" | "center_pitch_yaw_advance_z" => {
                // Pitch/yaw to centre (eq. 6), advance along the optical axis (eq. 7).
                let wc = Vector3::new(-(cv - camera.cy) / camera.fy, (cu - camera.cx) / camera.fx, 0.0) * 2.0;
                w = r_wc * wc;
                let advance = 0.12 * (1.0 - n / area_goal).clamp(0.0, 1.0);
                v = r_wc * Vector3::new(0.0, 0.0, advance);
            }
            "perpendicular_and_recenter" => {
                // Turn the tool towards vertical (eq. 9's goal) and re-centre by translation
                // across the optical axis (eq. 8).
                w = z_tool.cross(&-Vector3::z()) * 2.0;
                let vc =
                    Vector3::new((cu - camera.cx) / camera.fx * depth, (cv - camera.cy) / camera.fy * depth, 0.0) * 3.0;
                v = r_wc * vc;
            }
            "move_gripper_to_camera" => {
                if let Some((p, yaw)) = shift_target {
                    v = (p.coords - tcp.translation.vector) * 4.0;
                    v.z = 0.0;
                    let x_tool = t_world_flange.rotation * Vector3::x();
                    let d = (yaw - x_tool.y.atan2(x_tool.x) + std::f64::consts::FRAC_PI_2)
                        .rem_euclid(std::f64::consts::PI)
                        - std::f64::consts::FRAC_PI_2;
                    w = Vector3::new(0.0, 0.0, 3.0 * d) + z_tool.cross(&-Vector3::z()) * 2.0;
                }
            }
            "descend_until_contact" => {
                v = Vector3::new(0.0, 0.0, -0.05);
                w = z_tool.cross(&-Vector3::z()) * 2.0;
            }
            "close_along_major_axis" => closed = true,
            _ => {}
        }
        // The flange's twist: v is for the TCP in shift and descend, the camera otherwise; the
        // Jacobian is the flange's, so move the linear part to the flange's origin.
        let ref_point = match automaton.law() {
            "move_gripper_to_camera" | "descend_until_contact" => tcp.translation.vector,
            _ => t_world_cam.translation.vector,
        };
        let v_flange = v + w.cross(&(t_world_flange.translation.vector - ref_point));
        let dq = twist_to_joints(&chain, &q, &Vector6::new(v_flange.x, v_flange.y, v_flange.z, w.x, w.y, w.z));
        for (qi, d) in q.iter_mut().zip(dq) {
            *qi += d * o.dt;
        }
        t += o.dt;
        steps += 1;
    }
    let flange = chain.fk(&q).unwrap_or_else(|_| Pose::identity());
    let tcp = flange * t_flange_tcp;
    let position_error = (tcp.translation.vector - t_world_part.translation.vector).xy().norm();
    let tilt_error = (flange.rotation * Vector3::z()).angle(&-Vector3::z());
    let x_tool = flange.rotation * Vector3::x();
    let roll = x_tool.y.atan2(x_tool.x);
    let roll_error = ((roll - part_yaw + std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI)
        - std::f64::consts::FRAC_PI_2)
        .abs();
    let success = automaton.mode() == "done"
        && position_error <= 0.002
        && tilt_error <= 0.5f64.to_radians()
        && roll_error <= 5f64.to_radians();
    ServoTrial {
        seed,
        position_error,
        tilt_error,
        roll_error,
        success,
        loop_hz: steps as Real / wall.elapsed().as_secs_f64().max(1e-9),
        time: t,
        trace: automaton.trace().iter().map(|s| (s.time, s.from.clone(), s.to.clone())).collect(),
    }
}
