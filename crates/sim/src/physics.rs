//! Dropping parts into a bin and letting them settle, with rapier.
//!
//! Each part is one rigid body whose collider is the convex hull of its mesh's extreme
//! vertices in 400 directions ([`support_points`]; a non-convex part
//! such as a piston then stacks as its hull does; piles stay realistic for picking because the
//! hull's contacts are where the real part's outer surface touches). The bin is static: one
//! cuboid collider per slab, exactly the geometry that is rendered. Parts start above the bin
//! in a jittered grid of layers with random orientations, so large counts make piles, and the
//! simulation runs until no part has moved more than 0.5 mm or 0.5° in 0.25 s, or a time
//! limit passes. Single-threaded rapier is
//! deterministic: the same parameters and seed give the same poses bit for bit.

use binpick_core::{Mesh, Point3, Pose, Real, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rapier3d_f64::glamx::{DQuat, DVec3};
use rapier3d_f64::prelude::{
    ColliderBuilder, FrictionModel, PhysicsWorld, Pose as RPose, RigidBodyBuilder, RigidBodyHandle, Vector as RVector,
};

use crate::error::{Result, SimError};
use crate::shapes::BinParams;

/// Options of [`settle_in_bin`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropOptions {
    /// Number of parts.
    pub count: usize,
    /// Seed of the start poses.
    pub seed: u64,
    /// Simulated time limit, seconds.
    pub max_time: Real,
    /// Time step, seconds.
    pub dt: Real,
    /// Coulomb friction coefficient (part–part and part–bin).
    pub friction: Real,
    /// The parts' collision shape.
    pub collider: PartCollider,
    /// Drop the parts from a heap over the bin's centre (a column about twice as wide as
    /// the part for every 8 parts), so that they lie in several layers, tilted, touching and
    /// partly hidden; otherwise from a grid over the whole floor.
    pub heap: bool,
}

/// The collision shape of a part.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PartCollider {
    /// The convex hull of the mesh's extreme vertices ([`support_points`]).
    #[default]
    Hull,
    /// A cylinder about the part's +z axis (exact, and far steadier in piles than a
    /// many-faced hull, for round parts such as pistons).
    Cylinder {
        /// Radius, metres.
        radius: Real,
        /// Half the height, metres.
        half_height: Real,
        /// Height of the cylinder's centre on the part's z axis, metres.
        center_z: Real,
    },
    /// The mesh's convex pieces (parry's approximate convex decomposition, V-HACD, on a
    /// 128-voxel grid with a concavity of 0.1 %): bores and pockets stay open, so that jaws
    /// spreading inside a flange's bore press on its wall (the pieces' wall stands up to a
    /// couple of millimetres inside the true one: each is a hull over an arc). About 1.5 s to
    /// build for a CAD part of 10k triangles, built once per mesh and kept for the process.
    Pieces,
}

/// The convex pieces of a mesh ([`PartCollider::Pieces`]), built on first use and kept, by
/// the mesh's vertices and faces, for the rest of the process (the pick plays every part of a
/// bin with them, and a cell picks many bins of one part).
pub(crate) fn pieces_of(part: &Mesh) -> rapier3d_f64::prelude::SharedShape {
    use std::sync::{Mutex, OnceLock};
    static CACHE: OnceLock<Mutex<Vec<(u64, rapier3d_f64::prelude::SharedShape)>>> = OnceLock::new();
    let key = part.fingerprint();
    let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
    if let Some(s) = cache.lock().ok().and_then(|c| c.iter().find(|(k, _)| *k == key).map(|(_, s)| s.clone())) {
        return s;
    }
    let vertices: Vec<RVector> = part.vertices().iter().map(|p| RVector::new(p.x, p.y, p.z)).collect();
    let params = rapier3d_f64::parry::transformation::vhacd::VHACDParameters {
        resolution: 128,
        concavity: 0.001,
        ..Default::default()
    };
    let shape = rapier3d_f64::prelude::SharedShape::convex_decomposition_with_params(&vertices, part.faces(), &params);
    if let Ok(mut c) = cache.lock() {
        // A few meshes at most in a process; the oldest goes past eight.
        if c.len() >= 8 {
            c.remove(0);
        }
        c.push((key, shape.clone()));
    }
    shape
}

