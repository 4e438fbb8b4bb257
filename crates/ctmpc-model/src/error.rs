//! The error type of `ctmpc-model`.

/// Everything that can go wrong when a plant, a reference, a disturbance or a forecast is
/// built or evaluated from input the caller controls.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// A slice or sequence had the wrong length.
    #[error("{what}: expected length {expected}, got {got}; pass exactly {expected} values")]
    DimensionMismatch {
        /// What was being read.
        what: &'static str,
        /// The length required.
        expected: usize,
        /// The length supplied.
        got: usize,
    },
    /// A NaN or an infinity reached a function that needs finite numbers.
    #[error("{what}[{index}] is {value}, not a finite number; check the caller's data")]
    NonFinite {
        /// What was being read.
        what: &'static str,
        /// The component that is not finite.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A value lies outside the box it is required to lie in.
    #[error(
        "{what}[{index}] = {value} is outside [{lo}, {hi}]; keep it in the box or enlarge the box"
    )]
    OutOfBox {
        /// What was being checked (for example `state` or `reference state at step 12`).
        what: String,
        /// The offending component.
        index: usize,
        /// Its value.
        value: f64,
        /// The lower bound of that component.
        lo: f64,
        /// The upper bound of that component.
        hi: f64,
    },
    /// A parameter is out of its admissible range.
    #[error("parameter `{name}` = {value} is invalid: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is required of it.
        reason: &'static str,
    },
    /// A signal is malformed: a `sum` without parts, nested too deep or with too many
    /// parts, or an invalid part of a sum.
    #[error("signal{path}: {reason}")]
    InvalidSignal {
        /// Where in the signal, as `.parts[1].parts[0]` (empty: the signal itself).
        path: String,
        /// What is wrong and what to change.
        reason: String,
    },
    /// A box has a lower bound above its upper bound, or a non-finite bound.
    #[error("box `{what}`: component {index} has bounds [{lo}, {hi}]; need finite lo <= hi")]
    InvalidBox {
        /// Which box.
        what: &'static str,
        /// The component.
        index: usize,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A forecast or a recorded series is shorter than what is asked of it.
    #[error("{what} holds {got} values but {needed} are needed; supply a longer one or shorten the horizon")]
    TooShort {
        /// Which sequence.
        what: &'static str,
        /// The number of values needed.
        needed: usize,
        /// The number available.
        got: usize,
    },
}
