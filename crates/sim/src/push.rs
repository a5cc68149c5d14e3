//! Pushing and picking pistons on a belt with a two-pin gripper, in rapier: the physics check of
//! the push-reorientation and stretch-grasp plans (`binpick_grasp::piston`).
//!
//! Each piston is one rigid body with the mass, centre of mass and inertia it is given (those
//! of the real hollow body), and a compound collider that has its shape: the crown band and
//! the solid under the cavity as cylinders, the skirt round the cavity as 32 slabs (a
//! 32-sided tube whose flats lie on the skirt's radius, so a lying piston rests on a flat at
//! exactly its radius). The belt is a fixed slab. The pins are one body: two vertical
//! cylinders, frictionless (rollers), that may move only along the push direction and are
//! driven by a constant force — a force-controlled push. The push stops when the pins have
//! travelled the planned stroke, or when they stall (less than 0.2 mm in 0.5 s: the force
//! cannot tip the piston), or after a time limit; then the pins are taken away (lifted out at
//! once) and the pistons settle. A piston's damping of 1/s stands in for the rolling
//! resistance rapier lacks.
//!
//! Rapier only locks translations along world axes, so the world is rebuilt for each push in
//! a frame turned about the belt's normal so that the push runs along +x; poses go in and come
//! out in the belt frame.
//!
//! The stretch grasp that picks a standing piston ([`Belt::stretch_grasp`]) is played in the
//! same world: the pins, each a cylinder on a prismatic joint whose motor pushes with at most the
//! planned force, go down into the cavity (stopping, as a robot's force guard would, when one
//! meets anything), spread to the wall, lift the piston 10 cm and hold it 1 s, on the stages of
//! the bin's parallel-jaw picks ([`crate::pick`]). The friction between a pin and the wall is the
//! gripper's `pin_friction`, the number the plan's force was chosen for.

use binpick_core::{Point3, Pose, Real, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::glamx::DVec3;
use rapier3d_f64::prelude::{
    CoefficientCombineRule, ColliderBuilder, FrictionModel, MassProperties, PhysicsWorld, RigidBodyBuilder,
    RigidBodyHandle, Vector as RVector,
};

use crate::error::{Result, SimError};
use crate::physics::{from_rapier, to_rapier};
use crate::pick::{check_pick, insert_hand, stiffen, unstiffen, PickPhysics, PickScene, PickStage};
use crate::shapes::PistonParams;

/// A piston as a rigid body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PistonBody {
    /// Its shape.
    pub shape: PistonParams,
    /// Mass, kilograms.
    pub mass: Real,
    /// Centre of mass on the axis (piston-frame z), metres.
    pub com_z: Real,
    /// Moment of inertia about the axis, kg·m².
    pub inertia_axial: Real,
    /// Moment of inertia about a transverse axis through the centre of mass, kg·m².
    pub inertia_transverse: Real,
    /// Coulomb friction with the belt and with other pistons.
    pub friction: Real,
}

impl PistonBody {
    /// The body of a planned piston: its shape, exact mass properties and belt friction.
    pub fn from_spec(spec: &binpick_grasp::PistonSpec) -> PistonBody {
        let mp = spec.mass_properties();
        PistonBody {
            shape: PistonParams::from_spec(spec),
            mass: spec.mass,
            com_z: mp.com_z,
            inertia_axial: mp.inertia_axial,
            inertia_transverse: mp.inertia_transverse,
            friction: spec.friction,
        }
    }
}

/// The two pins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pins {
    /// Radius of each pin, metres.
    pub radius: Real,
    /// Distance between their centres, metres.
    pub spread: Real,
}

impl Pins {
    /// The pins of a planned piston's gripper, closed.
    pub fn closed(spec: &binpick_grasp::PistonSpec) -> Pins {
        Pins { radius: spec.gripper.pin_diameter / 2.0, spread: spec.gripper.spread_min }
    }
}

/// One push: the pins' tips' midpoint starts at `start` (belt frame) and is driven with
/// `force` along `direction` for at most `stroke`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PushCommand {
    /// Start of the pins' tips' midpoint, belt frame.
    pub start: Point3,
    /// Horizontal push direction (normalised here).
    pub direction: Vector3,
    /// Force, newtons.
    pub force: Real,
    /// Largest travel, metres.
    pub stroke: Real,
}

