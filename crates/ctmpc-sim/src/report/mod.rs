//! Reports of runs and studies: the tables, the results file and page, the text reports.

pub mod results;
mod tables;
mod text;

pub use results::{MetricInfo, PlantInfo, ResultsFile, ScenarioResults};
pub use tables::{
    checks_table, cost_legend, findings, markdown_table, robustness_table, text_table,
};
pub use text::{metric_report, run_report, search_report};
