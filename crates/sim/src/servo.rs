//! Eye-in-hand servoing trials (the servoing paper's task, simulated): a Puma 560 with a
//! camera on its flange approaches a flat part on a table, turns its tool perpendicular to the
//! table, moves the gripper to the camera's place, descends until the force sensor reports
//! contact, and closes along the part's major axis. The mode switches run on
//! `binpick_control::automaton` with the paper's task (`servoing_task`).
//!
//! At the camera's frame rate (30 Hz by default; the control loop runs at 100 Hz between
//! frames on the latest one) the flange camera's view is rendered (binpick's rasteriser) into a
//! gray image: a light part on a wood-grained table under a light from above and to the side,
//! lens blur and sensor noise. binpick's vision ([`binpick_vision::blob`]) finds the part in
//! that image alone, by Otsu's threshold and the largest bright blob, and takes its centroid,
//! area, second-order moments and — when the whole top face is in view — its four corners. The approach runs
//! the classic four-point image-based law (all six camera velocities from the corners' image
//! errors, interaction matrices with the depth from the known face's image area); when a
//! corner is lost (the part runs off the image edge) the automaton's data transition falls
//! back to the paper's centroid law (pitch/yaw centring, advance by area) and returns when
//! the four points are back. With [`ServoScheme::Paper`] the trial runs the paper's laws
//! instead (`paper_servoing_task`): the centroid approach throughout, then the wrist turned
//! perpendicular in joint space (eq. 9) only while the whole face is in view, and re-centred
//! by translation (eq. 8) when it is not. Camera twists become joint rates through the damped
//! pseudo-inverse of the robot Jacobian, with joints locked at a margin from their limits. The
//! laws and the damped least squares are `binpick_control::servo`'s; this module renders,
//! senses and steps.
//! The force-torque sensor reads rapier's contacts: near the part the gripper is a body in a
//! rapier world with the table and the part, held to the arm's wrist by a fixed joint whose
//! reaction is the sensor's reading; the descent ends when the fingertips (or a finger on the
//! part, after a yaw error) push with the task's contact force. The jaws then close in rapier
//! ([`crate::pick::play_pick`]): the part is held through a 10 cm lift and a 1 s hold, or the
//! trial reports where the grasp failed.
//!
//! The part lies 0.6–0.72 m in front of the base, where the Puma's forearm stays well away
//! from vertical when the tool looks down (nearer, the wrist passes its q5 = 0 singularity).

use std::collections::BTreeMap;
use std::time::Instant;

use binpick_control::automaton::{paper_servoing_task, servoing_task, Automaton, SERVOING_LAWS};
use binpick_control::servo::{command_joint_rates, servo_command, shift_target, FourPointGoal, ServoInputs};
use binpick_control::Chain;
use binpick_core::{
    CameraIntrinsics, Matrix3, Mesh, Point3, Pose, Real, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use binpick_vision::blob::{bright_blob, BlobFeatures, BlobOptions};
use image::GrayImage;

use binpick_grasp::{Gripper, Shape};
use rapier3d_f64::prelude::{
    ColliderBuilder, GenericJointBuilder, ImpulseJointHandle, JointAxesMask, JointAxis, MotorModel, PhysicsWorld,
    RigidBodyBuilder, RigidBodyHandle, Vector as RVector,
};

use crate::error::Result;
use crate::physics::{bin_physics, from_rapier, insert_bin, part_body, to_rapier, PartCollider, PART_DENSITY};
use crate::pick::{play_pick, PhysicalPick, PickPhysics, PickStage};
use crate::render::{render_into, RenderBuffers, RenderItem, RenderOptions, NO_INSTANCE};
use crate::shapes::BinParams;

/// Settings of the trials.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoOptions {
    /// Control period, seconds.
    pub dt: Real,
    /// Give up after this long, seconds.
    pub timeout: Real,
    /// Image noise, grey levels.
    pub noise: Real,
    /// Camera frames per second; the control loop uses the latest frame in between.
    pub frame_rate: Real,
    /// Lens blur, pixels (σ of a Gaussian).
    pub blur: Real,
    /// The control scheme.
    pub scheme: ServoScheme,
}

