//! A bin that empties as a robot picks from it: the world a simulated cell runs against.
//!
//! [`BinWorld`] holds the parts where physics left them (`T_world_part`, world = bin frame as in
//! [`crate::scene`]). [`BinWorld::capture`] is one look of the depth camera (fresh sensor noise
//! every time); [`BinWorld::execute_pick`] plays a parallel-jaw pick:
//!
//! 1. **approach** — the open gripper at the tool pose must touch nothing: no part, no bin
//!    wall (exact test with parry: every convex gripper part against every part's triangle
//!    mesh and the bin's slabs; a real arm stopped by its collision detection here);
//! 2. **closing, lift, hold** in rapier ([`crate::pick`]): the fingers close with the gripper's
//!    force, the hand rises 10 cm and holds 1 s; the pick succeeds when exactly one part is
//!    still between the fingers, risen with the hand.
//!
//! The part held leaves the bin; the rest — where the fingers and the lift left them — settle
//! again under gravity ([`resettle_in_bin`]): a part leaning on the one taken slides down, a
//! part that slipped out falls back. Given the pose the cell planned for the part
//! ([`BinWorld::execute_pick_planned`]), the outcome has the grasp's accuracy: how far the part
//! sits in the hand from where the plan put it.

use binpick_core::{Pose, Real, Translation3, UnitQuaternion};
use binpick_grasp::{Gripper, Shape};
use rapier3d_f64::glamx::DVec3;
use rapier3d_f64::parry::query::intersection_test;
use rapier3d_f64::parry::shape::{Cuboid, Cylinder, SharedShape, TriMesh};
use serde::Serialize;

use crate::error::{Result, SimError};
use crate::physics::{resettle_in_bin, settle_in_bin, to_rapier, DropOptions, PartCollider};
use crate::pick::{grasp_error, play_pick, PickPhysics, PickStage};
use crate::scene::{observe_bin, BinScene, BinSceneOptions};

/// Why a pick failed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "failure")]
pub enum PickFailure {
    /// The open gripper hit something on the way in (approach).
    Collision {
        /// The gripper part that hit.
        gripper_part: String,
        /// What it hit: `"part 7"` or `"the bin"`.
        obstacle: String,
    },
    /// Nothing between the fingers when they closed (closing).
    Empty,
    /// More than one part came up in the hand (lift).
    Several {
        /// How many.
        parts: usize,
    },
    /// The fingers closed on a part but it did not rise with the hand (lift).
    Slipped,
    /// The part rose with the hand and fell out while it held still (hold).
    Dropped,
}

impl PickFailure {
    /// The stage it happened in.
    pub fn stage(&self) -> PickStage {
        match self {
            PickFailure::Collision { .. } => PickStage::Approach,
            PickFailure::Empty => PickStage::Closing,
            PickFailure::Several { .. } | PickFailure::Slipped => PickStage::Lift,
            PickFailure::Dropped => PickStage::Hold,
        }
    }
}