/// What a push did.
#[derive(Debug, Clone, PartialEq)]
pub struct PushResult {
    /// How far the pins travelled, metres.
    pub travel: Real,
    /// The pins stopped moving before the stroke was done.
    pub stalled: bool,
    /// Simulated time of the push and the settling, seconds.
    pub time: Real,
    /// Every 10 ms of the push and the settling.
    pub samples: Vec<PushSample>,
}

/// The state of the belt during a push.
#[derive(Debug, Clone, PartialEq)]
pub struct PushSample {
    /// Seconds since the push began.
    pub time: Real,
    /// The pins' travel so far, metres.
    pub travel: Real,
    /// `T_belt_piston` of every piston (`None` once removed).
    pub poses: Vec<Option<Pose>>,
}

/// A belt with pistons on it.
pub struct Belt {
    world: PhysicsWorld,
    pistons: Vec<Option<RigidBodyHandle>>,
    body: PistonBody,
    dt: Real,
    /// `T_belt_world`: the simulation runs in the frame of the last push.
    t_belt_world: Pose,
}

impl std::fmt::Debug for Belt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Belt").field("pistons", &self.pistons.len()).finish()
    }
}

/// Angular and linear damping of the pistons, 1/s (see [`Belt::new`]).
pub const ROLLING_DAMPING: Real = 1.0;

/// Number of slabs of the skirt.
const SKIRT_SLABS: usize = 32;

