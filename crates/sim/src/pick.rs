//! A parallel-jaw pick played in rapier: the fingers close with the gripper's force, the part
//! is lifted and held, and it stays in the hand or it does not.
//!
//! The world is the bin's (its slabs, every part as the rigid body the settling made of it, at
//! its pose). The gripper's palm and other parts are one kinematic body at the tool pose; each
//! finger is a dynamic body on a prismatic joint along the tool's x axis whose motor closes it
//! at [`PickPhysics::close_speed`] with at most the gripper's force; an internal grasp
//! ([`GraspKind::Internal`]: the piston's pins, [`crate::push::Belt::stretch_grasp`]; jaws in
//! a part's bore, which [`crate::bin_world::BinWorld`] plays with the parts as their convex
//! pieces, [`PartCollider::Pieces`], since a hull fills the bore) spreads them instead, and
//! "closing" below means spreading. Stages:
//!
//! 1. **closing** — until both fingers have stopped (on a part, or closed), at most
//!    [`PickPhysics::close_time`];
//! 2. **lift** — the palm rises [`PickPhysics::lift`] along the world's +z in
//!    [`PickPhysics::lift_time`], the motors squeezing on;
//! 3. **hold** — the palm stays [`PickPhysics::hold_time`].
//!
//! A part is held when at the end it has risen with the palm (by at least 80 % of the lift)
//! and touches both fingers. The pick fails at closing when no part is between the fingers
//! when they stop, at the lift when no part rose with the palm (it slipped out, or it rose
//! wedged against another and not between the fingers), at the hold when the part that rose
//! fell out during it; several parts in the hand are a failure too (a tangle). The held part's
//! pose in the hand gives the grasp's accuracy against the plan; its movement in the hand
//! during the hold is the slip. Neighbours that the fingers pushed stay where they went.
//!
//! A suction cup ([`GraspKind::Suction`]) is one kinematic body (cup, tube, flange). Its
//! "closing" is the seal: the lip's points cast along the approach onto the parts' meshes (not
//! their hulls: a lip over a hole does not seal) must nearly all (90 %) meet one part within
//! the seal's flatness of the lip's plane; the cup then moves
//! onto that surface (a force-guarded approach's last millimetre) and the part is held by a
//! fixed joint at the lip. During the lift and the hold the lip's load is checked against
//! the gripper's holding force each step — the force the part's motion and weight ask of it,
//! m (a − g), plus that force's moment about the lip over the lip's radius (conservative:
//! shear and twist count in full; pushes from neighbours are not counted) — and the part
//! drops once the load exceeds it. The pick fails at closing without a seal, at the lift or
//! the hold when the part dropped then.

use binpick_core::{Mesh, Pose, Real};
use binpick_grasp::{Finger, GraspKind, Gripper, LipContact, Seal, Shape};
use rapier3d_f64::glamx::DVec3;
use rapier3d_f64::parry::query::{Ray, RayCast};
use rapier3d_f64::parry::shape::TriMesh;
use rapier3d_f64::prelude::{
    ColliderBuilder, ColliderHandle, FixedJointBuilder, Group, ImpulseJointHandle, InteractionGroups,
    InteractionTestMode, JointAxis, MotorModel, PhysicsWorld, PrismaticJointBuilder, RigidBodyBuilder, RigidBodyHandle,
    Vector as RVector,
};
use serde::Serialize;

use crate::error::{Result, SimError};
use crate::physics::{
    bin_physics, from_rapier, insert_bin, part_body, part_collider, to_rapier, PartCollider, PART_DENSITY,
};
use crate::shapes::BinParams;

/// The fingers' density, kg/m³: a finger carries its share of the drive behind it (the sample
/// gripper's 6 x 12 x 40 mm fingers weigh 0.14 kg each); a few grams pushed by tens of newtons
/// would sink into the part between two solver steps.
const FINGER_DENSITY: Real = 50_000.0;

/// Natural frequency of the contacts in a pick, Hz (see [`play_pick`]).
const CONTACT_HZ: Real = 300.0;

/// How a physical pick is played.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PickPhysics {
    /// Finger closing speed, m/s (each finger).
    pub close_speed: Real,
    /// Longest closing, seconds.
    pub close_time: Real,
    /// Lift height, metres.
    pub lift: Real,
    /// Lift duration, seconds.
    pub lift_time: Real,
    /// Hold after the lift, seconds.
    pub hold_time: Real,
    /// Time step, seconds.
    pub dt: Real,
    /// Friction between the parts, the bin and the fingers' pads.
    pub friction: Real,
}

