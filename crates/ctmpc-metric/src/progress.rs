//! Progress of a synthesis, a proof or a search, reported to the caller as it happens.
//!
//! The library never prints: it calls [`Progress::event`] and the caller (a progress bar,
//! a log, a test) decides what to show. No terminal types appear in library signatures.

use crate::SolveStatus;

/// What just happened in a synthesis, a proof or a search.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ProgressEvent {
    /// An SDP round of the cutting-plane loop ended.
    Round {
        /// The round number (0 = the first solve).
        round: usize,
        /// The samples `(x, u, nu)` imposed in it.
        samples: usize,
        /// The SDP's status.
        status: SolveStatus,
        /// The smallest eigenvalue at the verification points after it.
        verified_margin: f64,
        /// The cuts it added.
        cuts: usize,
        /// Seconds since the synthesis started.
        elapsed_s: f64,
    },
    /// A batch of proof cells was bounded.
    ProofCells {
        /// The inequality being proven (`"tractable_con"`, `"W lower bound"`, ...).
        what: &'static str,
        /// Cells bounded so far in this inequality.
        cells: usize,
        /// Share of the box proven so far (normalised volume, `0..=1`).
        proven_share: f64,
    },
    /// A proof of the whole box ended.
    ProofDone {
        /// Whether everything was proven.
        proven: bool,
        /// Cells over all inequalities (of the failing one when not proven).
        cells: usize,
        /// Wall time of the proof (s).
        time_s: f64,
    },
    /// A search is about to try a synthesis with these settings.
    AttemptStarted {
        /// The attempt's number in the search (0-based).
        index: usize,
        /// Its `beta`.
        beta: f64,
        /// Its degree of `W`.
        w_degree: u32,
        /// The states `W` may depend on (`None`: those the input does not act on).
        w_states: Option<Vec<usize>>,
    },
    /// A search attempt ended (its record is also in the final report).
    Attempt(crate::BetaAttempt),
}

/// Receives [`ProgressEvent`]s. Implementations must be cheap (the proof calls it once per
/// batch of cells) and thread-safe.
pub trait Progress: Sync {
    /// Called for every event.
    fn event(&self, event: &ProgressEvent);
}

/// Ignores every event (what [`crate::synthesize`] and [`crate::prove`] use).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn event(&self, _event: &ProgressEvent) {}
}

impl<F: Fn(&ProgressEvent) + Sync> Progress for F {
    fn event(&self, event: &ProgressEvent) {
        self(event)
    }
}