impl Belt {
    /// A belt (the plane z = 0) with pistons at `poses` (`T_belt_piston`).
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] for bad sizes, mass or friction.
    pub fn new(body: &PistonBody, poses: &[Pose]) -> Result<Belt> {
        body.shape.validate()?;
        for (name, v) in [
            ("mass", body.mass),
            ("inertia_axial", body.inertia_axial),
            ("inertia_transverse", body.inertia_transverse),
            ("friction", body.friction),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::param(name, v, "must be finite and > 0"));
            }
        }
        let (world, dt) = Self::empty_world(body);
        let mut belt = Belt { world, pistons: Vec::new(), body: *body, dt, t_belt_world: Pose::identity() };
        for pose in poses {
            let h = belt.insert_piston(pose);
            belt.pistons.push(Some(h));
        }
        Ok(belt)
    }

    /// A world with gravity and the belt.
    fn empty_world(body: &PistonBody) -> (PhysicsWorld, Real) {
        let mut world = PhysicsWorld::new();
        world.gravity = RVector::new(0.0, 0.0, -9.81);
        let dt = 1.0 / 480.0;
        world.integration_parameters.dt = dt;
        world.integration_parameters.length_unit = body.shape.shape.radius;
        world.integration_parameters.num_solver_iterations = 8;
        world.integration_parameters.friction_model = FrictionModel::Coulomb;
        let ground = world.insert_body(RigidBodyBuilder::fixed());
        world.insert_collider(
            ColliderBuilder::cuboid(5.0, 5.0, 0.05)
                .position(to_rapier(&Pose::translation(0.0, 0.0, -0.05)))
                .friction(body.friction),
            Some(ground),
        );
        (world, dt)
    }

    fn insert_piston(&mut self, pose: &Pose) -> RigidBodyHandle {
        let b = &self.body;
        let p = &b.shape;
        let mp = MassProperties::new(
            DVec3::new(0.0, 0.0, b.com_z),
            b.mass,
            DVec3::new(b.inertia_transverse, b.inertia_transverse, b.inertia_axial),
        );
        let h = self.world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_rapier(pose))
                .additional_mass_properties(mp)
                // Rapier has no rolling resistance: without a little damping a lying piston
                // that is knocked rolls across the belt for as long as the simulation runs.
                .angular_damping(ROLLING_DAMPING)
                .linear_damping(ROLLING_DAMPING)
                .can_sleep(false),
        );
        // Rapier's cylinders run along y: turn them onto the piston's z.
        let along_z = |z: Real| {
            to_rapier(&Pose::from_parts(
                Translation3::new(0.0, 0.0, z),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            ))
        };
        let crown_r = p.shape.radius - p.shape.crown_step;
        let band = (p.shape.height - p.shape.crown_height, p.shape.height);
        let solid = (p.shape.cavity_depth, p.shape.height - p.shape.crown_height);
        let mut colliders = vec![
            ColliderBuilder::cylinder((band.1 - band.0) / 2.0, crown_r).position(along_z((band.0 + band.1) / 2.0))
        ];
        if solid.1 > solid.0 + 1e-6 {
            colliders.push(
                ColliderBuilder::cylinder((solid.1 - solid.0) / 2.0, p.shape.radius)
                    .position(along_z((solid.0 + solid.1) / 2.0)),
            );
        }
        let thick = p.shape.radius - p.shape.cavity_radius;
        let half_w = p.shape.radius * (std::f64::consts::PI / SKIRT_SLABS as Real).tan();
        for k in 0..SKIRT_SLABS {
            let a = std::f64::consts::TAU * k as Real / SKIRT_SLABS as Real;
            let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a);
            let c = rot * Vector3::new(p.shape.radius - thick / 2.0, 0.0, p.shape.cavity_depth / 2.0);
            colliders.push(
                ColliderBuilder::cuboid(thick / 2.0, half_w, p.shape.cavity_depth / 2.0)
                    .position(to_rapier(&Pose::from_parts(Translation3::from(c), rot))),
            );
        }
        for c in colliders {
            self.world.insert_collider(c.density(0.0).friction(b.friction), Some(h));
        }
        h
    }

    /// `T_belt_piston` of every piston still on the belt (`None` once removed).
    pub fn poses(&self) -> Vec<Option<Pose>> {
        self.pistons
            .iter()
            .map(|h| h.map(|h| self.t_belt_world * from_rapier(self.world.bodies[h].position())))
            .collect()
    }

    /// Takes piston `i` off the belt (it was picked).
    pub fn remove(&mut self, i: usize) {
        if let Some(h) = self.pistons.get_mut(i).and_then(Option::take) {
            self.world.remove_body_with_colliders(h, true);
        }
    }

    /// Lets the pistons move for `seconds`.
    pub fn settle(&mut self, seconds: Real) {
        for _ in 0..(seconds / self.dt).ceil() as usize {
            self.world.step();
        }
    }

    /// Runs one push (module docs), then takes the pins away and lets the belt settle for
    /// `settle` seconds and 0.2 s more.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] for a non-horizontal direction or a bad force or stroke.
    pub fn push(&mut self, pins: &Pins, cmd: &PushCommand, settle: Real) -> Result<PushResult> {
        let d = Vector3::new(cmd.direction.x, cmd.direction.y, 0.0);
        if !(d.norm() > 1e-9 && d.norm().is_finite()) {
            return Err(SimError::param("direction", d.norm(), "must be a horizontal direction"));
        }
        if !(cmd.force.is_finite() && cmd.force >= 0.0 && cmd.force < 1e4) {
            return Err(SimError::param("force", cmd.force, "must be in [0, 1e4) N"));
        }
        if !(cmd.stroke.is_finite() && cmd.stroke > 0.0 && cmd.stroke < 2.0) {
            return Err(SimError::param("stroke", cmd.stroke, "must be in (0, 2) m"));
        }
        if !(pins.radius > 0.0 && pins.spread >= 2.0 * pins.radius && pins.spread.is_finite()) {
            return Err(SimError::param("pins", pins.spread, "need a radius > 0 and a spread of at least a diameter"));
        }
        // The push frame: +x along the push.
        let yaw = d.y.atan2(d.x);
        self.reframe(Pose::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        ));
        let start = self.t_belt_world.inverse() * cmd.start;
        let half_len = 0.06;
        let pin_body = self.world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_rapier(&Pose::translation(start.x, start.y, start.z)))
                .additional_mass_properties(MassProperties::new(DVec3::ZERO, 0.05, DVec3::splat(1e-5)))
                .enabled_translations(true, false, false)
                .lock_rotations()
                .can_sleep(false),
        );
        for side in [-1.0, 1.0] {
            let c = ColliderBuilder::cylinder(half_len, pins.radius)
                .position(to_rapier(&Pose::from_parts(
                    Translation3::new(0.0, side * pins.spread / 2.0, half_len),
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
                )))
                .density(0.0)
                .friction(0.0)
                .friction_combine_rule(CoefficientCombineRule::Min);
            self.world.insert_collider(c, Some(pin_body));
        }
        let steps_max = (6.0 / self.dt) as usize;
        let window = (0.5 / self.dt) as usize;
        let (mut travel, mut stalled, mut time) = (0.0, false, 0.0);
        let sample_every = ((0.01 / self.dt).round() as usize).max(1);
        let mut samples = vec![PushSample { time: 0.0, travel: 0.0, poses: self.poses() }];
        let mut last = start.x;
        for step in 1..=steps_max {
            {
                let b = &mut self.world.bodies[pin_body];
                b.reset_forces(true);
                b.add_force(RVector::new(cmd.force, 0.0, 0.0), true);
            }
            self.world.step();
            time += self.dt;
            let x = self.world.bodies[pin_body].translation().x;
            travel = x - start.x;
            if step % sample_every == 0 {
                samples.push(PushSample { time, travel, poses: self.poses() });
            }
            if travel >= cmd.stroke {
                break;
            }
            if step % window == 0 {
                if x - last < 2e-4 {
                    stalled = true;
                    break;
                }
                last = x;
            }
        }
        // The pins stop pushing and are lifted out at once (taken out of the world): held
        // still they would be in the way of a piston still turning upright, which bounces off
        // them; left free, it would knock them across the belt.
        self.world.remove_body_with_colliders(pin_body, true);
        for k in 1..=(settle / self.dt).ceil() as usize {
            self.world.step();
            if k % sample_every == 0 {
                samples.push(PushSample { time: time + k as Real * self.dt, travel, poses: self.poses() });
            }
        }
        time += settle;
        self.settle(0.2);
        time += 0.2;
        Ok(PushResult { travel, stalled, time, samples })
    }

    /// Rebuilds the world in the frame `t_belt_world` (a turn about the belt's normal), every
    /// piston with its pose and velocities: teleporting bodies in place would leave the contact
    /// solver's cached impulses pointing the old way, which kicks resting pistons.
    fn reframe(&mut self, t_belt_world: Pose) {
        if (self.t_belt_world.inverse() * t_belt_world).rotation.angle() < 1e-12 {
            return;
        }
        let t = t_belt_world.inverse() * self.t_belt_world;
        let states: Vec<Option<(Pose, RVector, RVector)>> = self
            .pistons
            .iter()
            .map(|h| {
                h.map(|h| {
                    let b = &self.world.bodies[h];
                    let turn = |x: RVector| {
                        let r = t.rotation * Vector3::new(x.x, x.y, x.z);
                        RVector::new(r.x, r.y, r.z)
                    };
                    (t * from_rapier(b.position()), turn(b.linvel()), turn(b.angvel()))
                })
            })
            .collect();
        self.t_belt_world = t_belt_world;
        let (world, _) = Self::empty_world(&self.body);
        self.world = world;
        self.pistons = states
            .into_iter()
            .map(|s| {
                s.map(|(pose, v, w)| {
                    let h = self.insert_piston(&pose);
                    let b = &mut self.world.bodies[h];
                    b.set_linvel(v, true);
                    b.set_angvel(w, true);
                    h
                })
            })
            .collect();
    }
}

