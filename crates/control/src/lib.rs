//! binpick robot control. So far: serial-chain kinematics — chains from standard
//! Denavit–Hartenberg tables (the Puma 560 of the servoing paper built in) or URDF, forward
//! kinematics, the geometric Jacobian, damped-least-squares inverse kinematics within joint
//! limits; hybrid automata (modes with control laws, guarded task and data transitions,
//! resets, a timestamped trace), built in code or read from TOML, with the servoing paper's
//! task built in. The visual-servo laws and their simulation come next (see the issues).

#![deny(missing_docs)]

pub mod automaton;
pub mod error;
pub mod kinematics;
pub mod servo;
pub mod urdf;

pub use automaton::{Automaton, AutomatonSpec, TransitionKind};
pub use error::{ControlError, GuardError, Result};
pub use kinematics::{Chain, DhLink, IkOptions, IkSolution, Joint, JointKind};
