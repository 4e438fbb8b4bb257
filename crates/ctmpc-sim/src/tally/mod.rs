//! What a run amounts to: its summary, its step times, the checks of the theory and its
//! realised cost, tallied step by step.

mod cost;
mod runs;
mod summary;
#[cfg(test)]
mod tests;
mod theory;
mod times;

pub use cost::CostTally;
pub use runs::{RunResult, Tallied};
pub use summary::{quantile, FaultCounts, Summary, SummaryBuilder};
pub use theory::{TheoryBuilder, TheoryCheck};
pub use times::StepTimes;
