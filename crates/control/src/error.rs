//! The error type of binpick-control.

/// What went wrong in kinematics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// The joint vector has the wrong length.
    #[error("{what}: expected {expected} joint values, got {got}")]
    JointCount {
        /// What was being computed.
        what: &'static str,
        /// The chain's joint count.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what}: non-finite value")]
    NonFinite {
        /// Which value.
        what: &'static str,
    },
    /// A robot description (URDF) is invalid: what is wrong, naming the joint or link.
    #[error("robot description: {0}")]
    Urdf(String),
    /// A task names a mode it does not define.
    #[error("task: {at}: no mode `{name}`")]
    NoMode {
        /// Where the name stands (`initial`, `transitions[3]`).
        at: String,
        /// The name.
        name: String,
    },
    /// A task defines a mode twice.
    #[error("task: mode `{0}` is defined twice")]
    DuplicateMode(String),
    /// A guard that does not parse.
    #[error("task: {at}.guard `{guard}`: {error}")]
    Guard {
        /// The transition (`transitions[3]`).
        at: String,
        /// The guard's text.
        guard: String,
        /// Where it stops making sense.
        error: GuardError,
    },
    /// A mode whose law the runner does not implement.
    #[error("task: mode `{mode}`: no law `{law}` (this runner knows {})", known.join(", "))]
    UnknownLaw {
        /// The mode.
        mode: String,
        /// Its law.
        law: String,
        /// The laws the runner knows.
        known: Vec<String>,
    },
    /// A guard reads a name that no signal or reset sets.
    #[error("task: a guard reads `{0}`, which no signal or reset sets")]
    UnknownSignal(String),
    /// Inverse kinematics found no joint vector within the limits that reaches the pose.
    #[error("no inverse-kinematics solution within the joint limits (best: {position_error:.2e} m, {orientation_error:.2e} rad off after {attempts} starts)")]
    Unreachable {
        /// Position error of the best attempt, metres.
        position_error: f64,
        /// Orientation error of the best attempt, radians.
        orientation_error: f64,
        /// Starts tried.
        attempts: usize,
    },
}

/// Why a guard's text does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum GuardError {
    /// A character that no token starts with.
    #[error("unexpected character `{0}`")]
    Character(char),
    /// A token where none of its kind may stand.
    #[error("unexpected `{0}`")]
    Token(String),
    /// A `(` without its `)`.
    #[error("missing `)`")]
    MissingParen,
    /// The text ends inside an expression.
    #[error("the expression ends too early")]
    EndsEarly,
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, ControlError>;
