//! Eye-in-hand servoing trials (the servoing paper's task, simulated): a Puma 560 with a
//! camera on its flange approaches a flat part on a table, turns its tool perpendicular to the
//! table, moves the gripper to the camera's place, descends until the force sensor reports
//! contact, and closes along the part's major axis. The mode switches run on
//! `binpick_control::automaton` with the paper's task (`servoing_task`).
//!
//! Each control step renders the flange camera's view (binpick's rasteriser), adds image
//! noise, segments the part by its brightness, and takes its centroid, area, second-order
//! moments and — when the whole top face is in view — its four corners. The approach runs
//! the classic four-point image-based law (all six camera velocities from the corners' image
//! errors, interaction matrices with the depth from the known face's image area); when a
//! corner is lost (the part runs off the image edge) the automaton's data transition falls
//! back to the paper's centroid law (pitch/yaw centring, advance by area) and returns when
//! the four points are back. Camera twists become joint rates through the damped
//! pseudo-inverse of the robot Jacobian, with joints locked at a margin from their limits.
//! The force-torque sensor is a spring: contact force grows with the gripper's penetration of
//! the part's top face.
//!
//! The part lies 0.6–0.72 m in front of the base, where the Puma's forearm stays well away
//! from vertical when the tool looks down (nearer, the wrist passes its q5 = 0 singularity).

use std::time::Instant;

use binpick_control::automaton::{servoing_task, Automaton};
use binpick_control::Chain;
use binpick_core::{
    CameraIntrinsics, Matrix3, Mesh, Point3, Pose, Real, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use crate::render::{render_into, RenderItem, RenderOptions};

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
    /// Control steps in which a joint was held at its limit margin.
    pub limited_steps: usize,
    /// Whether the final joint vector lies within the joint limits.
    pub within_limits: bool,
    /// Control steps per second of wall time (rendering and vision included).
    pub loop_hz: Real,
    /// Simulated time, seconds.
    pub time: Real,
    /// The mode switches: (time, from, to).
    pub trace: Vec<(Real, String, String)>,
}

