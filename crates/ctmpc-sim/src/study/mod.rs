//! Studies over many runs: the Monte Carlo comparison, the band sweep, tracking with a
//! geodesic-distance check.

mod monte_carlo;
pub mod sweep;
mod tracking;

pub use monte_carlo::{compare, seeds, Row, RunValues, Stat};
pub use sweep::{Sweep, SweepPoint};
pub use tracking::{Tracked, Tracking};
