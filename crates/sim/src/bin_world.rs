//! A bin that empties as a robot picks from it: the world a simulated cell runs against.
//!
//! [`BinWorld`] holds the parts where physics left them (`T_world_part`, world = bin frame as in
//! [`crate::scene`]). [`BinWorld::capture`] is one look of the depth camera (fresh sensor noise
//! every time); [`BinWorld::execute_pick`] plays a parallel-jaw pick: the gripper comes down to
//! the tool pose with its fingers open and closes.
//!
//! A pick succeeds when
//! 1. the open gripper at the tool pose touches nothing — no part, no bin wall (exact test with
//!    parry: every convex gripper part against every part's triangle mesh and the bin's slabs;
//!    a real arm stopped by its collision detection here), and
//! 2. exactly one part reaches into the jaw space: the box between the two fingers' inner faces
//!    over the length of the pads. None: the gripper closes on air. Two: it would pull out a
//!    tangle, which counts as failed.
//!
//! The part it holds leaves the bin, and the rest settle again under gravity
//! ([`resettle_in_bin`]): a part leaning on the one taken slides down.

use binpick_core::{Pose, Real, Translation3, UnitQuaternion, Vector3};
use binpick_grasp::{Finger, Gripper, Shape};
use rapier3d_f64::glamx::DVec3;
use rapier3d_f64::parry::query::intersection_test;
use rapier3d_f64::parry::shape::{Cuboid, Cylinder, SharedShape, TriMesh};
use serde::Serialize;

use crate::error::{Result, SimError};
use crate::physics::{resettle_in_bin, settle_in_bin, to_rapier, DropOptions};
use crate::scene::{observe_bin, BinScene, BinSceneOptions};

/// Why a pick failed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "failure")]
pub enum PickFailure {
    /// The open gripper hit something on the way in.
    Collision {
        /// The gripper part that hit.
        gripper_part: String,
        /// What it hit: `"part 7"` or `"the bin"`.
        obstacle: String,
    },
    /// Nothing between the jaws.
    Empty,
    /// More than one part between the jaws.
    Several {
        /// How many.
        parts: usize,
    },
}

/// What a pick did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PickOutcome {
    /// The instance id of the part picked out, when one was.
    pub picked: Option<u32>,
    /// Why not, when not.
    pub failure: Option<PickFailure>,
    /// Simulated settling time of the rest of the bin after a pick, seconds (0 when nothing
    /// was picked).
    pub settle_time_s: Real,
}

/// A simulated bin that a robot picks from.
#[derive(Debug, Clone)]
pub struct BinWorld {
    options: BinSceneOptions,
    poses: Vec<Pose>,
    ids: Vec<u32>,
    looks: u64,
    settle_time_s: Real,
    at_rest: bool,
    part_shape: SharedShape,
}

impl BinWorld {
    /// Drops `options.count` parts into the bin ([`crate::scene::make_bin_scene`] is its first
    /// look).
    ///
    /// # Errors
    /// The scene's and the physics' errors; [`SimError::Mesh`] when the part mesh is no valid
    /// triangle mesh for the collision tests.
    pub fn new(options: &BinSceneOptions) -> Result<BinWorld> {
        options.camera.validate()?;
        if !(options.camera_height > options.bin.height && options.camera_height.is_finite()) {
            return Err(SimError::param("camera_height", options.camera_height, "must be above the bin's walls"));
        }
        if options.part.is_empty() {
            return Err(SimError::Mesh("the part mesh has no triangles".into()));
        }
        let settled = settle_in_bin(
            &options.part,
            &options.bin,
            &DropOptions {
                count: options.count,
                seed: options.seed,
                collider: options.collider,
                heap: options.pile,
                ..Default::default()
            },
        )?;
        let part = &options.part;
        let tri =
            TriMesh::new(part.vertices().iter().map(|p| DVec3::new(p.x, p.y, p.z)).collect(), part.faces().to_vec())
                .map_err(|e| SimError::Mesh(format!("the part mesh: {e}")))?;
        Ok(BinWorld {
            options: options.clone(),
            ids: (0..settled.poses.len() as u32).collect(),
            poses: settled.poses,
            looks: 0,
            settle_time_s: settled.time,
            at_rest: settled.at_rest,
            part_shape: SharedShape::new(tri),
        })
    }

    /// The scene's options (part, bin, camera, sensor).
    pub fn options(&self) -> &BinSceneOptions {
        &self.options
    }

    /// `T_world_part` of the parts still in the bin.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// Their instance ids (the ids they had when dropped; picked ones are gone).
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// Parts left.
    pub fn remaining(&self) -> usize {
        self.poses.len()
    }

    /// `T_world_cam`.
    pub fn t_world_cam(&self) -> Pose {
        crate::scene::camera_above(self.options.camera_height)
    }

    /// One look of the camera: render, sense (noise seeded by the scene's seed and the number
    /// of looks so far), ground truth.
    ///
    /// # Errors
    /// The sensor's errors.
    pub fn capture(&mut self) -> Result<BinScene> {
        let seed = self.options.seed ^ self.looks.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        self.looks += 1;
        observe_bin(&self.options, self.poses.clone(), &self.ids, seed, self.settle_time_s, self.at_rest)
    }

