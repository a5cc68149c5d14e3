//! binpick grasp planning: grippers as convex parts, key grasp frames (KGFs) with degrees of
//! freedom, and their evaluation by depth-image collision and threat volumes — section IV of
//! Buchholz, Futterlieb, Winkelbach and Wahl, *Efficient bin-picking and grasp planning based
//! on depth data*; and the push and stretch grasp of pistons on a belt (`piston`, section 3 of
//! the pistons paper).

#![deny(missing_docs)]

pub mod error;
pub mod gripper;
pub mod piston;
pub mod plan;
pub mod propose;

pub use error::{GraspError, Result};
pub use gripper::{
    Dof, DofKind, Finger, GraspKind, GraspsFile, Gripper, GripperFile, GripperPart, Kgf, PartMassFile, Seal, SealFile,
    Shape,
};
pub use piston::{BeltPiston, ForceWindow, PinGripper, PistonAction, PistonSpec, PushOptions, GRAVITY};
pub use plan::{
    lip_points, plan_grasps, plan_kgf, seal_camera, seal_ortho, suction_load, Grasp, GraspScene, Known, LipContact,
    Load, OrthoImage, PlanOptions, SealCheck, Volumes, HOLD_SAFETY, KNOWN_TOLERANCE,
};
pub use propose::{propose_kgfs, propose_suction_kgfs, ProposeOptions};