/// The angle between a piston's axis (open end to crown) and straight down: 0 when it stands
/// on its crown facing up.
pub fn tilt_from_upright(pose: &Pose) -> Real {
    (pose.rotation * Vector3::z()).angle(&-Vector3::z())
}

/// A piston lying on its skirt with its footprint centred at `centre` (belt x, y), its axis
/// (open end to crown) along `yaw` and its pin hole facing up: the conveyor scenes' pose for
/// a piston facing forwards.
pub fn lying_pose(p: &PistonParams, centre: [Real; 2], yaw: Real) -> Pose {
    let axis = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let x = Vector3::z();
    let y = axis.cross(&x);
    let rot = UnitQuaternion::from_rotation_matrix(&binpick_core::Rotation3::from_basis_unchecked(&[x, y, axis]));
    let origin = Vector3::new(centre[0], centre[1], p.shape.radius) - axis * (p.shape.height / 2.0);
    Pose::from_parts(Translation3::from(origin), rot)
}

/// What became of a pushed piston.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PushOutcome {
    /// Angle of its axis from standing on its crown, radians.
    pub tilt: Real,
    /// Standing on its crown: axis within 5° of vertical.
    pub upright: bool,
    /// Still lying on its skirt (axis within 10° of horizontal).
    pub lying: bool,
    /// How far it slid on the belt, metres: standing, the distance of its crown from where it
    /// would stand had its pivot not slipped; lying, how far its footprint moved.
    pub slip: Real,
}