impl Default for ServoOptions {
    fn default() -> Self {
        Self { dt: 0.01, timeout: 20.0, noise: 6.0, frame_rate: 30.0, blur: 0.8, scheme: ServoScheme::FourPoint }
    }
}

/// Which laws the trial's automaton runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ServoScheme {
    /// binpick's: four-point IBVS for the approach (the paper's centroid law while a corner
    /// is lost), the pre-grasp's orientation and re-centring together
    /// ([`binpick_control::automaton::servoing_task`]).
    #[default]
    FourPoint,
    /// The paper's laws throughout (eqs. 6–9: centroid approach, joint-space orientation only
    /// while the part is in view, re-centring by translation;
    /// [`binpick_control::automaton::paper_servoing_task`]).
    Paper,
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
    /// Whether the servoing ended in `done` within the timeout with the errors inside 2 mm,
    /// 0.5° and 5°.
    pub reached: bool,
    /// Whether the jaws, closed in rapier where the servoing left them, held the part through
    /// the lift and the hold.
    pub held: bool,
    /// Where the physical grasp failed (closing, lift, hold), when it did.
    pub failed_at: Option<PickStage>,
    /// How far the part moved in the hand during the hold, metres.
    pub slip: Real,
    /// The force the sensor read when it ended the descent, N (0 when it never did).
    pub contact_force: Real,
    /// The torque it read then, N·m.
    pub contact_torque: Real,
    /// Reached and held.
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

/// The part's albedo (a light grey anodised part) and the table's range (wood).
const PART_ALBEDO: Real = 0.8;

/// A smooth random field in [0, 1] over the plane: values on a unit lattice, hashed from the
/// cell's corners, interpolated with smoothstep weights.
fn value_noise(x: Real, y: Real) -> Real {
    let hash = |i: i64, j: i64| {
        let mut h = (i.wrapping_mul(0x9E37_79B9) ^ j.wrapping_mul(0x85EB_CA6B)) as u64;
        h ^= h >> 15;
        h = h.wrapping_mul(0x2C1B_3C6D);
        h ^= h >> 12;
        (h & 0xFFFF) as Real / 65535.0
    };
    let (fx, fy) = (x.floor(), y.floor());
    let (i, j) = (fx as i64, fy as i64);
    let smooth = |t: Real| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (smooth(x - fx), smooth(y - fy));
    let top = hash(i, j) + sx * (hash(i + 1, j) - hash(i, j));
    let bottom = hash(i, j + 1) + sx * (hash(i + 1, j + 1) - hash(i, j + 1));
    top + sy * (bottom - top)
}

/// The table's albedo at (`x`, `y`) metres on it: wood grain (bands some 7 mm apart that
/// wander along x) over blotches 2 cm across; from about 0.15 to 0.45.
fn table_albedo(x: Real, y: Real) -> Real {
    let grain = (y * 900.0 + 3.0 * (x * 40.0).sin() + 1.5 * (x * 13.0 + y * 7.0).sin()).sin();
    0.3 + 0.06 * grain + 0.16 * (value_noise(x / 0.02, y / 0.02) - 0.5)
}