/// Joint rates that realise the flange twist `twist` (base frame; v then ω) by the damped
/// pseudo-inverse of the Jacobian, within the joint limits: a joint that would pass within
/// `LIMIT_MARGIN` of a limit in the next `dt` while moving towards it is locked (its column
/// removed) and the rest solved again. Returns the rates and whether any joint was locked.
fn twist_to_joints(chain: &Chain, q: &[Real], twist: &Vector6, dt: Real) -> (Vec<Real>, bool) {
    const LIMIT_MARGIN: Real = 0.02;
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
        for (k, joint) in chain.joints.iter().enumerate() {
            let next = q[k] + dq[k] * dt;
            let [lo, hi] = joint.limits;
            if !locked[k] && ((dq[k] < 0.0 && next < lo + LIMIT_MARGIN) || (dq[k] > 0.0 && next > hi - LIMIT_MARGIN)) {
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

/// What the flange camera's vision delivers each step.
#[derive(Debug, Clone, Copy)]
struct Features {
    /// Segmented pixels.
    area: Real,
    /// Centroid, pixels.
    centroid: (Real, Real),
    /// Direction of the major axis from the second-order central moments, radians in (-π/2, π/2].
    axis: Real,
    /// The four corners of the part's top face, when the whole face is in view: in the order
    /// (+major, +minor), (−, +), (−, −), (+, −) of the principal frame.
    corners: Option<[(Real, Real); 4]>,
}

/// Segments the part by brightness (noise added to the rendered ids) and takes its moments
/// and corners. `mask` and `pixels` are scratch space.
fn measure(
    instance: &[u32],
    camera: &CameraIntrinsics,
    noise: Real,
    rng: &mut impl rand::Rng,
    mask: &mut Vec<bool>,
    pixels: &mut Vec<(Real, Real)>,
) -> Option<Features> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let (wr, hr) = (camera.width as Real, camera.height as Real);
    mask.clear();
    mask.extend(instance.iter().map(|&id| {
        let base = if id == 1 { 200.0 } else { 70.0 };
        let g: Real = StandardNormal.sample(&mut *rng);
        base + noise * g > 135.0
    }));
    // A pixel belongs to the part when it and at least two of its four neighbours pass the
    // threshold: isolated noise pixels would otherwise pull the corners and touch the border.
    pixels.clear();
    let mut touches_border = false;
    for y in 0..h {
        for x in 0..w {
            let k = y * w + x;
            if !mask[k] {
                continue;
            }
            let neighbours = (x > 0 && mask[k - 1]) as u8
                + (x + 1 < w && mask[k + 1]) as u8
                + (y > 0 && mask[k - w]) as u8
                + (y + 1 < h && mask[k + w]) as u8;
            if neighbours >= 2 {
                let (u, v) = (x as Real, y as Real);
                touches_border |= u < 2.0 || v < 2.0 || u > wr - 3.0 || v > hr - 3.0;
                pixels.push((u, v));
            }
        }
    }
    let n = pixels.len() as Real;
    if n <= 30.0 {
        return None;
    }
    let (cu, cv) = pixels.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (cu, cv) = (cu / n, cv / n);
    let (mut mxx, mut myy, mut mxy) = (0.0, 0.0, 0.0);
    for &(u, v) in pixels.iter() {
        let (du, dv) = (u - cu, v - cv);
        mxx += du * du;
        myy += dv * dv;
        mxy += du * dv;
    }
    let (mxx, myy, mxy) = (mxx / n, myy / n, mxy / n);
    let axis = 0.5 * (2.0 * mxy).atan2(mxx - myy);
    // Corners: the extreme pixels along the four diagonals of the principal frame scaled by
    // the spreads (a rectangle's corners, also under moderate perspective).
    let corners = if touches_border || n < 200.0 {
        None
    } else {
        let (c, s) = (axis.cos(), axis.sin());
        let half = 0.5 * (mxx + myy);
        let root = (0.25 * (mxx - myy).powi(2) + mxy * mxy).sqrt();
        let (sa, sb) = ((half + root).max(1e-9).sqrt(), (half - root).max(1e-9).sqrt());
        let signs = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
        let mut best = [(Real::NEG_INFINITY, (0.0, 0.0)); 4];
        for &(u, v) in pixels.iter() {
            let (du, dv) = (u - cu, v - cv);
            let (a, b) = ((c * du + s * dv) / sa, (-s * du + c * dv) / sb);
            for (slot, (ka, kb)) in best.iter_mut().zip(signs) {
                let score = ka * a + kb * b;
                if score > slot.0 {
                    *slot = (score, (u, v));
                }
            }
        }
        let pts = best.map(|b| b.1);
        let distinct = (0..4).all(|i| {
            let (p, q) = (pts[i], pts[(i + 1) % 4]);
            (p.0 - q.0).hypot(p.1 - q.1) > 6.0
        });
        distinct.then_some(pts)
    };
    Some(Features { area: n, centroid: (cu, cv), axis, corners })
}

/// The classic image-based law on four points (Chaumette and Hutchinson): the camera twist
/// (v, ω, camera frame) that moves the points `s` (pixels, depths `z`) to `goal` (depths
/// `z_goal`) with gain `gain`, using the mean of the current and the goal interaction
/// matrices, which behaves well for large rotations about the optical axis.
fn ibvs_four_points(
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
    let part_xy = (rng.random_range(0.6..0.72), rng.random_range(-0.1..0.1));
    let part_yaw: Real = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let t_world_part = Pose::from_parts(
        Translation3::new(part_xy.0, part_xy.1, table_z + half.z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), part_yaw),
    );
    let part = Mesh::cuboid(half);
    let table = crate::shapes::plane(2.0);
    let t_world_table = Pose::translation(0.0, 0.0, table_z);
    // Start: the flange 0.45 m above the table near the part, tilted up to 12°, looking down.
    // (Looking down with the flange's x along the base's −x keeps the wrist near the middle of
    // its range: q4 ≈ 0, q5 ≈ −30°, q6 ≈ 20°.)
    let down = Rotation3::from_matrix_unchecked(Matrix3::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0));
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
    // The elbow-up, wrist-not-flipped solution nearest this nominal arm.
    let nominal = [0.33, 0.98, -3.58, 0.0, -0.54, 0.33];
    let mut q = match chain.ik(&start, Some(&nominal), &Default::default()) {
        Ok(s) => s.q,
        Err(_) => nominal.to_vec(),
    };
    let mut automaton = Automaton::with_laws(&servoing_task(), &binpick_control::automaton::SERVOING_LAWS)
        .expect("the built-in task is valid");
    let area_goal = 9000.0;
    // The part's top face is known (60 x 30 mm): its image area gives the depth, and the four
    // points' goal is that face centred, its major axis along the image's x (the jaws' line),
    // seen from straight above a little closer than the area at which pre-grasp begins.
    let top_area = 4.0 * half.x * half.y;
    let depth_of = |area: Real| (camera.fx * camera.fy * top_area / area.max(1.0)).sqrt();
    let z_goal = depth_of(1.15 * area_goal);
    let (ga, gb) = (half.x * camera.fx / z_goal, half.y * camera.fy / z_goal);
    let goal = [(ga, gb), (-ga, gb), (-ga, -gb), (ga, -gb)].map(|(a, b)| (camera.cx + a, camera.cy + b));
    let mut shift_target: Option<(Point3, Real)> = None;
    let mut t = 0.0;
    let (mut steps, wall) = (0usize, Instant::now());
    let mut closed = false;
    let mut last_axis = 0.0;
    let mut limited_steps = 0usize;
    let (mut mask, mut pixels) = (Vec::new(), Vec::new());
    let mut buf = crate::render::RenderBuffers::new(&camera);
    while t < o.timeout && automaton.mode() != "done" {
        let t_world_flange = chain.fk(&q).unwrap_or_else(|_| Pose::identity());
        let t_world_cam = t_world_flange * t_flange_cam;
        let t_cam_world = t_world_cam.inverse();
        let items = [
            RenderItem { mesh: &part, pose: t_cam_world * t_world_part, id: 1 },
            RenderItem { mesh: &table, pose: t_cam_world * t_world_table, id: 2 },
        ];
        buf.clear();
        for item in &items {
            render_into(&camera, item, &RenderOptions::default(), &mut buf);
        }
        // The image: a bright part on a dark table, with noise; segmented by brightness.
        let seen = measure(&buf.instance, &camera, o.noise, &mut rng, &mut mask, &mut pixels);
        let (n, (cu, cv)) = seen.map_or((0.0, (camera.cx, camera.cy)), |f| (f.area, f.centroid));
        let depth = if seen.is_some() { depth_of(n) } else { 0.4 };
        if let Some(f) = seen {
            last_axis = f.axis;
        }
        let corners = seen.and_then(|f| f.corners);
        let z_tool = t_world_flange.rotation * Vector3::z();
        let tilt_now = z_tool.angle(&-Vector3::z());
        let tcp = t_world_flange * t_flange_tcp;
        let penetration = (table_z + 2.0 * half.z) - (tcp.translation.z);
        let force = (penetration.max(0.0) * 20000.0).min(200.0);
        let offset = ((cu - camera.cx).powi(2) + (cv - camera.cy).powi(2)).sqrt();
        let signals = [
            ("points", if corners.is_some() { 4.0 } else { 0.0 }),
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
            "ibvs_four_points" => {
                // All six camera velocities from the four corners; the data transition falls
                // back to the centroid law as soon as a corner leaves the image.
                if let Some(c) = corners {
                    let tw = ibvs_four_points(&camera, &c, depth, &goal, z_goal, 1.0);
                    let (vc, wc) = (Vector3::new(tw[0], tw[1], tw[2]), Vector3::new(tw[3], tw[4], tw[5]));
                    v = r_wc * (vc * (0.15 / vc.norm().max(0.15)));
                    w = r_wc * (wc * (1.0 / wc.norm().max(1.0)));
                }
            }
            "center_pitch_yaw_advance_z" => {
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
        let (dq, limited) =
            twist_to_joints(&chain, &q, &Vector6::new(v_flange.x, v_flange.y, v_flange.z, w.x, w.y, w.z), o.dt);
        limited_steps += limited as usize;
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
        limited_steps,
        within_limits: chain.within_limits(&q),
        loop_hz: steps as Real / wall.elapsed().as_secs_f64().max(1e-9),
        time: t,
        trace: automaton.trace().iter().map(|s| (s.time, s.from.clone(), s.to.clone())).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::render;

    fn camera() -> CameraIntrinsics {
        CameraIntrinsics { fx: 300.0, fy: 300.0, cx: 159.5, cy: 119.5, width: 320, height: 240, distortion: None }
    }

    fn project(c: &CameraIntrinsics, p: &Point3) -> (Real, Real) {
        (c.fx * p.x / p.z + c.cx, c.fy * p.y / p.z + c.cy)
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

    /// The corners the vision reports lie on the rendered face's true corners.
    #[test]
    fn corners_match_the_projected_face() {
        let c = camera();
        let half = Vector3::new(0.03, 0.015, 0.005);
        let part = Mesh::cuboid(half);
        let pose = Pose::from_parts(
            Translation3::new(0.01, -0.005, 0.2),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.05, 0.7)),
        );
        let buf = render(&c, &[RenderItem { mesh: &part, pose, id: 1 }], &RenderOptions::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let f = measure(&buf.instance, &c, 6.0, &mut rng, &mut Vec::new(), &mut Vec::new()).unwrap();
        let found = f.corners.expect("the whole face is in view");
        // The face nearest the camera (z = −half.z in the part's frame; corners within the
        // pixel grid's reach: the segmentation keeps pixels whose centres lie on the part).
        let truth: Vec<(Real, Real)> = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .iter()
            .map(|&(a, b)| project(&c, &(pose * Point3::new(a * half.x, b * half.y, -half.z))))
            .collect();
        for p in found {
            let d = truth.iter().map(|q| (p.0 - q.0).hypot(p.1 - q.1)).fold(Real::INFINITY, Real::min);
            assert!(d < 2.5, "corner {p:?} is {d:.2} px from the nearest true corner {truth:?}");
        }
        // A part cut by the image edge has no corners.
        let off = Pose::from_parts(Translation3::new(0.1, 0.0, 0.2), UnitQuaternion::identity());
        let buf = render(&c, &[RenderItem { mesh: &part, pose: off, id: 1 }], &RenderOptions::default());
        let f = measure(&buf.instance, &c, 6.0, &mut rng, &mut Vec::new(), &mut Vec::new()).unwrap();
        assert!(f.corners.is_none());
    }

    #[test]
    fn a_joint_at_its_limit_is_held() {
        let chain = Chain::puma560();
        let mut q = vec![0.33, 0.98, -3.58, 0.0, -0.54, 0.33];
        q[0] = chain.joints[0].limits[1] - 0.01;
        // Turning about the base's z needs q1 to grow.
        let (dq, limited) = twist_to_joints(&chain, &q, &Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.5), 0.01);
        assert!(limited);
        assert_eq!(dq[0], 0.0);
        let (dq, limited) = twist_to_joints(&chain, &q, &Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, -0.5), 0.01);
        assert!(!limited);
        assert!(dq[0] < 0.0);
    }

    #[test]
    fn trials_grasp_within_the_tolerances_and_fall_back_when_corners_leave_the_image() {
        for seed in [1000, 1010, 1032] {
            let r = run_trial(seed, &ServoOptions::default());
            assert!(r.success, "seed {seed}: {r:?}");
            assert!(r.position_error < 0.002 && r.tilt_error < 0.5f64.to_radians(), "{r:?}");
            assert!(r.within_limits);
            let modes: Vec<&str> = r.trace.iter().map(|t| t.2.as_str()).collect();
            assert_eq!(&modes[modes.len() - 5..], ["pregrasp", "shift", "descend", "grasp", "done"]);
            if seed == 1010 {
                // The part starts cut by the image edge: centroid law first, four points after.
                assert_eq!(&modes[..2], ["approach_centroid", "approach"], "{modes:?}");
            }
        }
    }
}