impl Default for DropOptions {
    fn default() -> Self {
        Self {
            count: 10,
            seed: 0,
            max_time: 10.0,
            dt: 1.0 / 240.0,
            friction: 0.5,
            collider: PartCollider::Hull,
            heap: false,
        }
    }
}

/// The settled parts.
#[derive(Debug, Clone, PartialEq)]
pub struct Settled {
    /// `T_bin_part` of every part.
    pub poses: Vec<Pose>,
    /// Simulated time until everything slept (or the limit), seconds.
    pub time: Real,
    /// Whether every part came to rest before the limit.
    pub at_rest: bool,
}

/// A binpick pose as a rapier/parry pose.
pub fn to_rapier(p: &Pose) -> RPose {
    let q = p.rotation.quaternion();
    let t = p.translation.vector;
    RPose::from_parts(DVec3::new(t.x, t.y, t.z), DQuat::from_xyzw(q.i, q.j, q.k, q.w))
}

/// A rapier/parry pose as a binpick pose.
pub(crate) fn from_rapier(p: &RPose) -> Pose {
    let (t, q) = (p.translation, p.rotation);
    let uq = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
    Pose::from_parts(Translation3::new(t.x, t.y, t.z), uq)
}

use binpick_core::nalgebra;

/// A uniformly random rotation (Shoemake's method).
pub fn random_rotation(rng: &mut impl rand::Rng) -> UnitQuaternion {
    let (u1, u2, u3): (Real, Real, Real) = (rng.random(), rng.random(), rng.random());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    ))
}

/// The parts' density, kg/m³ (aluminium).
pub const PART_DENSITY: Real = 2700.0;

/// Steps of the gravity-free relaxation after settling.
const RELAX_STEPS: usize = 120;

/// Directions sampled for the collision hull (see [`support_points`]).
pub const HULL_DIRECTIONS: usize = 400;

/// The mesh's extreme vertices in `n` directions spread evenly over the sphere (a Fibonacci
/// lattice), deduplicated: the vertices of an inner approximation of the convex hull. A
/// 12k-triangle piston's hull has 6k vertices, which makes every contact test slow; 400
/// directions give at most 400 vertices and lose under 0.3 % of the radius on a cylinder.
pub fn support_points(mesh: &Mesh, n: usize) -> Vec<Point3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut picked: Vec<usize> = (0..n)
        .filter_map(|i| {
            let z = 1.0 - 2.0 * (i as Real + 0.5) / n as Real;
            let r = (1.0 - z * z).sqrt();
            let d = Vector3::new(r * (golden * i as Real).cos(), r * (golden * i as Real).sin(), z);
            mesh.vertices()
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.coords.dot(&d).total_cmp(&b.1.coords.dot(&d)))
                .map(|(k, _)| k)
        })
        .collect();
    picked.sort_unstable();
    picked.dedup();
    picked.into_iter().map(|k| mesh.vertices()[k]).collect()
}

/// Drops `options.count` copies of `part` into the bin and lets them settle.
///
/// # Errors
/// [`SimError::InvalidParameter`] for a zero count or bad times, [`SimError::Mesh`] when the
/// part has no convex hull (fewer than 4 non-coplanar vertices).
pub fn settle_in_bin(part: &Mesh, bin: &BinParams, options: &DropOptions) -> Result<Settled> {
    if options.count == 0 {
        return Err(SimError::param("count", 0.0, "must be >= 1"));
    }
    let size = part.diameter();
    // Start poses: a jittered grid over the floor, layer above layer.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(options.seed);
    let cell = size * 1.05;
    let mut nx = ((bin.length - size * 0.5) / cell).floor().max(1.0) as usize;
    let mut ny = ((bin.width - size * 0.5) / cell).floor().max(1.0) as usize;
    if options.heap {
        // About eight parts a layer in a column over the centre: they tumble off each other.
        let side = ((options.count as Real / 8.0).sqrt().ceil() as usize + 1).max(2);
        nx = nx.min(side);
        ny = ny.min(side);
    }
    let mut starts = Vec::with_capacity(options.count);
    for k in 0..options.count {
        let layer = k / (nx * ny);
        let (ix, iy) = ((k % (nx * ny)) % nx, (k % (nx * ny)) / nx);
        let jitter = |r: &mut rand_chacha::ChaCha8Rng| (r.random::<Real>() - 0.5) * 0.1 * size;
        let x = (ix as Real + 0.5 - nx as Real / 2.0) * cell + jitter(&mut rng);
        let y = (iy as Real + 0.5 - ny as Real / 2.0) * cell + jitter(&mut rng);
        let z = bin.height * 0.5 + size * 0.6 + layer as Real * cell;
        // Centre the hull on the start point so that the grid spacing is honoured.
        let c = part.bounds().map(|b| b.center()).unwrap_or_else(Point3::origin);
        let rot = random_rotation(&mut rng);
        starts.push(Pose::from_parts(Translation3::from(Vector3::new(x, y, z) - rot * c.coords), rot));
    }
    simulate(part, bin, &starts, options)
}