/// The flange camera's gray image of a render of the part (id 1) on the table (id 2):
/// Lambertian shading with some ambient light, the table's grain, lens blur of `blur` pixels
/// (σ) and Gaussian noise of `noise` grey levels.
fn camera_image(
    buf: &RenderBuffers,
    camera: &CameraIntrinsics,
    t_world_cam: &Pose,
    (blur, noise): (Real, Real),
    rng: &mut impl rand::Rng,
) -> GrayImage {
    // The lamp: above the table, a little to the side, fixed in the cell.
    let to_light = t_world_cam.rotation.inverse() * Vector3::new(0.3, -0.2, 1.0).normalize();
    let mut img = GrayImage::new(buf.width, buf.height);
    for (k, px) in img.as_mut().iter_mut().enumerate() {
        let albedo = match buf.instance[k] {
            1 => PART_ALBEDO,
            2 => buf.point(camera, k).map_or(0.3, |p| {
                let q = t_world_cam * p;
                table_albedo(q.x, q.y)
            }),
            _ => 0.08,
        };
        let shade = if buf.instance[k] == NO_INSTANCE { 1.0 } else { 0.2 + 0.8 * buf.lambert(k, &to_light) };
        *px = (255.0 * albedo * shade).round().clamp(0.0, 255.0) as u8;
    }
    if blur > 0.0 {
        img = image::imageops::blur(&img, blur as f32);
    }
    if noise > 0.0 {
        for px in img.as_mut().iter_mut() {
            let g: Real = StandardNormal.sample(&mut *rng);
            *px = (*px as Real + noise * g).round().clamp(0.0, 255.0) as u8;
        }
    }
    img
}

/// The jaws' opening on the way down: 20 mm more than the part's 60 mm length.
const SERVO_OPENING: Real = 0.08;

/// Stiffness of the force sensor's flexure along the tool axis, N/m: 5 N at 0.25 mm (a
/// compliant wrist; at the 5 cm/s descent the reading grows 10 N per control step).
const SENSOR_STIFFNESS: Real = 2.0e4;

/// Density of the gripper's parts, kg/m³ (steel).
const GRIPPER_DENSITY: Real = 8000.0;

/// The gripper's mass, kg (its cuboid and cylinder parts at [`GRIPPER_DENSITY`]).
fn gripper_mass(gripper: &Gripper) -> Real {
    let volume: Real = gripper
        .parts
        .iter()
        .map(|p| match p.shape {
            Shape::Cuboid { half } => 8.0 * half.x * half.y * half.z,
            Shape::Cylinder { radius, half_height } => std::f64::consts::PI * radius * radius * 2.0 * half_height,
        })
        .sum();
    GRIPPER_DENSITY * volume
}

/// Rapier steps per control step while the gripper is near the part.
const TOUCH_SUBSTEPS: usize = 4;

/// The cell's contacts while servoing: the table (as a wide, flat bin), the part, and the
/// gripper on a force-torque sensor at the flange. The wrist is kinematic (it follows the
/// arm); the gripper is a dynamic body held to it by the sensor's flexure (a joint rigid but
/// for a stiff spring along the tool axis), whose deflection and reactions are what the sensor
/// reads (zeroed: the gripper is weightless in this world, as a tared sensor reads it).
/// Everything is in the table's frame (z up, its top at z = 0, centred under the part).
struct Touch {
    world: PhysicsWorld,
    wrist: RigidBodyHandle,
    tool: RigidBodyHandle,
    joint: ImpulseJointHandle,
    part: RigidBodyHandle,
    t_table_world: Pose,
    t_flange_tcp: Pose,
    last: Pose,
}

/// The table as a bin: 0.8 m square, walls 5 mm high (out of the gripper's way).
fn table_bin() -> BinParams {
    BinParams { length: 0.8, width: 0.8, height: 0.005, wall_thickness: 0.01, wall_slope: 0.0 }
}