impl Default for PickPhysics {
    fn default() -> Self {
        Self {
            close_speed: 0.05,
            close_time: 1.0,
            lift: 0.10,
            lift_time: 0.5,
            hold_time: 1.0,
            dt: 1.0 / 480.0,
            friction: 0.5,
        }
    }
}

/// Where a pick failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PickStage {
    /// On the way in (the open gripper hit something).
    Approach,
    /// Closing the fingers.
    Closing,
    /// Lifting.
    Lift,
    /// Holding.
    Hold,
}

/// What a physical pick did.
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicalPick {
    /// The index (into the poses given) of the part held at the end.
    pub held: Option<usize>,
    /// Where it failed, when no part (or several) was held.
    pub failed_at: Option<PickStage>,
    /// Parts in the hand at the end (more than one: a tangle).
    pub in_hand: usize,
    /// The fingers' opening when they stopped, metres.
    pub closed_at: Real,
    /// `T_tcp_part` of the held part at the end.
    pub t_tcp_part: Option<Pose>,
    /// How far the held part moved in the hand during the hold, metres.
    pub slip: Real,
    /// Every part's `T_world_part` at the end (the held one in the hand).
    pub poses: Vec<Pose>,
    /// Simulated time, seconds.
    pub time: Real,
}

/// The gripper's bodies.
pub(crate) struct Hand {
    palm: RigidBodyHandle,
    fingers: Vec<(RigidBodyHandle, Vec<ColliderHandle>)>,
    joints: Vec<ImpulseJointHandle>,
    /// +1 when gripping closes the fingers (an external grasp), −1 when it spreads them.
    grip: Real,
}

/// Gain of the fingers' coupling, 1/s: a parallel gripper's fingers move together (rack and
/// pinion), so each closes slower or faster by this times their asymmetry.
const COUPLING: Real = 40.0;

impl Hand {
    /// Each finger's offset along x from its closed place.
    fn offsets(&self, w: &PhysicsWorld) -> Vec<Real> {
        let palm = from_rapier(w.bodies[self.palm].position());
        self.fingers
            .iter()
            .map(|(b, _)| (palm.inverse() * from_rapier(w.bodies[*b].position())).translation.x)
            .collect()
    }

    /// Sets the motors for this step: gripping (closing, or spreading for an internal grasp)
    /// at `speed`, coupled (module docs).
    fn drive(&self, w: &mut PhysicsWorld, speed: Real) {
        let speed = self.grip * speed;
        let x = self.offsets(w);
        // Left at -a, right at +b: symmetric when a = b, i.e. x[0] + x[1] = 0.
        let asym = x[0] + x[1];
        let targets = [speed - COUPLING * asym, -speed - COUPLING * asym];
        for (j, v) in self.joints.iter().zip(targets) {
            if let Some(joint) = w.impulse_joints.get_mut(*j, true) {
                joint.data.set_motor_velocity(JointAxis::LinX, v, MOTOR_GAIN);
            }
        }
    }

    /// Whether a finger touches anything.
    fn touches(&self, w: &PhysicsWorld) -> bool {
        self.fingers.iter().flat_map(|(_, cs)| cs).any(|c| w.contact_pairs_with(*c).any(|p| p.has_any_active_contact()))
    }

    /// The fingers' colliders.
    pub(crate) fn pads(&self) -> Vec<ColliderHandle> {
        self.fingers.iter().flat_map(|(_, cs)| cs.iter().copied()).collect()
    }

    /// Takes the gripper out of the world.
    pub(crate) fn remove(self, w: &mut PhysicsWorld) {
        for (b, _) in self.fingers {
            w.remove_body_with_colliders(b, true);
        }
        w.remove_body_with_colliders(self.palm, true);
    }
}

/// The motors' gain, N per m/s of speed error (force-based): the full force at 2 cm/s short.
const MOTOR_GAIN: Real = 2.0e3;

/// The gripper's parts collide with the parts and the bin, not with each other.
fn gripper_groups() -> InteractionGroups {
    InteractionGroups::new(Group::GROUP_2, !Group::GROUP_2, InteractionTestMode::And)
}

/// A gripper part's collider at `pose` in its body's frame (the approach check's solid).
fn collider_at(shape: &Shape, pose: &Pose) -> ColliderBuilder {
    let (at, solid) = crate::bin_world::solid(pose, shape);
    ColliderBuilder::new(solid).position(to_rapier(&at))
}

