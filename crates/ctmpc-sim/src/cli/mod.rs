//! The commands of the `ctmpc` binary as library functions (the binary and the root
//! examples are thin wrappers around these): the options, the progress bars, one file
//! per command.

mod compare;
mod metric;
mod options;
mod progress;
mod scenario_run;
mod simulate;
mod sweep;
mod synthesize;

pub use compare::compare_command;
pub use options::{load_scenario, CommonOptions};
pub use progress::progress_bar;
pub use scenario_run::write_result;
pub use simulate::simulate_command;
pub use sweep::sweep_command;
pub use synthesize::synthesize_command;