    /// Plays a pick with the gripper at `t_world_tcp`, fingers `opening` apart (see the module
    /// docs); a part picked out leaves the bin and the rest settle.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] for a non-finite pose or an opening outside the
    /// gripper's range; the physics' errors while re-settling.
    pub fn execute_pick(&mut self, gripper: &Gripper, t_world_tcp: &Pose, opening: Real) -> Result<PickOutcome> {
        if !t_world_tcp.translation.vector.iter().chain(t_world_tcp.rotation.coords.iter()).all(|v| v.is_finite()) {
            return Err(SimError::param("tool pose", Real::NAN, "must be finite"));
        }
        if !(opening >= gripper.opening[0] - 1e-9 && opening <= gripper.opening[1] + 1e-9) {
            return Err(SimError::param("opening", opening, "must be within the gripper's range"));
        }
        let none = |failure| Ok(PickOutcome { picked: None, failure: Some(failure), settle_time_s: 0.0 });
        let slabs: Vec<(Pose, SharedShape)> = self
            .options
            .bin
            .slabs()
            .into_iter()
            .map(|(he, p)| (p, SharedShape::new(Cuboid::new(DVec3::new(he.x, he.y, he.z)))))
            .collect();
        for gp in &gripper.parts {
            let (pose, shape) = solid(&(t_world_tcp * gp.pose_at(opening)), &gp.shape);
            for (k, p) in self.poses.iter().enumerate() {
                if touches(&pose, &shape, p, &self.part_shape) {
                    return none(PickFailure::Collision {
                        gripper_part: gp.name.clone(),
                        obstacle: format!("part {}", self.ids[k]),
                    });
                }
            }
            if slabs.iter().any(|(p, s)| touches(&pose, &shape, p, s)) {
                return none(PickFailure::Collision { gripper_part: gp.name.clone(), obstacle: "the bin".into() });
            }
        }
        let Some((jaw_pose, jaw)) = jaw_space(gripper, opening) else {
            return Err(SimError::param("gripper", 0.0, "needs a left and a right cuboid finger for a pick"));
        };
        let jaw_world = t_world_tcp * jaw_pose;
        let jaw_shape = SharedShape::new(Cuboid::new(DVec3::new(jaw.x, jaw.y, jaw.z)));
        let inside: Vec<usize> = (0..self.poses.len())
            .filter(|&k| touches(&jaw_world, &jaw_shape, &self.poses[k], &self.part_shape))
            .collect();
        match inside.len() {
            0 => none(PickFailure::Empty),
            1 => {
                let k = inside[0];
                let id = self.ids.remove(k);
                self.poses.remove(k);
                let settled = resettle_in_bin(
                    &self.options.part,
                    &self.options.bin,
                    &self.poses,
                    &DropOptions { collider: self.options.collider, ..Default::default() },
                )?;
                self.poses = settled.poses;
                self.settle_time_s = settled.time;
                self.at_rest = settled.at_rest;
                Ok(PickOutcome { picked: Some(id), failure: None, settle_time_s: settled.time })
            }
            n => none(PickFailure::Several { parts: n }),
        }
    }
}

/// The space between the fingers' inner faces over the length of their pads at an opening:
/// its centre pose in the tool frame and its half extents; `None` without a left and a right
/// cuboid finger.
pub fn jaw_space(gripper: &Gripper, opening: Real) -> Option<(Pose, Vector3)> {
    let corners = |finger: Finger| -> Vec<binpick_core::Point3> {
        gripper
            .parts
            .iter()
            .filter(|p| p.finger == finger && matches!(p.shape, Shape::Cuboid { .. }))
            .flat_map(|p| p.hull_corners(&p.pose_at(opening)))
            .collect()
    };
    let (left, right) = (corners(Finger::Left), corners(Finger::Right));
    if left.is_empty() || right.is_empty() {
        return None;
    }
    let max = |c: &[binpick_core::Point3], k: usize| c.iter().map(|p| p[k]).fold(Real::NEG_INFINITY, Real::max);
    let min = |c: &[binpick_core::Point3], k: usize| c.iter().map(|p| p[k]).fold(Real::INFINITY, Real::min);
    let (x0, x1) = (max(&left, 0), min(&right, 0));
    let (y0, y1) = (min(&left, 1).max(min(&right, 1)), max(&left, 1).min(max(&right, 1)));
    let (z0, z1) = (min(&left, 2).max(min(&right, 2)), max(&left, 2).min(max(&right, 2)));
    if !(x1 > x0 && y1 > y0 && z1 > z0) {
        return None;
    }
    let centre = Translation3::new((x0 + x1) / 2.0, (y0 + y1) / 2.0, (z0 + z1) / 2.0);
    Some((Pose::from_parts(centre, UnitQuaternion::identity()), Vector3::new(x1 - x0, y1 - y0, z1 - z0) / 2.0))
}

/// A gripper solid at a pose as a parry shape (parry's cylinders lie along y, binpick's along z).
fn solid(pose: &Pose, shape: &Shape) -> (Pose, SharedShape) {
    match *shape {
        Shape::Cuboid { half } => (*pose, SharedShape::new(Cuboid::new(DVec3::new(half.x, half.y, half.z)))),
        Shape::Cylinder { radius, half_height } => (
            pose * Pose::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
            ),
            SharedShape::new(Cylinder::new(half_height, radius)),
        ),
    }
}

fn touches(pa: &Pose, a: &SharedShape, pb: &Pose, b: &SharedShape) -> bool {
    intersection_test(&to_rapier(pa), a.as_ref(), &to_rapier(pb), b.as_ref()).map(|r| r.intersecting).unwrap_or(false)
}
