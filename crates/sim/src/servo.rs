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
//! pseudo-inverse of the robot Jacobian, with joints locked at a margin from their limits. The
//! laws and the damped least squares are `binpick_control::servo`'s; this module renders,
//! senses and steps.
//! The force-torque sensor is a spring: contact force grows with the gripper's penetration of
//! the part's top face.
//!
//! The part lies 0.6–0.72 m in front of the base, where the Puma's forearm stays well away
//! from vertical when the tool looks down (nearer, the wrist passes its q5 = 0 singularity).

use std::time::Instant;

use binpick_control::automaton::{servoing_task, Automaton, SERVOING_LAWS};
use binpick_control::servo::{dls_joint_rates, flange_twist, servo_command, shift_target, FourPointGoal, ServoInputs};
use binpick_control::Chain;
use binpick_core::{
    CameraIntrinsics, Matrix3, Mesh, Point3, Pose, Real, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use crate::render::{render_into, RenderItem, RenderOptions};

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

/// The scene and the arm of one trial: a 60 x 30 x 10 mm part on a table at z = 0.2 m
/// (base frame), the Puma's start above it, and the four-point goal.
struct Setup {
    chain: Chain,
    camera: CameraIntrinsics,
    t_flange_cam: Pose,
    t_flange_tcp: Pose,
    table_z: Real,
    half: Vector3,
    part_yaw: Real,
    t_world_part: Pose,
    q: Vec<Real>,
    goal: FourPointGoal,
    area_goal: Real,
}

impl Setup {
    fn new(rng: &mut impl rand::Rng) -> Setup {
        let chain = Chain::puma560();
        let camera =
            CameraIntrinsics { fx: 300.0, fy: 300.0, cx: 159.5, cy: 119.5, width: 320, height: 240, distortion: None };
        let table_z = 0.2;
        let half = Vector3::new(0.03, 0.015, 0.005);
        let part_xy = (rng.random_range(0.6..0.72), rng.random_range(-0.1..0.1));
        let part_yaw: Real = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let t_world_part = Pose::from_parts(
            Translation3::new(part_xy.0, part_xy.1, table_z + half.z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), part_yaw),
        );
        // Start: the flange 0.45 m above the table near the part, tilted up to 12°, looking
        // down. (Looking down with the flange's x along the base's −x keeps the wrist near the
        // middle of its range: q4 ≈ 0, q5 ≈ −30°, q6 ≈ 20°.)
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
        let q = match chain.ik(&start, Some(&nominal), &Default::default()) {
            Ok(s) => s.q,
            Err(_) => nominal.to_vec(),
        };
        let area_goal = 9000.0;
        // The part's top face is known (60 x 30 mm): its image area gives the depth, and the
        // four points' goal is that face centred, its major axis along the image's x (the
        // jaws' line), seen from straight above a little closer than the area at which
        // pre-grasp begins.
        let z_goal = face_depth(&camera, &half, 1.15 * area_goal);
        let (ga, gb) = (half.x * camera.fx / z_goal, half.y * camera.fy / z_goal);
        let corners = [(ga, gb), (-ga, gb), (-ga, -gb), (ga, -gb)].map(|(a, b)| (camera.cx + a, camera.cy + b));
        Setup {
            chain,
            camera,
            t_flange_cam: Pose::from_parts(Translation3::new(0.05, 0.0, 0.0), UnitQuaternion::identity()),
            t_flange_tcp: Pose::from_parts(Translation3::new(0.0, 0.0, 0.12), UnitQuaternion::identity()),
            table_z,
            half,
            part_yaw,
            t_world_part,
            q,
            goal: FourPointGoal { corners, depth: z_goal },
            area_goal,
        }
    }

    /// The depth of the part's top face from its image area.
    fn depth_of(&self, area: Real) -> Real {
        face_depth(&self.camera, &self.half, area)
    }
}

/// The depth at which a face of half extents `half` (x, y) fills `area` pixels of `camera`.
fn face_depth(camera: &CameraIntrinsics, half: &Vector3, area: Real) -> Real {
    let top_area = 4.0 * half.x * half.y;
    (camera.fx * camera.fy * top_area / area.max(1.0)).sqrt()
}

