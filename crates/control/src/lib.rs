//! binpick robot control. So far: serial-chain kinematics — chains from standard
//! Denavit–Hartenberg tables (the Puma 560 of the servoing paper built in) or URDF, forward
//! kinematics, the geometric Jacobian, damped-least-squares inverse kinematics within joint
//! limits. The visual-servo laws and the hybrid automaton come next (see the issues).

#![deny(missing_docs)]

pub mod error;
pub mod kinematics;
pub mod urdf;

pub use error::{ControlError, Result};
pub use kinematics::{Chain, DhLink, IkOptions, IkSolution, Joint, JointKind};