impl Touch {
    fn new(s: &Setup, gripper: &Gripper, t_world_flange: &Pose, dt: Real) -> Touch {
        let t_world_table = Pose::translation(s.t_world_part.translation.x, s.t_world_part.translation.y, s.table_z);
        let t_table_world = t_world_table.inverse();
        let size = 2.0 * s.half.norm();
        let mut world = bin_physics(size, dt / TOUCH_SUBSTEPS as Real);
        world.integration_parameters.contact_softness.natural_frequency = 300.0;
        insert_bin(&mut world, &table_bin(), size, 0.5);
        let (body, _) = world.insert(
            part_body(&(t_table_world * s.t_world_part)).can_sleep(false),
            ColliderBuilder::cuboid(s.half.x, s.half.y, s.half.z).friction(0.5).density(PART_DENSITY),
        );
        let flange = t_table_world * t_world_flange;
        let wrist = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(to_rapier(&flange)));
        let tcp = flange * s.t_flange_tcp;
        let tool =
            world.insert_body(RigidBodyBuilder::dynamic().pose(to_rapier(&tcp)).gravity_scale(0.0).can_sleep(false));
        for p in &gripper.parts {
            let (at, solid) = crate::bin_world::solid(&p.pose_at(SERVO_OPENING), &p.shape);
            world.insert_collider(
                ColliderBuilder::new(solid).position(to_rapier(&at)).friction(0.5).density(GRIPPER_DENSITY),
                Some(tool),
            );
        }
        // The sensor's flexure: rigid but for the tool axis, along which it is a spring of
        // SENSOR_STIFFNESS, damped near critically, with a 5 mm overload stop.
        let mass = gripper_mass(gripper);
        let flexure = GenericJointBuilder::new(JointAxesMask::LOCKED_FIXED_AXES & !JointAxesMask::LIN_Z)
            .local_frame1(to_rapier(&s.t_flange_tcp))
            .limits(JointAxis::LinZ, [-0.005, 0.005])
            .motor_model(JointAxis::LinZ, MotorModel::ForceBased)
            .motor_position(JointAxis::LinZ, 0.0, SENSOR_STIFFNESS, 2.0 * (SENSOR_STIFFNESS * mass).sqrt());
        let joint = world.insert_impulse_joint(wrist, tool, flexure);
        Touch { world, wrist, tool, joint, part: body, t_table_world, t_flange_tcp: s.t_flange_tcp, last: flange }
    }

    /// Moves the wrist to `t_world_flange` over one control step and returns the sensor's
    /// force and torque (newtons, newton-metres, magnitudes). Far from the part the gripper is
    /// moved without stepping the world (nothing can touch).
    fn follow(&mut self, t_world_flange: &Pose, near: bool) -> (Real, Real) {
        let target = self.t_table_world * t_world_flange;
        if !near {
            let tcp = target * self.t_flange_tcp;
            for (b, p) in [(self.wrist, target), (self.tool, tcp)] {
                let body = &mut self.world.bodies[b];
                body.set_position(to_rapier(&p), true);
                body.set_linvel(RVector::ZERO, true);
                body.set_angvel(RVector::ZERO, true);
            }
            self.last = target;
            return (0.0, 0.0);
        }
        let (mut force, mut torque) = (0.0, 0.0);
        let dt = self.world.integration_parameters.dt;
        for k in 1..=TOUCH_SUBSTEPS {
            let f = k as Real / TOUCH_SUBSTEPS as Real;
            let t = self.last.translation.vector.lerp(&target.translation.vector, f);
            let r = self.last.rotation.slerp(&target.rotation, f);
            self.world.bodies[self.wrist].set_next_kinematic_position(to_rapier(&Pose::from_parts(t.into(), r)));
            self.world.step();
            // Along the tool axis: the flexure's deflection times its stiffness; across it and
            // about every axis: what the rigid axes of the joint held.
            let wrist = from_rapier(self.world.bodies[self.wrist].position()) * self.t_flange_tcp;
            let deflection = (wrist.inverse() * from_rapier(self.world.bodies[self.tool].position())).translation.z;
            if let Some(j) = self.world.impulse_joints.get(self.joint) {
                let i = j.impulses;
                force = Vector3::new(i[0] / dt, i[1] / dt, SENSOR_STIFFNESS * deflection).norm();
                torque = Vector3::new(i[3], i[4], i[5]).norm() / dt;
            }
        }
        self.last = target;
        (force, torque)
    }

    /// The part's pose, `T_world_part`.
    fn part_pose(&self) -> Pose {
        self.t_table_world.inverse() * from_rapier(self.world.bodies[self.part].position())
    }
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