/// Lets parts at rest or placed by hand (`T_bin_part`, e.g. a pile with one part picked out of
/// it) settle again under gravity, as [`settle_in_bin`] does after the drop. `options.count`
/// and `options.seed` are not used.
///
/// # Errors
/// As [`settle_in_bin`]; an empty `poses` is no error (nothing to settle).
pub fn resettle_in_bin(part: &Mesh, bin: &BinParams, poses: &[Pose], options: &DropOptions) -> Result<Settled> {
    if poses.is_empty() {
        return Ok(Settled { poses: Vec::new(), time: 0.0, at_rest: true });
    }
    simulate(part, bin, poses, options)
}

/// The collider of a part ([`PartCollider`]), centred as the mesh is.
pub(crate) fn part_collider(part: &Mesh, collider: &PartCollider) -> Result<ColliderBuilder> {
    let hull = match *collider {
        PartCollider::Cylinder { radius, half_height, center_z } => {
            if !(radius > 0.0 && half_height > 0.0) {
                return Err(SimError::param("cylinder collider", radius.min(half_height), "sizes must be > 0"));
            }
            // Rapier's cylinders run along y; turn it onto the part's z.
            let turn = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
            Some(
                ColliderBuilder::cylinder(half_height, radius)
                    .position(to_rapier(&Pose::from_parts(Translation3::new(0.0, 0.0, center_z), turn))),
            )
        }
        PartCollider::Hull => {
            let pts: Vec<RVector> =
                support_points(part, HULL_DIRECTIONS).iter().map(|p| RVector::new(p.x, p.y, p.z)).collect();
            ColliderBuilder::convex_hull(&pts)
        }
        PartCollider::Pieces => {
            let shape = pieces_of(part);
            shape.as_compound().is_some_and(|c| !c.shapes().is_empty()).then(|| ColliderBuilder::new(shape))
        }
    };
    hull.ok_or_else(|| SimError::Mesh("no convex hull or pieces (fewer than 4 non-coplanar vertices)".into()))
}

/// An empty world for parts `size` across (gravity along −z, the solver settings piles need).
pub(crate) fn bin_physics(size: Real, dt: Real) -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    world.gravity = RVector::new(0.0, 0.0, -9.81);
    world.integration_parameters.dt = dt;
    // Tolerances scale with the length unit: parts are centimetres, not metres.
    world.integration_parameters.length_unit = (size / 2.0).clamp(0.005, 1.0);
    // Piles need a converged solver: with rapier's default 4 iterations, stacked parts rest
    // with millimetres of overlap.
    world.integration_parameters.num_solver_iterations = 8;
    world.integration_parameters.num_internal_stabilization_iterations = 4;
    world.integration_parameters.normalized_allowed_linear_error = 0.001;
    // One Coulomb friction constraint per contact: rapier's default grouped approximation lets
    // parts on top of a pile creep downhill for seconds.
    world.integration_parameters.friction_model = FrictionModel::Coulomb;
    world
}

