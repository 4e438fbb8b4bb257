//! Plots of a run (plotters; SVG and PNG).
//!
//! - `states`: each state against its reference over time (the paper's Fig. 2);
//! - `input`: the applied input with the input box;
//! - `disturbance`: the actual disturbance, its one-step-ahead forecast and its
//!   deterministic part;
//! - `distance`: `d(x_k, x*_k)` on a log scale with the bound `(1-beta)^{k/2} d_0`
//!   (eq. shrinking_Rdist) and the Euclidean error;
//! - `overview`: the four in one figure.
//!
//! The `x` axis is the step index `k` of the records. A series of a long run is decimated
//! before it reaches plotters (per bucket of consecutive steps its least and its largest
//! value, in order; about 4000 points per series), so that the memory and the size of the
//! files do not grow with the number of steps; runs of up to 3999 steps are drawn exactly.
//!
//! PNG text is rendered with DejaVu Sans (Bitstream Vera licence, shipped in `assets/`),
//! registered with plotters' `ab_glyph` backend, so no system font library is needed.

mod comparison;
mod decimate;
mod run;
mod style;
mod sweep;
#[cfg(test)]
mod tests;

pub use comparison::{draw_comparison, write_comparison};
pub use run::{
    draw_distance, draw_disturbance, draw_input, draw_overview, draw_states, write_plots,
};
pub use style::{register_fonts, PlotOptions, FONT};
pub use sweep::{draw_sweep, write_sweep};