/// The options' ranges (see [`run_trial`]).
fn check_options(o: &ServoOptions) -> Result<()> {
    for (name, v) in [("dt", o.dt), ("timeout", o.timeout), ("frame_rate", o.frame_rate)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(crate::SimError::param(name, v, "must be finite and > 0"));
        }
    }
    for (name, v) in [("noise", o.noise), ("blur", o.blur)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(crate::SimError::param(name, v, "must be finite and >= 0"));
        }
    }
    Ok(())
}

/// The eye-in-hand camera: it renders a frame at its rate and finds the part in the gray
/// image alone; between frames the loop works on the last one's features.
struct Eyes {
    part: Mesh,
    table: Mesh,
    t_world_table: Pose,
    buf: RenderBuffers,
    vision: BlobOptions,
    seen: Option<BlobFeatures>,
    next_frame: Real,
}

impl Eyes {
    fn new(s: &Setup) -> Eyes {
        Eyes {
            part: Mesh::cuboid(s.half),
            table: crate::shapes::plane(2.0),
            t_world_table: Pose::translation(0.0, 0.0, s.table_z),
            buf: RenderBuffers::new(&s.camera),
            vision: BlobOptions::default(),
            seen: None,
            next_frame: 0.0,
        }
    }

    /// The part's features at time `t`: a new frame when one is due, else the last one's.
    fn look(
        &mut self,
        s: &Setup,
        t: Real,
        t_world_cam: &Pose,
        o: &ServoOptions,
        rng: &mut impl rand::Rng,
    ) -> Option<BlobFeatures> {
        if t + 1e-9 >= self.next_frame {
            let t_cam_world = t_world_cam.inverse();
            self.buf.clear();
            for item in [
                RenderItem { mesh: &self.part, pose: t_cam_world * s.t_world_part, id: 1 },
                RenderItem { mesh: &self.table, pose: t_cam_world * self.t_world_table, id: 2 },
            ] {
                render_into(&s.camera, &item, &RenderOptions::default(), &mut self.buf);
            }
            let image = camera_image(&self.buf, &s.camera, t_world_cam, (o.blur, o.noise), rng);
            self.seen = bright_blob(&image, &self.vision);
            self.next_frame += 1.0 / o.frame_rate;
        }
        self.seen
    }
}

/// What the automaton's guards read at one step.
struct Sensed {
    area: Real,
    centroid: (Real, Real),
    corners: Option<[(Real, Real); 4]>,
    tilt: Real,
    arrived: bool,
    force: Real,
    closed: bool,
}

impl Sensed {
    /// The signals by the names the servoing task's guards use.
    fn signals(&self, s: &Setup) -> BTreeMap<String, Real> {
        let c = &s.camera;
        [
            ("points", if self.corners.is_some() { 4.0 } else { 0.0 }),
            ("area", self.area),
            ("area_grasp", s.area_goal),
            ("tilt", self.tilt),
            ("offset", ((self.centroid.0 - c.cx).powi(2) + (self.centroid.1 - c.cy).powi(2)).sqrt()),
            ("arrived", Real::from(u8::from(self.arrived))),
            ("force", self.force),
            ("contact_force", 5.0),
            ("closed", Real::from(u8::from(self.closed))),
        ]
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect()
    }
}

