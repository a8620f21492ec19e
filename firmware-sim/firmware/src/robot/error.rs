//! The error type of the velocity IK.

use super::ParamError;

/// Why a velocity-IK call returned no command.
///
/// On any error no command is produced; the caller decides how to stop (see
/// [`crate::robot::ik::stop_step`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum IkError {
    /// A joint position, task twist, previous command, Jacobian or time step is NaN or infinite.
    NonFiniteInput,
    /// The time step is not > 0.
    BadTimeStep,
    /// The robot parameters are invalid.
    Params(ParamError),
    /// The IK settings are invalid (weights, ε or λ_max not finite and > 0, or a negative or
    /// non-finite null-space gain).
    BadConfig,
    /// `JW⁻¹Jᵀ + λ²I` was not positive definite (only possible with extreme weights or ε).
    SolverFailed,
    /// The computation overflowed to a non-finite value.
    NonFiniteResult,
}

impl From<ParamError> for IkError {
    fn from(e: ParamError) -> Self {
        Self::Params(e)
    }
}

impl core::fmt::Display for IkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFiniteInput => write!(f, "non-finite input"),
            Self::BadTimeStep => write!(f, "time step must be > 0"),
            Self::Params(e) => write!(f, "invalid robot parameters: {e}"),
            Self::BadConfig => write!(f, "invalid IK configuration"),
            Self::SolverFailed => write!(f, "linear solve failed"),
            Self::NonFiniteResult => write!(f, "non-finite result"),
        }
    }
}