/// The bin's slabs as one fixed body.
pub(crate) fn insert_bin(world: &mut PhysicsWorld, bin: &BinParams, size: Real, friction: Real) -> RigidBodyHandle {
    let ground = world.insert_body(RigidBodyBuilder::fixed());
    // Colliders at least a part thick, grown outwards: a part falling 4 mm per step cannot
    // tunnel through a 1 cm wall between two steps.
    for (he, pose) in bin.slabs_of_thickness(bin.wall_thickness.max(size)) {
        world.insert_collider(
            ColliderBuilder::cuboid(he.x, he.y, he.z).position(to_rapier(&pose)).friction(friction),
            Some(ground),
        );
    }
    ground
}

/// The dynamic body of a part at `pose`, damped as in the settling (module docs).
pub(crate) fn part_body(pose: &Pose) -> RigidBodyBuilder {
    RigidBodyBuilder::dynamic()
        .pose(to_rapier(pose))
        .can_sleep(true)
        // Rapier has no rolling resistance: without damping a piston on its side rolls
        // to and fro between the walls long after the pile has settled, and parts on
        // top of a pile creep. The damping slows settling, not the final poses, which
        // rest on contacts alone.
        .angular_damping(5.0)
        .linear_damping(2.0)
}

/// The bin's world with one part at each start pose, stepped until at rest, then relaxed.
fn simulate(part: &Mesh, bin: &BinParams, starts: &[Pose], options: &DropOptions) -> Result<Settled> {
    bin.validate()?;
    if !(options.dt > 0.0 && options.dt <= 0.05) {
        return Err(SimError::param("dt", options.dt, "must be in (0, 0.05] s"));
    }
    if !(options.max_time > 0.0 && options.max_time.is_finite()) {
        return Err(SimError::param("max_time", options.max_time, "must be finite and > 0"));
    }
    let extent = part.bounds().map(|b| b.extent()).unwrap_or_default();
    if extent.min() <= 1e-6 * extent.max() {
        return Err(SimError::Mesh("the part is flat (no volume for a rigid body)".into()));
    }
    let hull = part_collider(part, &options.collider)?;
    let size = part.diameter();
    let mut world = bin_physics(size, options.dt);
    insert_bin(&mut world, bin, size, options.friction);
    let mut handles: Vec<RigidBodyHandle> = Vec::with_capacity(starts.len());
    for pose in starts {
        if !pose.translation.vector.iter().all(|v| v.is_finite()) {
            return Err(SimError::param("part pose", Real::NAN, "must be finite"));
        }
        let (h, _) = world.insert(part_body(pose), hull.clone().friction(options.friction).density(PART_DENSITY));
        handles.push(h);
    }
    let steps = (options.max_time / options.dt).ceil() as usize;
    let mut time = 0.0;
    let mut at_rest = false;
    // At rest: over the last 0.25 s no part moved more than 0.5 mm or turned more than 0.5°.
    // (Velocities are a poor test: parts wedged in a pile jitter in place at rad/s rates while
    // going nowhere.)
    let window = (0.25 / options.dt).round().max(1.0) as usize;
    let snapshot = |w: &PhysicsWorld| handles.iter().map(|h| from_rapier(w.bodies[*h].position())).collect::<Vec<_>>();
    let mut last = snapshot(&world);
    for step in 1..=steps {
        world.step();
        time += options.dt;
        if step % window == 0 {
            let now = snapshot(&world);
            let moved = last.iter().zip(&now).any(|(a, b)| {
                let d = a.inverse() * b;
                d.translation.vector.norm() > 5e-4 || d.rotation.angle() > 0.5f64.to_radians()
            });
            last = now;
            if !moved {
                at_rest = true;
                break;
            }
        }
    }
    // Relax: without gravity and with velocities zeroed, a few steps of rapier's position
    // correction push apart what the soft contacts let sink in under the pile's weight.
    world.gravity = RVector::new(0.0, 0.0, 0.0);
    for _ in 0..RELAX_STEPS {
        for h in &handles {
            let b = &mut world.bodies[*h];
            b.set_linvel(RVector::new(0.0, 0.0, 0.0), false);
            b.set_angvel(RVector::new(0.0, 0.0, 0.0), false);
        }
        world.step();
    }
    let poses = handles.iter().map(|h| from_rapier(world.bodies[*h].position())).collect();
    Ok(Settled { poses, time, at_rest })
}