pub(crate) fn insert_hand(
    world: &mut PhysicsWorld,
    gripper: &Gripper,
    t_world_tcp: &Pose,
    opening: Real,
    o: &PickPhysics,
) -> Hand {
    let palm = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(to_rapier(t_world_tcp)));
    let mut fingers = Vec::new();
    let mut joints = Vec::new();
    let grip = if gripper.kind == GraspKind::Internal { -1.0 } else { 1.0 };
    for side in [Finger::Left, Finger::Right] {
        let parts: Vec<_> = gripper.parts.iter().filter(|p| p.finger == side).collect();
        if parts.is_empty() {
            continue;
        }
        // One body per finger, in the tool's orientation, at its place at `opening`.
        let body_pose = t_world_tcp * Pose::translation(side.offset(opening), 0.0, 0.0);
        let body = world
            .insert_body(RigidBodyBuilder::dynamic().pose(to_rapier(&body_pose)).can_sleep(false).linear_damping(1.0));
        let colliders = parts
            .iter()
            .map(|p| {
                world.insert_collider(
                    collider_at(&p.shape, &p.pose)
                        .friction(o.friction)
                        .density(FINGER_DENSITY)
                        .collision_groups(gripper_groups()),
                    Some(body),
                )
            })
            .collect();
        // Joint coordinate: the finger's offset along x from its closed place.
        let (limits, speed) = if side == Finger::Left {
            ([-gripper.opening[1] / 2.0 - 1e-4, 0.0], grip * o.close_speed)
        } else {
            ([0.0, gripper.opening[1] / 2.0 + 1e-4], -grip * o.close_speed)
        };
        let joint = PrismaticJointBuilder::new(RVector::X)
            .local_anchor1(RVector::ZERO)
            .local_anchor2(RVector::ZERO)
            .limits(limits)
            // Force-based: the motor's gain is a force per unit of speed error, not an
            // acceleration (which would scale the squeeze by the finger's few grams).
            .motor_model(MotorModel::ForceBased)
            .motor_velocity(speed, MOTOR_GAIN)
            .motor_max_force(gripper.force);
        joints.push(world.insert_impulse_joint(palm, body, joint));
        fingers.push((body, colliders));
    }
    for p in gripper.parts.iter().filter(|p| p.finger == Finger::None) {
        world.insert_collider(
            collider_at(&p.shape, &p.pose).friction(o.friction).collision_groups(gripper_groups()),
            Some(palm),
        );
    }
    Hand { palm, fingers, joints, grip }
}

/// Plays a pick of the parts at `poses` (`T_world_part`, the bin's frame: z up) with `gripper`
/// at `t_world_tcp`, fingers `opening` apart (module docs). The caller checks the approach
/// (the open gripper touching nothing) first.
///
/// # Errors
/// [`SimError::InvalidParameter`] for bad options, a gripper without a left and a right
/// finger, or a non-finite pose; [`SimError::Mesh`] for a part without a collision hull.
#[allow(clippy::too_many_arguments)]
pub fn play_pick(
    part: &Mesh,
    collider: &PartCollider,
    bin: &BinParams,
    poses: &[Pose],
    gripper: &Gripper,
    t_world_tcp: &Pose,
    opening: Real,
    o: &PickPhysics,
) -> Result<PhysicalPick> {
    check_pick(gripper, o)?;
    let mut scene = PickScene::new(part, collider, bin, poses, o)?;
    if let (GraspKind::Suction, Some(seal)) = (gripper.kind, gripper.seal) {
        return Ok(scene.suck(gripper, &seal, t_world_tcp, poses, o));
    }
    let hand = insert_hand(&mut scene.world, gripper, t_world_tcp, opening, o);
    Ok(scene.grip(&hand, t_world_tcp, poses, o))
}

/// The physics options' ranges and a gripper with two sides.
pub(crate) fn check_pick(gripper: &Gripper, o: &PickPhysics) -> Result<()> {
    for (name, v) in [
        ("close_speed", o.close_speed),
        ("close_time", o.close_time),
        ("lift", o.lift),
        ("lift_time", o.lift_time),
        ("dt", o.dt),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(SimError::param(name, v, "must be finite and > 0"));
        }
    }
    if !(o.hold_time.is_finite() && o.hold_time >= 0.0) {
        return Err(SimError::param("hold_time", o.hold_time, "must be finite and >= 0"));
    }
    let sides = |f: Finger| gripper.parts.iter().any(|p| p.finger == f);
    if gripper.kind == GraspKind::Suction {
        if gripper.seal.is_none() {
            return Err(SimError::param("gripper", 0.0, "a suction gripper needs a seal for a pick"));
        }
    } else if !(sides(Finger::Left) && sides(Finger::Right)) {
        return Err(SimError::param("gripper", 0.0, "needs a left and a right finger for a pick"));
    }
    Ok(())
}

/// The parts in rapier (each a body and its colliders), with the time played so far.
pub(crate) struct PickScene {
    world: PhysicsWorld,
    bodies: Vec<RigidBodyHandle>,
    colliders: Vec<Vec<ColliderHandle>>,
    /// The parts' own surface (their mesh, not the hull they collide as), for a suction
    /// cup's seal: a lip over a hole does not seal.
    surface: Option<TriMesh>,
    pub(crate) time: Real,
}

