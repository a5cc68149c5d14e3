//! # binpick-core
//!
//! The geometry every other binpick crate speaks: poses, pinhole cameras with lens distortion,
//! depth images and point clouds, ellipses and conics (including the exact image of a 3-D
//! circle), homographies, rigid fits and triangle meshes.
//!
//! Design choices:
//! - **f64 everywhere in algorithms**, nalgebra types re-exported from [`math`] so that every
//!   crate names them the same way (as parry does with its `math` module).
//! - **Frames**: the camera frame is OpenCV's (x right, y down, z forward) and pixel centres sit
//!   at integer coordinates. A transform named `T_a_b` maps coordinates given in frame `b` into
//!   frame `a`; in code that is `t_a_b: Pose`, applied as `t_a_b * p_b`.
//! - **No I/O and no hidden randomness**: functions that sample take a seed, and the generator is
//!   ChaCha8 so the same seed gives the same samples on every platform and release.
//! - **Preconditions in types**: an algorithm that needs normals takes an [`OrientedCloud`],
//!   which cannot exist without one normal per point.
#![deny(missing_docs)]

pub mod bin;
pub mod bvh;
pub mod camera;
pub mod cloud;
pub mod depth;
pub mod ellipse;
pub mod error;
pub mod homography;
pub mod math;
pub mod mesh;
pub mod piston;
pub mod rigid;

pub use bin::{BinBackground, CalibratedBin};
pub use bvh::MeshBvh;
pub use camera::{BrownConrady, CameraIntrinsics};
pub use cloud::{Aabb, OrientedCloud, PointCloud};
pub use depth::{depth_from_organised, CloudBuffers, DepthImage, GridNormalOptions, RayTable};
pub use ellipse::{circle_image, Conic, Ellipse};
pub use error::CoreError;
pub use homography::Homography;
pub use math::*;
pub use mesh::Mesh;
pub use piston::PistonShape;
pub use rigid::{rigid_fit, RigidFit};