/// Runs one trial (see the module docs).
///
/// # Errors
/// [`crate::SimError::InvalidParameter`] for options out of range (a time step, timeout or
/// frame rate that is not a positive number, negative noise or blur).
pub fn run_trial(seed: u64, o: &ServoOptions) -> Result<ServoTrial> {
    check_options(o)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut s = Setup::new(&mut rng);
    let camera = s.camera;
    let task = match o.scheme {
        ServoScheme::FourPoint => servoing_task(),
        ServoScheme::Paper => paper_servoing_task(),
    };
    let mut automaton = Automaton::with_laws(&task, &SERVOING_LAWS).expect("the built-in tasks are valid");
    let mut shift: Option<(Point3, Real)> = None;
    let (mut t, mut steps, wall) = (0.0, 0usize, Instant::now());
    let (mut closed, mut last_axis, mut limited_steps) = (false, 0.0, 0usize);
    let mut eyes = Eyes::new(&s);
    let gripper = Gripper::sample_jaws();
    let start = s.chain.fk(&s.q).unwrap_or_else(|_| Pose::identity());
    let mut touch = Touch::new(&s, &gripper, &start, o.dt);
    let mut contact: (Real, Real) = (0.0, 0.0);
    while t < o.timeout && automaton.mode() != "done" {
        let t_world_flange = s.chain.fk(&s.q).unwrap_or_else(|_| Pose::identity());
        let t_world_cam = t_world_flange * s.t_flange_cam;
        let tcp = Point3::from((t_world_flange * s.t_flange_tcp).translation.vector);
        // The force-torque sensor: the contacts of the gripper in rapier, near the part.
        let (force, torque) = touch.follow(&t_world_flange, tcp.z < s.table_z + 2.0 * s.half.z + 0.03);
        let seen = eyes.look(&s, t, &t_world_cam, o, &mut rng);
        let (area, centroid) = seen.map_or((0.0, (camera.cx, camera.cy)), |f| (f.area, f.centroid));
        let depth = if seen.is_some() { s.depth_of(area) } else { 0.4 };
        if let Some(f) = seen {
            last_axis = f.axis;
        }
        let sensed = Sensed {
            area,
            centroid,
            corners: seen.and_then(|f| f.corners),
            tilt: (t_world_flange.rotation * Vector3::z()).angle(&-Vector3::z()),
            arrived: shift.is_some_and(|(p, _)| (tcp.coords - p.coords).xy().norm() < 0.0003),
            force,
            closed,
        };
        if let Ok(Some(sw)) = automaton.step(t, &sensed.signals(&s)) {
            if sw.to == "shift" {
                shift = Some(shift_target(&camera, centroid, depth, last_axis, &t_world_cam, tcp.z));
            }
            if sw.from == "descend" {
                contact = (force, torque);
            }
        }
        let inputs = ServoInputs {
            camera: &camera,
            area,
            centroid,
            corners: sensed.corners,
            depth,
            goal: &s.goal,
            area_goal: s.area_goal,
            t_world_flange,
            t_world_cam,
            tcp,
            shift_target: shift,
            q: &s.q,
        };
        let cmd = servo_command(automaton.law(), &inputs).expect("the task's laws are the servo module's");
        closed |= cmd.close;
        let (dq, limited) = command_joint_rates(&cmd, &s.chain, &s.q, (&t_world_flange, &t_world_cam, &tcp), o.dt);
        limited_steps += limited as usize;
        for (qi, d) in s.q.iter_mut().zip(dq) {
            *qi += d * o.dt;
        }
        t += o.dt;
        steps += 1;
    }
    let end = score_trial(&s, &touch, &gripper, automaton.mode() == "done")?;
    let held = end.pick.as_ref().is_some_and(|p| p.held.is_some());
    Ok(ServoTrial {
        seed,
        position_error: end.position_error,
        tilt_error: end.tilt_error,
        roll_error: end.roll_error,
        reached: end.reached,
        held,
        failed_at: end.pick.as_ref().and_then(|p| p.failed_at),
        slip: end.pick.as_ref().map_or(0.0, |p| p.slip),
        contact_force: contact.0,
        contact_torque: contact.1,
        success: end.reached && held,
        limited_steps,
        within_limits: s.chain.within_limits(&s.q),
        loop_hz: steps as Real / wall.elapsed().as_secs_f64().max(1e-9),
        time: t,
        trace: automaton.trace().iter().map(|s| (s.time, s.from.clone(), s.to.clone())).collect(),
    })
}

