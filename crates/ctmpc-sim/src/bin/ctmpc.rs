//! The `ctmpc` command: synthesise a metric, simulate a scenario, compare the baselines.
//!
//! ```text
//! cargo run --release -p ctmpc-sim --bin ctmpc -- synthesize examples/scenarios/lotka_volterra.toml
//! cargo run --release -p ctmpc-sim --bin ctmpc -- simulate examples/scenarios/lotka_volterra_offset.toml
//! cargo run --release -p ctmpc-sim --bin ctmpc -- compare examples/scenarios/lotka_volterra.toml \
//!     examples/scenarios/lotka_volterra_offset.toml --seeds 20 --results docs/results.md
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use ctmpc_sim::app::{
    compare_command, load_scenario, simulate_command, synthesize_command, CommonOptions,
};
use ctmpc_sim::scenario::ControllerKind;

/// Contraction-constrained MPC with disturbance forecasts: closed-loop experiments.
#[derive(Debug, Parser)]
#[command(name = "ctmpc", version, about, long_about = None)]
struct Cli {
    /// Output folder (default: the scenario's `output.dir`, `out/`).
    #[arg(long, global = true)]
    out: Option<PathBuf>,
    /// Override the number of steps T.
    #[arg(long, global = true, value_parser = at_least_one)]
    steps: Option<usize>,
    /// Use this metric JSON file (from `ctmpc synthesize`) instead of synthesising.
    #[arg(long, global = true)]
    metric: Option<PathBuf>,
    /// Accept a metric file that carries no valid proof (sampled only). The run then
    /// reports the metric as unproven; the contraction guarantee does not hold.
    #[arg(long, global = true)]
    allow_unproven_metric: bool,
    /// No progress bars.
    #[arg(long, short, global = true)]
    quiet: bool,
    /// Stop each run at its first fault (a state outside the metric's domain, a lost
    /// measurement, a failed solve) instead of keeping control; exit code 1.
    #[arg(long, global = true)]
    strict: bool,
    /// Worker threads for Monte Carlo runs (default: one per core). `--threads 1` gives
    /// step times without contention between runs.
    #[arg(long, global = true, value_parser = at_least_one)]
    threads: Option<usize>,
    /// Wait for another run that writes into the same output folder instead of refusing
    /// to start.
    #[arg(long, global = true)]
    wait: bool,
    /// The contraction rate of the metric, overriding `[metric] beta`: a number in (0, 1],
    /// or `max` for the largest beta whose metric is proven (and usable on the reference
    /// region), found by a bracketing search that prints every attempt.
    #[arg(long, global = true, value_parser = ctmpc_sim::scenario::BetaChoice::parse)]
    beta: Option<ctmpc_sim::scenario::BetaChoice>,
    /// The metric cache folder (default: `.cache/metrics` in the output folder, i.e.
    /// `out/.cache/metrics`). A synthesised metric is stored there under the hash of the
    /// plant and every synthesis setting; a hit is checked like a metric file.
    #[arg(long, global = true, value_name = "DIR")]
    cache: Option<PathBuf>,
    /// Neither read nor write the metric cache.
    #[arg(long, global = true, conflicts_with = "cache")]
    no_cache: bool,
    /// When a fixed beta does not prove, skip the quick search for the largest beta that
    /// does (the error then names no proven beta).
    #[arg(long, global = true)]
    no_search: bool,
    /// More log messages on standard error (-v: info, -vv: debug; default: warnings).
    #[arg(long, short, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

/// The controller kinds, as command-line values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
#[value(rename_all = "snake_case")]
enum Kind {
    Ccmpc,
    CcmpcBand,
    CcmpcHold,
    Empc,
    FeedbackFf,
    OpenLoop,
}

impl From<Kind> for ControllerKind {
    fn from(k: Kind) -> Self {
        match k {
            Kind::Ccmpc => ControllerKind::Ccmpc,
            Kind::CcmpcHold => ControllerKind::CcmpcHold,
            Kind::CcmpcBand => ControllerKind::CcmpcBand,
            Kind::Empc => ControllerKind::Empc,
            Kind::FeedbackFf => ControllerKind::FeedbackFf,
            Kind::OpenLoop => ControllerKind::OpenLoop,
        }
    }
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Synthesise the scenario's contraction metric; write it as JSON and print its report
    /// (`--beta max`: the largest beta that proves). A beta that does not prove writes no
    /// file and says what to change.
    Synthesize {
        /// The scenario file (TOML).
        scenario: PathBuf,
    },
    /// Run the closed loop; write CSV, JSON and plots; print the checks of the theory.
    Simulate {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Run this controller instead of the scenario's.
        #[arg(long, value_enum)]
        controller: Option<Kind>,
        /// Monte Carlo over this many noise realisations (seeds from the scenario's on).
        #[arg(long, default_value_t = 1, value_parser = at_least_one)]
        seeds: usize,
    },
    /// Run the baseline set on each scenario and print the comparison table.
    Compare {
        /// The scenario files (TOML).
        #[arg(required = true)]
        scenarios: Vec<PathBuf>,
        /// Monte Carlo over this many noise realisations (mean and std).
        #[arg(long, default_value_t = 1, value_parser = at_least_one)]
        seeds: usize,
        /// The controllers to compare (default: all six: open_loop, feedback_ff, ccmpc, ccmpc_band where the scenario gives a band, ccmpc_hold, empc).
        #[arg(long, value_enum, value_delimiter = ',')]
        controllers: Vec<Kind>,
        /// Also write the table as Markdown to this file (e.g. docs/results.md).
        #[arg(long)]
        results: Option<PathBuf>,
    },
    /// The economic band's trade-off: run the banded CCMPC for each band and plot the
    /// realised cost and the largest distance to the reference against it.
    Sweep {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// The bands rho (Riemannian radii), comma-separated; 0 is the paper's CCMPC.
        #[arg(long, value_delimiter = ',', required = true)]
        band: Vec<f64>,
        /// Noise realisations per band (mean and std).
        #[arg(long, default_value_t = 1, value_parser = at_least_one)]
        seeds: usize,
        /// Also write the sweep's table as Markdown to this file.
        #[arg(long)]
        results: Option<PathBuf>,
    },
}

fn run(cli: Cli) -> Result<(), ctmpc_sim::SimError> {
    let command = std::env::args().skip(1).fold(
        String::from("cargo run --release -p ctmpc-sim --bin ctmpc --"),
        |acc, a| acc + " " + &a,
    );
    let opts = CommonOptions {
        out: cli.out,
        steps: cli.steps,
        metric: cli.metric,
        allow_unproven_metric: cli.allow_unproven_metric,
        quiet: cli.quiet,
        strict: cli.strict,
        command,
        wait: cli.wait,
        beta: cli.beta,
        cache: cli.cache,
        no_cache: cli.no_cache,
        no_search: cli.no_search,
    };
    match cli.command {
        Command::Synthesize { scenario } => {
            let s = load_scenario(&scenario, &opts)?;
            let (report, _) = synthesize_command(&s, &opts)?;
            print!("{report}");
        }
        Command::Simulate {
            scenario,
            controller,
            seeds,
        } => {
            let s = load_scenario(&scenario, &opts)?;
            let (report, results) = simulate_command(&s, controller.map(Into::into), seeds, &opts)?;
            print!("{report}");
            let own_seed = results
                .scenarios
                .first()
                .and_then(|sc| sc.rows.first())
                .and_then(|row| row.values.first());
            if let Some(ctmpc_sim::Outcome::Stopped { step, message }) =
                own_seed.map(|v| &v.outcome)
            {
                return Err(ctmpc_sim::SimError::Stopped {
                    step: *step,
                    message: message.clone(),
                });
            }
        }
        Command::Compare {
            scenarios,
            seeds,
            controllers,
            results,
        } => {
            let loaded = scenarios
                .iter()
                .map(|p| load_scenario(p, &opts))
                .collect::<Result<Vec<_>, _>>()?;
            let kinds: Vec<ControllerKind> = if controllers.is_empty() {
                ControllerKind::ALL.to_vec()
            } else {
                controllers.into_iter().map(Into::into).collect()
            };
            let (report, _) = compare_command(&loaded, &kinds, seeds, &opts, results.as_deref())?;
            print!("{report}");
        }
        Command::Sweep {
            scenario,
            band,
            seeds,
            results,
        } => {
            let s = load_scenario(&scenario, &opts)?;
            if let Some(path) = &results {
                ctmpc_sim::output::check_file_writable(path)?;
            }
            let (report, sweep) = ctmpc_sim::sweep::sweep_command(&s, &band, seeds, &opts)?;
            print!("{report}");
            if let Some(path) = results {
                let page = format!(
                    "# Band sweep of `{}`\n\nRegenerate with `{}`.\n\n{}",
                    sweep.scenario,
                    opts.command,
                    sweep.markdown()
                );
                ctmpc_sim::output::write_text(&path, &page)?;
                println!("wrote {}", path.display());
            }
        }
    }
    Ok(())
}

/// A count of 1 or more (`--seeds`, `--threads`, `--steps`): 0 is refused, not run as 1.
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("{e}: give a whole number of at least 1")),
    }
}