/// Makes `world`'s contacts stiff enough for a squeeze; what they were, to put back.
///
/// Rapier's contacts are springs whose stiffness scales with the bodies' masses (30 Hz by
/// default), so a 60 g part squeezed with 40 N would let the fingers sink 15 mm into it; at
/// [`CONTACT_HZ`] the squeeze costs a fraction of a millimetre. More inner iterations: with the
/// default one, a squeezed part creeps down the pads by a millimetre a second (static friction
/// not reached); with four, 0.05 mm.
pub(crate) fn stiffen(world: &mut PhysicsWorld) -> (Real, usize) {
    let p = &mut world.integration_parameters;
    let was = (p.contact_softness.natural_frequency, p.num_internal_pgs_iterations);
    p.contact_softness.natural_frequency = CONTACT_HZ;
    p.num_internal_pgs_iterations = 4;
    was
}

/// Puts back the contact settings that [`stiffen`] returned.
pub(crate) fn unstiffen(world: &mut PhysicsWorld, was: (Real, usize)) {
    let p = &mut world.integration_parameters;
    (p.contact_softness.natural_frequency, p.num_internal_pgs_iterations) = was;
}

impl PickScene {
    /// The parts `bodies` of `world`: a pick among them.
    pub(crate) fn around(world: PhysicsWorld, bodies: Vec<RigidBodyHandle>) -> PickScene {
        let colliders = bodies.iter().map(|b| world.bodies[*b].colliders().to_vec()).collect();
        PickScene { world, bodies, colliders, surface: None, time: 0.0 }
    }

    fn new(part: &Mesh, collider: &PartCollider, bin: &BinParams, poses: &[Pose], o: &PickPhysics) -> Result<Self> {
        let size = part.diameter();
        let mut world = bin_physics(size, o.dt);
        stiffen(&mut world);
        insert_bin(&mut world, bin, size, o.friction);
        // The part's own mass (its mesh's volume), not its hull's: a pipe's hull is a solid
        // cylinder 2.7 times as heavy, which no cup or jaw should have to carry.
        let hull = match part.volume_and_centroid() {
            Some((v, _)) => part_collider(part, collider)?.mass(v * PART_DENSITY),
            None => part_collider(part, collider)?.density(PART_DENSITY),
        };
        let (mut bodies, mut colliders) = (Vec::with_capacity(poses.len()), Vec::with_capacity(poses.len()));
        for pose in poses {
            if !pose.translation.vector.iter().all(|v| v.is_finite()) {
                return Err(SimError::param("part pose", Real::NAN, "must be finite"));
            }
            // Awake throughout: a sleeping part that a finger starts to squeeze must move.
            let (b, c) = world.insert(part_body(pose).can_sleep(false), hull.clone().friction(o.friction));
            bodies.push(b);
            colliders.push(vec![c]);
        }
        let surface =
            TriMesh::new(part.vertices().iter().map(|p| DVec3::new(p.x, p.y, p.z)).collect(), part.faces().to_vec())
                .ok();
        Ok(PickScene { world, bodies, colliders, surface, time: 0.0 })
    }

    /// Grips with `hand` at `t_world_tcp`, lifts and holds (module docs: the three stages and
    /// what counts as held); `poses` are the parts' poses before.
    pub(crate) fn grip(&mut self, hand: &Hand, t_world_tcp: &Pose, poses: &[Pose], o: &PickPhysics) -> PhysicalPick {
        // 1. Closing.
        let closed_at = self.close(hand, o);
        if self.between(hand).is_empty() {
            return self.outcome(closed_at, None, Some(PickStage::Closing), 0, None, 0.0);
        }
        // 2. Lift, 3. hold.
        self.lift(hand, t_world_tcp, o);
        let lifted = self.risen(poses, o.lift);
        if lifted.is_empty() {
            return self.outcome(closed_at, None, Some(PickStage::Lift), 0, None, 0.0);
        }
        let in_hand_after_lift: Vec<Pose> = lifted.iter().map(|&k| self.in_hand(hand, k)).collect();
        for _ in 0..(o.hold_time / o.dt).ceil() as usize {
            self.step(hand, o);
        }
        let touching = self.between(hand);
        let held: Vec<usize> = self.risen(poses, o.lift).into_iter().filter(|k| touching.contains(k)).collect();
        match held.as_slice() {
            [] => self.outcome(closed_at, None, Some(PickStage::Hold), 0, None, 0.0),
            [k] => {
                let t_tcp_part = self.in_hand(hand, *k);
                let before = lifted.iter().position(|j| j == k).map(|i| in_hand_after_lift[i]);
                let slip = before.map_or(0.0, |b| (b.translation.vector - t_tcp_part.translation.vector).norm());
                self.outcome(closed_at, Some(*k), None, 1, Some(t_tcp_part), slip)
            }
            several => self.outcome(closed_at, None, Some(PickStage::Lift), several.len(), None, 0.0),
        }
    }

