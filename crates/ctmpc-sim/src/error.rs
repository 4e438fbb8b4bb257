//! The error type of `ctmpc-sim`.

use std::path::PathBuf;

use ctmpc_model::ModelError;

/// Everything that can go wrong when a scenario is read, a closed loop is run or its
/// outputs are written. A controller that fails at a step is *not* an error of the run
/// by itself: it is recorded in the step's record and ends the run
/// ([`crate::Outcome::Stopped`], reported by the command as [`SimError::Stopped`]) only
/// when the controller offers no fallback input.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A file could not be read or written.
    #[error("cannot {action} `{path}`: {source}; {}", io_advice(.source))]
    Io {
        /// `read`, `write` or `create directory`.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A scenario file is not valid TOML, or a key is unknown, missing or has the wrong
    /// type. `line` and `column` are 1-based and point at the offending key or value.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The scenario file (or `<string>` when parsed from memory).
        path: String,
        /// The line of the offending key or value.
        line: usize,
        /// The column.
        column: usize,
        /// What is wrong, as the TOML reader says it (names the key).
        message: String,
    },
    /// A scenario value is well-formed but not admissible.
    #[error("scenario: `{key}` {reason}")]
    Invalid {
        /// The key, as a dotted path (`controller.horizon`).
        key: String,
        /// What is wrong and what to change.
        reason: String,
    },
    /// A vector in the scenario has the wrong number of components for the plant.
    #[error("scenario: `{key}` has {got} components but the plant needs {expected}")]
    Dimension {
        /// The key, as a dotted path.
        key: String,
        /// The plant's dimension.
        expected: usize,
        /// The number of values given.
        got: usize,
    },
    /// A recorded series (CSV) has a line that is not a number, or the wrong columns.
    #[error("{path}:{line}: {reason}")]
    Csv {
        /// The CSV file.
        path: PathBuf,
        /// The 1-based line.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A recorded series or a forecast is shorter than the run needs.
    #[error("{what} holds {got} values but the run needs {needed} ({formula}); supply a longer series or reduce `steps` or `controller.horizon`")]
    TooShort {
        /// Which series.
        what: String,
        /// The number of values needed.
        needed: usize,
        /// How `needed` follows from the run (`T + N + 1 = 200 + 10 + 1`: the price of
        /// steps `0..=T+N`).
        formula: String,
        /// The number available.
        got: usize,
    },
    /// A run stopped before its last step (a controller failure without fallback, or a
    /// plant step that was not finite); the record up to that step was written.
    #[error("the run stopped at step {step}: {message}")]
    Stopped {
        /// The step.
        step: usize,
        /// Why.
        message: String,
    },
    /// A feature of the scenario that needs a lower layer which this build cannot serve.
    #[error("{what} is not available: {reason}")]
    Unavailable {
        /// What was asked for.
        what: String,
        /// Why, and what to use instead.
        reason: String,
    },
    /// Another live run is writing into the output folder.
    #[error("{} is in use by process {pid} (`{command}`); wait for it to finish (or pass `--wait`), or write elsewhere with `--out`", .dir.display())]
    Locked {
        /// The output folder.
        dir: PathBuf,
        /// The process that holds it.
        pid: u32,
        /// Its command line.
        command: String,
    },
    /// A plot could not be drawn.
    #[error("plot `{path}`: {message}")]
    Plot {
        /// The output file.
        path: PathBuf,
        /// The drawing backend's message.
        message: String,
    },
    /// JSON (de)serialisation failed (a run or a metric file).
    #[error("JSON `{path}`: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The serde_json error (names line and column when reading).
        #[source]
        source: serde_json::Error,
    },
    /// An error from the plant layer (dynamics, boxes, references, disturbances).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// An error from the metric layer.
    #[error(transparent)]
    Metric(#[from] ctmpc_metric::MetricError),
    /// An error from the geodesic layer (settings).
    #[error(transparent)]
    Geodesic(#[from] ctmpc_geodesic::GeodesicError),
    /// An error from the MPC layer (settings).
    #[error(transparent)]
    Mpc(#[from] ctmpc_mpc::MpcError),
}

impl SimError {
    /// An [`SimError::Invalid`] from a key and a reason.
    pub(crate) fn invalid(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            key: key.into(),
            reason: reason.into(),
        }
    }

    /// An [`SimError::Io`] from an action, a path and the OS error.
    /// An I/O error (`action` is `read`, `write`, `create directory`, ...).
    pub(crate) fn io(
        action: &'static str,
        path: impl Into<PathBuf>,
        source: std::io::Error,
    ) -> Self {
        Self::Io {
            action,
            path: path.into(),
            source,
        }
    }
}

/// What to change after an I/O error, by its kind.
fn io_advice(e: &std::io::Error) -> &'static str {
    match e.kind() {
        std::io::ErrorKind::NotFound => "check that the path exists",
        std::io::ErrorKind::PermissionDenied => "check the permissions of the file or folder",
        std::io::ErrorKind::InvalidData => "the file is not UTF-8 text; save it as UTF-8",
        _ => "check that the path exists and is accessible",
    }
}