/// Where a trial's servoing ended, and its grasp.
struct Ending {
    position_error: Real,
    tilt_error: Real,
    roll_error: Real,
    reached: bool,
    /// The grasp in rapier, when the servoing reached `done`.
    pick: Option<PhysicalPick>,
}

/// Where the servoing left the gripper against the part, and the grasp from there: the jaws
/// close on the part (backed off 1 mm from the contact), lift it 10 cm and hold it a second,
/// in rapier.
fn score_trial(s: &Setup, touch: &Touch, gripper: &Gripper, done: bool) -> Result<Ending> {
    let flange = s.chain.fk(&s.q).unwrap_or_else(|_| Pose::identity());
    let tcp = flange * s.t_flange_tcp;
    // Where the part is now (a finger may have pushed it on the way down).
    let t_world_part = touch.part_pose();
    let part_x = t_world_part.rotation * Vector3::x();
    let position_error = (tcp.translation.vector - t_world_part.translation.vector).xy().norm();
    let tilt_error = (flange.rotation * Vector3::z()).angle(&-Vector3::z());
    let roll_error = binpick_control::servo::roll_error(&(flange.rotation * Vector3::x()), part_x.y.atan2(part_x.x));
    let reached =
        done && position_error <= 0.002 && tilt_error <= 0.5f64.to_radians() && roll_error <= 5f64.to_radians();
    let pick = if done {
        let back_off = Pose::translation(0.0, 0.0, 0.001);
        let t_table_tcp = touch.t_table_world * back_off * tcp;
        Some(play_pick(
            &Mesh::cuboid(s.half),
            &PartCollider::Hull,
            &table_bin(),
            &[touch.t_table_world * t_world_part],
            gripper,
            &t_table_tcp,
            SERVO_OPENING,
            &PickPhysics::default(),
        )?)
    } else {
        None
    };
    Ok(Ending { position_error, tilt_error, roll_error, reached, pick })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::render;

    /// The gray image of `part` at `pose` (camera frame) over the table 1 cm behind it, seen
    /// looking down.
    fn view(c: &CameraIntrinsics, part: &Mesh, pose: Pose, seed: u64) -> GrayImage {
        let t_world_cam = Pose::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let table = crate::shapes::plane(2.0);
        let t_cam_table = t_world_cam.inverse() * Pose::translation(0.0, 0.0, -0.21);
        let buf = render(
            c,
            &[RenderItem { mesh: part, pose, id: 1 }, RenderItem { mesh: &table, pose: t_cam_table, id: 2 }],
            &RenderOptions::default(),
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        camera_image(&buf, c, &t_world_cam, (0.8, 6.0), &mut rng)
    }

    /// The corners the vision finds in the gray image lie on the rendered face's true corners.
    #[test]
    fn corners_match_the_projected_face() {
        let c = Setup::new(&mut rand_chacha::ChaCha8Rng::seed_from_u64(0)).camera;
        let half = Vector3::new(0.03, 0.015, 0.005);
        let part = Mesh::cuboid(half);
        let pose = Pose::from_parts(
            Translation3::new(0.01, -0.005, 0.2),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.05, 0.7)),
        );
        let f = bright_blob(&view(&c, &part, pose, 1), &BlobOptions::default()).unwrap();
        let found = f.corners.expect("the whole face is in view");
        // The face nearest the camera (z = −half.z in the part's frame).
        let truth: Vec<(Real, Real)> = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .iter()
            .filter_map(|&(a, b)| c.project(&(pose * Point3::new(a * half.x, b * half.y, -half.z))))
            .map(|q| (q.x, q.y))
            .collect();
        for p in found {
            let d = truth.iter().map(|q| (p.0 - q.0).hypot(p.1 - q.1)).fold(Real::INFINITY, Real::min);
            assert!(d < 2.5, "corner {p:?} is {d:.2} px from the nearest true corner {truth:?}");
        }
        // The segmented area is the top face's (the darker sides and the table left out).
        let face = 4.0 * half.x * half.y * c.fx * c.fy / (0.2 - half.z).powi(2);
        assert!((f.area / face - 1.0).abs() < 0.15, "area {} against the face's {face:.0}", f.area);
        // A part cut by the image edge has no corners; the bare table has no part.
        let off = Pose::from_parts(Translation3::new(0.1, 0.0, 0.2), UnitQuaternion::identity());
        let f = bright_blob(&view(&c, &part, off, 2), &BlobOptions::default()).unwrap();
        assert!(f.corners.is_none());
        let away = Pose::from_parts(Translation3::new(1.0, 0.0, 0.2), UnitQuaternion::identity());
        assert_eq!(bright_blob(&view(&c, &part, away, 3), &BlobOptions::default()), None);
    }

    /// The force sensor reads the contacts where the fingers are: lowered with its jaws along
    /// the part, the fingertips reach the table on both sides of it; shifted 40 mm along the
    /// part, one finger lands on its top, 10 mm higher.
    #[test]
    fn the_sensor_reads_contact_where_the_fingers_touch() {
        let s = Setup::new(&mut rand_chacha::ChaCha8Rng::seed_from_u64(4));
        let part = s.t_world_part;
        let along = part.rotation * Vector3::x();
        let jaws = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), along.y.atan2(along.x))
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let contact_height = |shift: Real| {
            let tcp_at = |z: Real| {
                let p = part.translation.vector + shift * along;
                Pose::from_parts(Translation3::new(p.x, p.y, s.table_z + z), jaws)
            };
            let mut touch = Touch::new(&s, &Gripper::sample_jaws(), &(tcp_at(0.03) * s.t_flange_tcp.inverse()), 0.01);
            let mut z = 0.03;
            while z > -0.01 {
                let (force, _) = touch.follow(&(tcp_at(z) * s.t_flange_tcp.inverse()), true);
                if force > 5.0 {
                    return z;
                }
                z -= 0.0005;
            }
            Real::NAN
        };
        let beside = contact_height(0.0);
        assert!(beside.abs() < 0.0015, "the fingertips reached the table at {:.2} mm", beside * 1e3);
        let on_top = contact_height(0.04);
        assert!((on_top - 2.0 * s.half.z).abs() < 0.0015, "a finger reached the part's top at {:.2} mm", on_top * 1e3);
    }

    #[test]
    fn trials_grasp_within_the_tolerances_and_fall_back_when_corners_leave_the_image() {
        for seed in [1000, 1010, 1032] {
            let r = run_trial(seed, &ServoOptions::default()).unwrap();
            assert!(r.success && r.reached && r.held, "seed {seed}: {r:?}");
            assert!(r.contact_force > 5.0 && r.failed_at.is_none() && r.slip < 0.002, "{r:?}");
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

    #[test]
    fn the_papers_laws_grasp_too_through_their_own_modes() {
        let o = ServoOptions { scheme: ServoScheme::Paper, ..Default::default() };
        let r = run_trial(1003, &o).unwrap();
        assert!(r.success && r.position_error < 0.002 && r.tilt_error < 0.5f64.to_radians(), "{r:?}");
        let modes: Vec<&str> = r.trace.iter().map(|t| t.2.as_str()).collect();
        // No four-point law anywhere: centroid approach, then orientation and re-centring.
        assert_eq!(modes, ["orient", "recenter", "shift", "descend", "grasp", "done"], "{modes:?}");
    }
}