/// Runs one trial (see the module docs).
pub fn run_trial(seed: u64, o: &ServoOptions) -> ServoTrial {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut s = Setup::new(&mut rng);
    let camera = s.camera;
    let part = Mesh::cuboid(s.half);
    let table = crate::shapes::plane(2.0);
    let t_world_table = Pose::translation(0.0, 0.0, s.table_z);
    let mut automaton = Automaton::with_laws(&servoing_task(), &SERVOING_LAWS).expect("the built-in task is valid");
    let mut shift: Option<(Point3, Real)> = None;
    let (mut t, mut steps, wall) = (0.0, 0usize, Instant::now());
    let (mut closed, mut last_axis, mut limited_steps) = (false, 0.0, 0usize);
    let (mut mask, mut pixels) = (Vec::new(), Vec::new());
    let mut buf = crate::render::RenderBuffers::new(&camera);
    while t < o.timeout && automaton.mode() != "done" {
        let t_world_flange = s.chain.fk(&s.q).unwrap_or_else(|_| Pose::identity());
        let t_world_cam = t_world_flange * s.t_flange_cam;
        let t_cam_world = t_world_cam.inverse();
        buf.clear();
        for item in [
            RenderItem { mesh: &part, pose: t_cam_world * s.t_world_part, id: 1 },
            RenderItem { mesh: &table, pose: t_cam_world * t_world_table, id: 2 },
        ] {
            render_into(&camera, &item, &RenderOptions::default(), &mut buf);
        }
        // The image: a bright part on a dark table, with noise; segmented by brightness.
        let seen = measure(&buf.instance, &camera, o.noise, &mut rng, &mut mask, &mut pixels);
        let (n, centroid) = seen.map_or((0.0, (camera.cx, camera.cy)), |f| (f.area, f.centroid));
        let depth = if seen.is_some() { s.depth_of(n) } else { 0.4 };
        if let Some(f) = seen {
            last_axis = f.axis;
        }
        let corners = seen.and_then(|f| f.corners);
        let tcp = Point3::from((t_world_flange * s.t_flange_tcp).translation.vector);
        // The force-torque sensor: a spring on the gripper's penetration of the part's top.
        let force = (((s.table_z + 2.0 * s.half.z) - tcp.z).max(0.0) * 20000.0).min(200.0);
        let arrived = shift.is_some_and(|(p, _)| (tcp.coords - p.coords).xy().norm() < 0.0003);
        let signals = [
            ("points", if corners.is_some() { 4.0 } else { 0.0 }),
            ("area", n),
            ("area_grasp", s.area_goal),
            ("tilt", (t_world_flange.rotation * Vector3::z()).angle(&-Vector3::z())),
            ("offset", ((centroid.0 - camera.cx).powi(2) + (centroid.1 - camera.cy).powi(2)).sqrt()),
            ("arrived", Real::from(u8::from(arrived))),
            ("force", force),
            ("contact_force", 5.0),
            ("closed", Real::from(u8::from(closed))),
        ]
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
        if let Ok(Some(sw)) = automaton.step(t, &signals) {
            if sw.to == "shift" {
                shift = Some(shift_target(&camera, centroid, depth, last_axis, &t_world_cam, tcp.z));
            }
        }
        let inputs = ServoInputs {
            camera: &camera,
            area: n,
            centroid,
            corners,
            depth,
            goal: &s.goal,
            area_goal: s.area_goal,
            t_world_flange,
            t_world_cam,
            tcp,
            shift_target: shift,
        };
        let cmd = servo_command(automaton.law(), &inputs).expect("the task's laws are the servo module's");
        closed |= cmd.close;
        let twist = flange_twist(&cmd, &t_world_flange, &t_world_cam, &tcp);
        let (dq, limited) = dls_joint_rates(&s.chain, &s.q, &twist, o.dt);
        limited_steps += limited as usize;
        for (qi, d) in s.q.iter_mut().zip(dq) {
            *qi += d * o.dt;
        }
        t += o.dt;
        steps += 1;
    }
    let flange = s.chain.fk(&s.q).unwrap_or_else(|_| Pose::identity());
    let tcp = flange * s.t_flange_tcp;
    let position_error = (tcp.translation.vector - s.t_world_part.translation.vector).xy().norm();
    let tilt_error = (flange.rotation * Vector3::z()).angle(&-Vector3::z());
    let roll_error = binpick_control::servo::roll_error(&(flange.rotation * Vector3::x()), s.part_yaw);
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
        within_limits: s.chain.within_limits(&s.q),
        loop_hz: steps as Real / wall.elapsed().as_secs_f64().max(1e-9),
        time: t,
        trace: automaton.trace().iter().map(|s| (s.time, s.from.clone(), s.to.clone())).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::render;

    /// The corners the vision reports lie on the rendered face's true corners.
    #[test]
    fn corners_match_the_projected_face() {
        let c = Setup::new(&mut rand_chacha::ChaCha8Rng::seed_from_u64(0)).camera;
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
            .filter_map(|&(a, b)| c.project(&(pose * Point3::new(a * half.x, b * half.y, -half.z))))
            .map(|q| (q.x, q.y))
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