impl PushOutcome {
    /// `upright`, `not_tipped`, `slid` (it moved more than `slip_limit` along the belt,
    /// standing or lying) or `other` (turned some other way).
    pub fn class(&self, slip_limit: Real) -> &'static str {
        match (self.upright, self.lying, self.slip > slip_limit) {
            (_, _, true) => "slid",
            (true, _, false) => "upright",
            (false, true, false) => "not_tipped",
            _ => "other",
        }
    }
}

/// How far the pivot of a piston pushed over along `yaw` (its axis, open end to crown) from a
/// footprint centred at `before` had slipped along the belt by the time it had turned
/// `critical` radians up from lying (its crown rim's lowest point against where that point
/// lay), metres; `None` if it never turned that far.
pub fn pivot_slip(
    p: &PistonParams,
    before: [Real; 2],
    yaw: Real,
    samples: &[PushSample],
    index: usize,
    critical: Real,
) -> Option<Real> {
    let u = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let start = Point3::new(before[0], before[1], 0.0) + u * (p.shape.height / 2.0);
    let r = p.shape.radius - p.shape.crown_step;
    samples.iter().find_map(|s| {
        let pose = s.poses.get(index).copied().flatten()?;
        if std::f64::consts::FRAC_PI_2 - tilt_from_upright(&pose) < critical {
            return None;
        }
        // The crown rim's lowest point: down the crown face, away from the axis.
        let axis = pose.rotation * Vector3::z();
        let down = -Vector3::z() + axis * axis.z;
        let down = if down.norm() > 1e-9 { down.normalize() } else { Vector3::zeros() };
        let low = pose * Point3::new(0.0, 0.0, p.shape.height) + down * r;
        Some((low.x - start.x).hypot(low.y - start.y))
    })
}

/// The outcome for a piston that lay with its footprint centred at `before` and would stand
/// with its axis at `standing` (belt x, y) had it not slipped.
pub fn push_outcome(p: &PistonParams, before: [Real; 2], standing: [Real; 2], after: &Pose) -> PushOutcome {
    let tilt = tilt_from_upright(after);
    let axis = after.rotation * Vector3::z();
    let upright = tilt < 5f64.to_radians();
    let lying = axis.z.abs() < 10f64.to_radians().sin();
    let slip = if upright {
        let crown = after * Point3::new(0.0, 0.0, p.shape.height);
        (crown.x - standing[0]).hypot(crown.y - standing[1])
    } else if lying {
        let centre = after * Point3::new(0.0, 0.0, p.shape.height / 2.0);
        (centre.x - before[0]).hypot(centre.y - before[1])
    } else {
        0.0
    };
    PushOutcome { tilt, upright, lying, slip }
}

/// How a physical stretch grasp is played ([`Belt::stretch_grasp`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StretchPhysics {
    /// How high above the rim the pins' tips start, metres.
    pub above: Real,
    /// The pins' speed on the way down, m/s.
    pub approach_speed: Real,
    /// Spreading (`close_speed`, `close_time`), lift and hold as a pick's; the pins' friction
    /// is the gripper's `pin_friction`, not `friction`.
    pub grip: PickPhysics,
}

impl Default for StretchPhysics {
    fn default() -> Self {
        Self { above: 0.02, approach_speed: 0.1, grip: PickPhysics { close_time: 1.5, ..PickPhysics::default() } }
    }
}