    /// A suction pick with the cup's lip at `t_world_tcp` (module docs).
    fn suck(
        &mut self,
        gripper: &Gripper,
        seal: &Seal,
        t_world_tcp: &Pose,
        poses: &[Pose],
        o: &PickPhysics,
    ) -> PhysicalPick {
        let Some((k, gap)) = self.seal_on(seal, t_world_tcp) else {
            return self.outcome(0.0, None, Some(PickStage::Closing), 0, None, 0.0);
        };
        // Onto the surface the lip found.
        let at = t_world_tcp * Pose::translation(0.0, 0.0, gap);
        let palm = self.world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(to_rapier(&at)));
        for p in &gripper.parts {
            self.world.insert_collider(
                collider_at(&p.shape, &p.pose).friction(o.friction).collision_groups(gripper_groups()),
                Some(palm),
            );
        }
        let t_part_tcp = self.pose(k).inverse() * at;
        let joint = FixedJointBuilder::new()
            .local_frame1(to_rapier(&Pose::identity()))
            .local_frame2(to_rapier(&t_part_tcp))
            .contacts_enabled(false);
        let mut held = Some(self.world.insert_impulse_joint(palm, self.bodies[k], joint));
        let mut dropped_at = None;
        let lift_steps = (o.lift_time / o.dt).ceil() as usize;
        let hold_steps = (o.hold_time / o.dt).ceil() as usize;
        let mut in_hand_after_lift = None;
        let mut v_prev = self.world.bodies[self.bodies[k]].linvel();
        for step in 1..=lift_steps + hold_steps {
            let target = lifted(&at, (step as Real / lift_steps as Real).min(1.0), o);
            self.world.bodies[palm].set_next_kinematic_position(to_rapier(&target));
            self.world.step();
            self.time += o.dt;
            if let Some(j) = held {
                // The lip's load: what the part's motion and weight ask of it, F = m (a − g),
                // and that force's moment about the lip's centre.
                let body = &self.world.bodies[self.bodies[k]];
                let v = body.linvel();
                let a = (v - v_prev) / o.dt;
                v_prev = v;
                let force = (a - self.world.gravity) * body.mass();
                let lip = self.world.bodies[palm].position().translation;
                let moment = (body.center_of_mass() - lip).cross(force);
                let load = force.length() + moment.length() / seal.radius;
                // The first steps carry the contact's settling; the load is judged after 20 ms.
                if self.time > 0.02 && load > gripper.force {
                    self.world.remove_impulse_joint(j);
                    held = None;
                    dropped_at = Some(if step <= lift_steps { PickStage::Lift } else { PickStage::Hold });
                }
            }
            if step == lift_steps && held.is_some() {
                in_hand_after_lift = Some(from_rapier(self.world.bodies[palm].position()).inverse() * self.pose(k));
            }
        }
        let palm_pose = from_rapier(self.world.bodies[palm].position());
        let risen = self.risen(poses, o.lift).contains(&k);
        if let (Some(_), true) = (held, risen) {
            let t_tcp_part = palm_pose.inverse() * self.pose(k);
            let slip =
                in_hand_after_lift.map_or(0.0, |b: Pose| (b.translation.vector - t_tcp_part.translation.vector).norm());
            return self.outcome(0.0, Some(k), None, 1, Some(t_tcp_part), slip);
        }
        self.outcome(0.0, None, Some(dropped_at.unwrap_or(PickStage::Lift)), 0, None, 0.0)
    }

    /// The part the lip of a cup at `t_world_tcp` seals on ([`LipContact::seals`], cast onto
    /// the parts' meshes), and how far beyond the lip's plane its surface lies (the median of
    /// the lip's points on it).
    fn seal_on(&self, seal: &Seal, t_world_tcp: &Pose) -> Option<(usize, Real)> {
        let contact = LipContact::cast(seal, t_world_tcp, self.bodies.len(), |o, d, reach| {
            let ray = Ray::new(DVec3::new(o.x, o.y, o.z), DVec3::new(d.x, d.y, d.z));
            (0..self.bodies.len())
                .filter_map(|k| {
                    let hit = match &self.surface {
                        Some(mesh) => mesh.cast_ray(self.world.bodies[self.bodies[k]].position(), &ray, reach, false),
                        None => self.colliders[k]
                            .iter()
                            .filter_map(|c| {
                                let c = &self.world.colliders[*c];
                                c.shape().cast_ray(c.position(), &ray, reach, true)
                            })
                            .reduce(Real::min),
                    };
                    hit.map(|t| (k, t))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
        });
        if !contact.seals(seal.flatness) {
            return None;
        }
        let mut on = contact.on_part(seal.flatness);
        on.sort_by(Real::total_cmp);
        Some((contact.part?, on[on.len() / 2]))
    }

    /// Moves the palm from `from` straight to `to` at `speed` (smooth start and stop), the
    /// fingers held where they are; `false`, the palm stopped where it was, as soon as a
    /// finger touches anything (a robot's force guard).
    pub(crate) fn approach(&mut self, hand: &Hand, from: &Pose, to: &Pose, speed: Real, o: &PickPhysics) -> bool {
        let d = to.translation.vector - from.translation.vector;
        let steps = ((d.norm() / speed) / o.dt).ceil().max(1.0) as usize;
        for step in 1..=steps {
            let f = step as Real / steps as Real;
            let at = Pose::from_parts((from.translation.vector + d * (f * f * (3.0 - 2.0 * f))).into(), to.rotation);
            self.world.bodies[hand.palm].set_next_kinematic_position(to_rapier(&at));
            hand.drive(&mut self.world, 0.0);
            self.world.step();
            self.time += o.dt;
            if hand.touches(&self.world) {
                return false;
            }
        }
        true
    }

    /// The world, given back.
    pub(crate) fn into_world(self) -> PhysicsWorld {
        self.world
    }

    /// One step with the fingers driven closed.
    fn step(&mut self, hand: &Hand, o: &PickPhysics) {
        hand.drive(&mut self.world, o.close_speed);
        self.world.step();
        self.time += o.dt;
    }

    /// Closes the fingers until they have not moved 0.05 mm in 20 ms; the opening they
    /// stopped at.
    fn close(&mut self, hand: &Hand, o: &PickPhysics) -> Real {
        let window = (0.02 / o.dt).ceil() as usize;
        let mut last = hand.offsets(&self.world);
        for step in 1..=(o.close_time / o.dt).ceil() as usize {
            self.step(hand, o);
            if step % window == 0 {
                let now = hand.offsets(&self.world);
                let moved = now.iter().zip(&last).any(|(a, b)| (a - b).abs() > 5e-5);
                last = now;
                if !moved {
                    break;
                }
            }
        }
        let offsets = hand.offsets(&self.world);
        (offsets[1] - offsets[0]).max(0.0)
    }

    /// Lifts the palm by `o.lift` from `t_world_tcp` with a robot's smooth start and stop
    /// (smoothstep), not a jump to full speed, the fingers squeezing.
    fn lift(&mut self, hand: &Hand, t_world_tcp: &Pose, o: &PickPhysics) {
        let lift_steps = (o.lift_time / o.dt).ceil() as usize;
        for step in 1..=lift_steps {
            let target = lifted(t_world_tcp, step as Real / lift_steps as Real, o);
            self.world.bodies[hand.palm].set_next_kinematic_position(to_rapier(&target));
            self.step(hand, o);
        }
    }

    /// The parts both fingers touch.
    fn between(&self, hand: &Hand) -> Vec<usize> {
        (0..self.bodies.len())
            .filter(|&k| {
                hand.fingers.iter().all(|(_, cs)| {
                    cs.iter().any(|c| {
                        self.colliders[k]
                            .iter()
                            .any(|pc| self.world.contact_pair(*c, *pc).is_some_and(|p| p.has_any_active_contact()))
                    })
                })
            })
            .collect()
    }

    /// The parts risen by more than 80 % of `lift` from their `poses`.
    fn risen(&self, poses: &[Pose], lift: Real) -> Vec<usize> {
        (0..self.bodies.len()).filter(|&k| self.pose(k).translation.z - poses[k].translation.z > 0.8 * lift).collect()
    }

    fn pose(&self, k: usize) -> Pose {
        from_rapier(self.world.bodies[self.bodies[k]].position())
    }

    /// Part `k`'s pose in the palm's (TCP) frame.
    fn in_hand(&self, hand: &Hand, k: usize) -> Pose {
        from_rapier(self.world.bodies[hand.palm].position()).inverse() * self.pose(k)
    }

    pub(crate) fn outcome(
        &self,
        closed_at: Real,
        held: Option<usize>,
        failed_at: Option<PickStage>,
        in_hand: usize,
        t_tcp_part: Option<Pose>,
        slip: Real,
    ) -> PhysicalPick {
        PhysicalPick {
            held,
            failed_at,
            in_hand,
            closed_at,
            t_tcp_part,
            slip,
            poses: (0..self.bodies.len()).map(|k| self.pose(k)).collect(),
            time: self.time,
        }
    }
}

/// The tool at `t_world_tcp` raised along the world's +z by the share `f` of the lift, on a
/// robot's smooth start and stop (smoothstep), not a jump to full speed.
fn lifted(t_world_tcp: &Pose, f: Real, o: &PickPhysics) -> Pose {
    Pose::translation(0.0, 0.0, o.lift * f * f * (3.0 - 2.0 * f)) * t_world_tcp
}

/// The centre-of-geometry distance, metres, and the rotation angle, radians, between where a
/// part sits in the hand and where the plan put it (`T_tcp_part` both), about the part's
/// centre `centre` (its frame).
pub fn grasp_error(actual: &Pose, planned: &Pose, centre: &binpick_core::Point3) -> (Real, Real) {
    let d = (actual * centre - planned * centre).norm();
    let a = (actual.rotation.inverse() * planned.rotation).angle();
    (d, a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::BinParams;
    use binpick_core::{Translation3, UnitQuaternion};

    /// binpick's sample gripper (samples/gripper.toml) with another force.
    fn sample_gripper(force: Real) -> Gripper {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/gripper.toml");
        let file: binpick_grasp::GripperFile = binpick_io::config::read_toml(&path).unwrap();
        Gripper { force, ..file.into_gripper().unwrap() }
    }

    /// A 40 x 30 x 20 mm block lying on the floor, the gripper straight above it closing
    /// across its 40 mm.
    fn block_pick(force: Real, friction: Real, across: Real) -> PhysicalPick {
        let part = Mesh::cuboid(binpick_core::Vector3::new(0.02, 0.015, 0.01));
        let bin = BinParams::default();
        let pose = Pose::translation(0.0, 0.0, 0.01 + 1e-4);
        // Tool z down (into the part), x across the block; fingertips 5 mm above the floor.
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let tcp = Pose::from_parts(Translation3::new(across, 0.0, 0.005), down);
        let o = PickPhysics { friction, ..Default::default() };
        play_pick(&part, &PartCollider::Hull, &bin, &[pose], &sample_gripper(force), &tcp, 0.06, &o).unwrap()
    }

    #[test]
    fn a_block_between_the_fingers_is_held_where_it_was_planned() {
        let r = block_pick(40.0, 0.5, 0.0);
        assert_eq!((r.held, r.failed_at), (Some(0), None), "{r:?}");
        // The fingers stopped on the block's 40 mm.
        assert!((r.closed_at - 0.04).abs() < 0.002, "closed at {}", r.closed_at);
        let t = r.t_tcp_part.unwrap();
        // Centred between the fingers as planned: the block's centre 5 mm behind the
        // fingertips (tool z points down), on the tool's axis.
        assert!(t.translation.vector.xy().norm() < 0.002, "{t:?}");
        assert!((t.translation.z + 0.005).abs() < 0.003, "{t:?}");
        assert!(r.slip < 0.001, "slip {}", r.slip);
        assert!(r.poses[0].translation.z > 0.09);
    }

    #[test]
    fn jaws_spread_in_a_bore_lift_the_ring_when_it_is_played_as_pieces() {
        // A ring 60 mm across with a 30 mm bore lying on the floor; the sample jaws, gripping
        // from inside, enter it closed, their tips at its mid-thickness. As its convex pieces
        // the bore is open and the spread fingers lift it; as its hull (a solid disc) the
        // fingers start inside the part and nothing is gripped.
        let part = Mesh::ring(0.03, 0.015, 0.005, 48);
        let pose = Pose::translation(0.0, 0.0, 0.005 + 1e-4);
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let tcp = Pose::from_parts(Translation3::new(0.0, 0.0, 0.005), down);
        let jaws = Gripper { kind: GraspKind::Internal, ..sample_gripper(40.0) };
        let o = PickPhysics::default();
        let bin = BinParams::default();
        let r = play_pick(&part, &PartCollider::Pieces, &bin, &[pose], &jaws, &tcp, 0.0, &o).unwrap();
        assert_eq!((r.held, r.failed_at), (Some(0), None), "{r:?}");
        // The fingers (their outer faces 6 mm out from their closed centres) stopped within
        // 2 mm of the 30 mm bore's wall: each piece is a convex hull over an arc of the ring,
        // whose chord stands inside the bore (a spread to 18 mm would touch the true wall).
        assert!(r.closed_at > 0.014 && r.closed_at <= 0.018, "spread to {}", r.closed_at);
        assert!(r.poses[0].translation.z > 0.09);
        let r = play_pick(&part, &PartCollider::Hull, &bin, &[pose], &jaws, &tcp, 0.0, &o).unwrap();
        assert_eq!(r.held, None, "{r:?}");
    }

    /// A `size` block (half extents) lying on the floor, the sample suction cup straight above
    /// it with its lip on the top at `at` (x, y of the block), holding with `force`.
    fn suction_pick(half: [Real; 3], at: [Real; 2], force: Real) -> PhysicalPick {
        let part = Mesh::cuboid(binpick_core::Vector3::from(half));
        let pose = Pose::translation(0.0, 0.0, half[2] + 1e-4);
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let tcp = Pose::from_parts(Translation3::new(at[0], at[1], 2.0 * half[2] + 1e-4), down);
        let cup = Gripper { force, ..Gripper::sample_suction() };
        play_pick(&part, &PartCollider::Hull, &BinParams::default(), &[pose], &cup, &tcp, 0.0, &PickPhysics::default())
            .unwrap()
    }

    #[test]
    fn a_cup_holds_a_block_it_seals_on_and_drops_it_past_its_force() {
        // 40 x 30 x 20 mm, 65 g (0.64 N): the 4.5 N cup on the middle of its top holds it.
        let r = suction_pick([0.02, 0.015, 0.01], [0.0, 0.0], 4.5);
        assert_eq!((r.held, r.failed_at), (Some(0), None), "{r:?}");
        let t = r.t_tcp_part.unwrap();
        // The block hangs under the lip: its centre 10 mm beyond it along the approach.
        assert!(t.translation.vector.xy().norm() < 1e-3 && (t.translation.z - 0.01).abs() < 1e-3, "{t:?}");
        assert!(r.slip < 1e-3 && r.poses[0].translation.z > 0.09, "{r:?}");
        // 0.5 N does not carry it.
        let r = suction_pick([0.02, 0.015, 0.01], [0.0, 0.0], 0.5);
        assert_eq!(r.held, None);
        assert!(matches!(r.failed_at, Some(PickStage::Lift | PickStage::Hold)), "{r:?}");
        // Half the lip over the edge: no seal.
        let r = suction_pick([0.02, 0.015, 0.01], [0.02, 0.0], 4.5);
        assert_eq!((r.held, r.failed_at), (None, Some(PickStage::Closing)), "{r:?}");
    }

    #[test]
    fn a_cup_over_a_nuts_hole_does_not_seal_though_its_hull_is_flat_there() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/corpus/hex_nut_m16.stl");
        let nut = binpick_io::mesh::read_mesh_scaled(&path, 0.001).unwrap();
        let b = nut.bounds().unwrap();
        // Lying flat (its axis along z), the cup straight down on the middle of its top.
        let pose = Pose::translation(-b.center().x, -b.center().y, -b.min.z + 1e-4);
        let top = b.max.z - b.min.z + 1e-4;
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let tcp = Pose::from_parts(Translation3::new(0.0, 0.0, top), down);
        let cup = Gripper::sample_suction();
        let o = PickPhysics::default();
        let r = play_pick(&nut, &PartCollider::Hull, &BinParams::default(), &[pose], &cup, &tcp, 0.0, &o).unwrap();
        assert_eq!((r.held, r.failed_at), (None, Some(PickStage::Closing)), "{r:?}");
    }

    #[test]
    fn a_cup_far_from_the_centre_of_mass_peels_off() {
        // A 100 x 20 x 10 mm bar, 54 g (0.53 N), on a 1.5 N cup: held at its middle; 40 mm out
        // its moment over the 5 mm lip (4.2 N) peels it.
        let r = suction_pick([0.05, 0.01, 0.005], [0.0, 0.0], 1.5);
        assert_eq!((r.held, r.failed_at), (Some(0), None), "{r:?}");
        let r = suction_pick([0.05, 0.01, 0.005], [0.04, 0.0], 1.5);
        assert_eq!(r.held, None, "{r:?}");
        assert!(matches!(r.failed_at, Some(PickStage::Lift | PickStage::Hold)), "{r:?}");
    }

    #[test]
    fn a_weak_slippery_grip_drops_the_part_and_a_miss_closes_on_air() {
        // 0.05 N with friction 0.1 cannot carry 65 g (0.64 N).
        let r = block_pick(0.05, 0.1, 0.0);
        assert_eq!(r.held, None);
        assert!(matches!(r.failed_at, Some(PickStage::Lift | PickStage::Hold)), "{r:?}");
        // 60 mm beside the block: nothing between the fingers.
        let r = block_pick(40.0, 0.5, 0.06);
        assert_eq!((r.held, r.failed_at), (None, Some(PickStage::Closing)), "{r:?}");
        assert!(r.closed_at < 0.002);
    }
}
