//! A closed-loop run: the records, the sinks they go to, the loop, the injected faults,
//! the distance it records, streaming to disk and the files of a run.

mod closed_loop;
mod distance;
pub mod files;
mod generated;
mod inject;
pub mod own;
mod record;
mod sink;
pub mod stream;

pub(crate) use closed_loop::{run_loop, unended, LoopSpec, Sliding};
pub use closed_loop::{simulate, simulate_into, RunSetup};
pub use distance::{DistanceMeasure, Euclidean, GeodesicDistance, StraightLineLength};
pub(crate) use generated::Generated;
pub use record::{Outcome, PriceSeries, Run, RunEnd, RunHeader, StepRecord};
pub use sink::{Collect, Discard, RecordSink};