/// What a pick did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PickOutcome {
    /// The instance id of the part picked out, when one was.
    pub picked: Option<u32>,
    /// Why not, when not.
    pub failure: Option<PickFailure>,
    /// Simulated settling time of the rest of the bin after a pick, seconds.
    pub settle_time_s: Real,
    /// The fingers' opening when they stopped closing, metres (0 when they never closed).
    pub closed_at: Real,
    /// How far the held part slid in the hand while it was held, metres.
    pub slip: Real,
    /// The grasp's accuracy, when the planned part pose was given and a part was held: the
    /// distance between the part's centre in the hand and where the plan put it, metres, and
    /// the angle between the two orientations, radians (for a symmetric part, including turns
    /// about its axis that change nothing).
    pub grasp_error: Option<(Real, Real)>,
    /// Simulated time of the closing, lift and hold, seconds.
    pub pick_time_s: Real,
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
    /// gripper's range; the physics' errors.
    pub fn execute_pick(&mut self, gripper: &Gripper, t_world_tcp: &Pose, opening: Real) -> Result<PickOutcome> {
        self.execute_pick_planned(gripper, t_world_tcp, opening, None)
    }

    /// [`BinWorld::execute_pick`], with the part's pose as the cell located it
    /// (`T_world_part`) for the grasp's accuracy.
    ///
    /// # Errors
    /// As [`BinWorld::execute_pick`].
    pub fn execute_pick_planned(
        &mut self,
        gripper: &Gripper,
        t_world_tcp: &Pose,
        opening: Real,
        planned: Option<&Pose>,
    ) -> Result<PickOutcome> {
        if !t_world_tcp.translation.vector.iter().chain(t_world_tcp.rotation.coords.iter()).all(|v| v.is_finite()) {
            return Err(SimError::param("tool pose", Real::NAN, "must be finite"));
        }
        if !(opening >= gripper.opening[0] - 1e-9 && opening <= gripper.opening[1] + 1e-9) {
            return Err(SimError::param("opening", opening, "must be within the gripper's range"));
        }
        let none = |failure| {
            Ok(PickOutcome {
                picked: None,
                failure: Some(failure),
                settle_time_s: 0.0,
                closed_at: 0.0,
                slip: 0.0,
                grasp_error: None,
                pick_time_s: 0.0,
            })
        };
        let slabs: Vec<(Pose, SharedShape)> = self
            .options
            .bin
            .slabs()
            .into_iter()
            .map(|(he, p)| (p, SharedShape::new(Cuboid::new(DVec3::new(he.x, he.y, he.z)))))
            .collect();
        // A suction cup touches the part it picks: its approach is checked backed off by the
        // seal's flatness (what the bellows take up), and the pick finds the surface.
        let approach = match gripper.seal {
            Some(seal) => t_world_tcp * Pose::translation(0.0, 0.0, -seal.flatness),
            None => *t_world_tcp,
        };
        for gp in &gripper.parts {
            let (pose, shape) = solid(&(approach * gp.pose_at(opening)), &gp.shape);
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
        // Jaws spreading in a bore need the bore: the pick plays the parts as their convex
        // pieces (their hulls fill it); the bin settles again as it was made.
        let collider = if gripper.kind == binpick_grasp::GraspKind::Internal {
            PartCollider::Pieces
        } else {
            self.options.collider
        };
        let played = play_pick(
            &self.options.part,
            &collider,
            &self.options.bin,
            &self.poses,
            gripper,
            t_world_tcp,
            opening,
            &PickPhysics::default(),
        )?;
        let failure = match (played.held, played.failed_at) {
            (Some(_), _) => None,
            (None, Some(PickStage::Closing)) => Some(PickFailure::Empty),
            (None, Some(PickStage::Hold)) => Some(PickFailure::Dropped),
            (None, _) if played.in_hand > 1 => Some(PickFailure::Several { parts: played.in_hand }),
            (None, _) => Some(PickFailure::Slipped),
        };
        let mut poses = played.poses;
        let picked = played.held.map(|k| {
            poses.remove(k);
            self.ids.remove(k)
        });
        let centre = self.options.part.bounds().map(|b| b.center()).unwrap_or_else(binpick_core::Point3::origin);
        let grasp_error = match (played.t_tcp_part, planned) {
            (Some(actual), Some(planned)) => Some(grasp_error(&actual, &(t_world_tcp.inverse() * planned), &centre)),
            _ => None,
        };
        // The rest where the pick left them, settled again (a part that slipped falls back).
        let settled = resettle_in_bin(
            &self.options.part,
            &self.options.bin,
            &poses,
            &DropOptions { collider: self.options.collider, ..Default::default() },
        )?;
        self.poses = settled.poses;
        self.settle_time_s = settled.time;
        self.at_rest = settled.at_rest;
        Ok(PickOutcome {
            picked,
            failure,
            settle_time_s: settled.time,
            closed_at: played.closed_at,
            slip: played.slip,
            grasp_error,
            pick_time_s: played.time,
        })
    }
}

/// A gripper solid at a pose as a parry shape (parry's cylinders lie along y, binpick's along z).
pub(crate) fn solid(pose: &Pose, shape: &Shape) -> (Pose, SharedShape) {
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