/// What a physical stretch grasp did.
#[derive(Debug, Clone, PartialEq)]
pub struct StretchGrasp {
    /// The piston (index into [`Belt::poses`]) held at the end; it has left the belt.
    pub held: Option<usize>,
    /// Where it failed: [`PickStage::Approach`] when a pin met something on the way down
    /// (the rim of a piston not where the plan thought), then spreading
    /// ([`PickStage::Closing`]: the pins spread without a piston between them), lift or hold.
    pub failed_at: Option<PickStage>,
    /// The distance between the pins' centres when they stopped spreading, metres.
    pub spread_at: Real,
    /// `T_tool_piston` of the held piston at the end.
    pub t_tool_piston: Option<Pose>,
    /// How far the held piston moved on the pins during the hold, metres.
    pub slip: Real,
    /// Simulated time, seconds.
    pub time: Real,
}

impl Belt {
    /// Plays a stretch grasp in rapier: the pins of `gripper`, closed, go straight down from
    /// `o.above` over the rim to `t_belt_tool` (belt frame; the tool's origin is the pins' tips'
    /// midpoint, its z points down, its x is the way the pins spread), spread until they press
    /// the cavity's wall with `force` newtons each, lift the piston 10 cm and hold it
    /// ([`crate::pick`]'s stages). A pin that meets anything on the way down stops the grasp
    /// there, as a robot's force guard would. The held piston leaves the belt; the pins are
    /// taken away and the rest settles for half a second.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] for a non-finite pose, a force outside (0, 1e4) N, or bad
    /// options.
    pub fn stretch_grasp(
        &mut self,
        gripper: &binpick_grasp::PinGripper,
        t_belt_tool: &Pose,
        force: Real,
        o: &StretchPhysics,
    ) -> Result<StretchGrasp> {
        if !(force.is_finite() && force > 0.0 && force < 1e4) {
            return Err(SimError::param("force", force, "must be in (0, 1e4) N"));
        }
        if !t_belt_tool.translation.vector.iter().all(|v| v.is_finite()) {
            return Err(SimError::param("grasp pose", Real::NAN, "must be finite"));
        }
        for (name, v) in [("above", o.above), ("approach_speed", o.approach_speed)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::param(name, v, "must be finite and > 0"));
            }
        }
        let jaws = gripper.jaws(force);
        let g = PickPhysics { dt: self.dt, friction: gripper.pin_friction, ..o.grip };
        check_pick(&jaws, &g)?;
        let t_world_tool = self.t_belt_world.inverse() * t_belt_tool;
        let start = Pose::translation(0.0, 0.0, gripper.insert_depth + o.above) * t_world_tool;
        let present: Vec<usize> = (0..self.pistons.len()).filter(|&i| self.pistons[i].is_some()).collect();
        let bodies: Vec<RigidBodyHandle> = present.iter().filter_map(|&i| self.pistons[i]).collect();
        let before: Vec<Pose> = bodies.iter().map(|b| from_rapier(self.world.bodies[*b].position())).collect();

        let mut world = std::mem::replace(&mut self.world, PhysicsWorld::new());
        let was = stiffen(&mut world);
        let hand = insert_hand(&mut world, &jaws, &start, gripper.spread_min, &g);
        // The pins' friction with the wall is the gripper's, whatever the piston's own.
        for c in hand.pads() {
            world.colliders[c].set_friction_combine_rule(CoefficientCombineRule::Min);
        }
        let mut scene = PickScene::around(world, bodies.clone());
        let pick = if scene.approach(&hand, &start, &t_world_tool, o.approach_speed, &g) {
            scene.grip(&hand, &t_world_tool, &before, &g)
        } else {
            scene.outcome(gripper.spread_min, None, Some(PickStage::Approach), 0, None, 0.0)
        };
        let mut world = scene.into_world();
        hand.remove(&mut world);
        unstiffen(&mut world, was);
        self.world = world;
        let held = pick.held.map(|k| present[k]);
        if let Some(i) = held {
            self.remove(i);
        }
        self.settle(0.5);
        Ok(StretchGrasp {
            held,
            failed_at: pick.failed_at,
            spread_at: pick.closed_at,
            t_tool_piston: pick.t_tcp_part,
            slip: pick.slip,
            time: pick.time + 0.5,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use binpick_grasp::PistonSpec;

    /// A piston standing on its crown at `centre`, the cavity open upwards.
    fn standing(spec: &PistonSpec, centre: [Real; 2]) -> Pose {
        Pose::from_parts(
            Translation3::new(centre[0], centre[1], spec.shape.height),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        )
    }

    /// The tool at the plan's grasp depth over `at`, the pins spreading along belt x.
    fn tool(spec: &PistonSpec, at: [Real; 2]) -> Pose {
        standing(spec, at) * Pose::translation(0.0, 0.0, spec.gripper.insert_depth)
    }

    fn grasp(spec: &PistonSpec, at: [Real; 2], force: Real) -> (StretchGrasp, Belt) {
        let mut belt = Belt::new(&PistonBody::from_spec(spec), &[standing(spec, [0.0, 0.0])]).unwrap();
        belt.settle(0.2);
        let r = belt.stretch_grasp(&spec.gripper, &tool(spec, at), force, &StretchPhysics::default()).unwrap();
        (r, belt)
    }

    #[test]
    fn pins_spread_in_the_cavity_lift_the_piston_with_the_planned_force() {
        let spec = PistonSpec::default();
        let plan = spec.plan_stretch([0.0, 0.0], 0.0, &binpick_grasp::PushOptions::default()).unwrap();
        let (r, belt) = grasp(&spec, [0.0, 0.0], plan.force);
        assert_eq!((r.held, r.failed_at), (Some(0), None), "{r:?}");
        assert_eq!(belt.poses(), vec![None]);
        // The pins stopped on the wall: 2 (cavity radius - pin radius) apart. Measured: 0.02 mm
        // off the spread, 0.02 mm off the axis, 0.04 mm off the depth, 0.01 mm of slip.
        assert!((r.spread_at - plan.spread).abs() < 2e-4, "{} against {}", r.spread_at, plan.spread);
        let t = r.t_tool_piston.unwrap();
        // The piston hangs on the pins where the plan put it: its open end insert_depth above
        // the tips (tool z points down), its axis along the tool's.
        assert!(t.translation.vector.xy().norm() < 2e-4, "{t:?}");
        assert!((t.translation.z + spec.gripper.insert_depth).abs() < 3e-4, "{t:?}");
        assert!(r.slip < 1e-4, "slip {}", r.slip);
        // Off the axis by 12 mm the pins still enter: the piston slides under them until
        // both press the wall.
        let (r, _) = grasp(&spec, [0.012, 0.0], plan.force);
        assert_eq!(r.held, Some(0), "{r:?}");
    }

    #[test]
    fn stretch_grasps_fail_where_they_should() {
        let spec = PistonSpec::default();
        let force = spec.plan_stretch([0.0, 0.0], 0.0, &binpick_grasp::PushOptions::default()).unwrap().force;
        // 30 mm off the axis a pin comes down on the rim.
        let (r, belt) = grasp(&spec, [0.030, 0.0], force);
        assert_eq!((r.held, r.failed_at), (None, Some(PickStage::Approach)), "{r:?}");
        assert!(belt.poses()[0].is_some());
        // Beside the piston the pins spread in the air.
        let (r, _) = grasp(&spec, [0.08, 0.0], force);
        assert_eq!((r.held, r.failed_at), (None, Some(PickStage::Closing)), "{r:?}");
        // A tenth of the force cannot hold the weight: the piston slips off as it is lifted.
        let (r, belt) = grasp(&spec, [0.0, 0.0], force / 10.0);
        assert_eq!(r.held, None, "{r:?}");
        assert!(matches!(r.failed_at, Some(PickStage::Lift | PickStage::Hold)), "{r:?}");
        // It fell back onto the belt.
        assert!(belt.poses()[0].is_some_and(|p| p.translation.z < spec.shape.height + 0.01));
        // Absurd input is refused.
        let mut belt = Belt::new(&PistonBody::from_spec(&spec), &[standing(&spec, [0.0, 0.0])]).unwrap();
        let o = StretchPhysics::default();
        assert!(belt.stretch_grasp(&spec.gripper, &tool(&spec, [0.0, 0.0]), Real::NAN, &o).is_err());
        assert!(belt.stretch_grasp(&spec.gripper, &tool(&spec, [Real::NAN, 0.0]), force, &o).is_err());
    }
}
