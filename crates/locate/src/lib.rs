//! binpick 3D localisation: RANSAM (random sample matching) of CAD parts in single-view depth
//! scans, after sections II–III of Buchholz, Futterlieb, Winkelbach and Wahl, *Efficient
//! bin-picking and grasp planning based on depth data*.
//!
//! The flow: [`Model::build`] samples the part and fills its dipole relation table (or
//! [`Model::from_bytes`] loads a cached one); [`Scan::from_depth`] or [`Scan::from_cloud`]
//! prepares the scan (normals, bin removal, thinning); [`locate`] runs RANSAM rounds, refines
//! with ICP ([`icp`]), verifies and extracts every instance; [`eval`] scores the result against
//! ground truth.

#![deny(missing_docs)]

pub mod calibrate;
pub mod edges;
pub mod error;
pub mod eval;
pub mod features;
pub mod icp;
pub mod model;
pub mod occupancy;
pub mod refine;
pub mod scan;
pub mod search;
pub mod visibility;
pub mod voxel;

pub use error::{LocateError, Result};
pub use icp::{IcpOptions, IcpResult};
pub use model::{check_part_size, Model, ModelOptions};
pub use scan::{Scan, ScanScale};
pub use search::{check_pose, locate, LocateOptions, LocateReport, LocateTimings, Located, PoseCheck, SearchMode};