/// A tiny logger: `level: message` on standard error.
struct StderrLogger;

impl log::Log for StderrLogger {
    fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
        metadata.level() <= log::max_level()
    }
    fn log(&self, record: &log::Record<'_>) {
        if self.enabled(record.metadata()) {
            eprintln!(
                "{}: [{}] {}",
                record.level().as_str().to_lowercase(),
                record.target(),
                record.args()
            );
        }
    }
    fn flush(&self) {}
}

static LOGGER: StderrLogger = StderrLogger;

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build_global()
        {
            eprintln!("warning: --threads {n} ignored: {e}");
        }
    }
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(match cli.verbose {
            0 => log::LevelFilter::Warn,
            1 => log::LevelFilter::Info,
            _ => log::LevelFilter::Debug,
        });
    }
    ctmpc_sim::run::own::Interrupt::install();
    let result = run(cli);
    if ctmpc_sim::run::own::Interrupt::requested() {
        // The closed loops stopped at a step boundary and their files are complete,
        // written as `*.interrupted.*` beside the previous results.
        match &result {
            Ok(()) => eprintln!(
                "ctmpc: interrupted at step {}: the steps run so far are written as *.interrupted.csv / .json and summary.interrupted.json; previous results untouched",
                ctmpc_sim::run::own::Interrupt::stopped_at()
                    .map_or_else(|| "-".to_string(), |k| k.to_string())
            ),
            Err(e) => eprintln!("ctmpc: interrupted: {e}"),
        }
        return ExitCode::from(130);
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
