//! Progress bars and spinners on standard error.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A progress bar of `len` ticks on standard error; indicatif hides it when standard
/// error is not a terminal, and `hidden` hides it always.
pub fn progress_bar(len: u64, message: &str, hidden: bool) -> ProgressBar {
    let target = if hidden {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    };
    let bar = ProgressBar::with_draw_target(Some(len), target);
    if let Ok(style) = ProgressStyle::with_template(
        "{msg:>24} [{bar:40}] {pos}/{len} steps ({elapsed}, eta {eta})",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(message.to_string());
    bar
}

pub(crate) fn spinner(msg: &str, quiet: bool) -> indicatif::ProgressBar {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new_spinner()
    };
    bar.set_message(msg.to_string());
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// The progress of a metric synthesis on standard error: a spinner with the elapsed time
/// whose message follows the SDP rounds, the proof's cells and the search's attempts, and
/// one printed line per search attempt. When standard error is not a terminal (the
/// spinner is hidden), the rounds, the proofs and the attempts are printed as lines, the
/// proof's cells at most every 10 s, so that a long synthesis is never silent; `quiet`
/// prints nothing.
pub(crate) struct SynthesisProgress {
    bar: ProgressBar,
    /// Print lines (standard error is not a terminal and not quiet).
    lines: bool,
    /// Print attempts above the spinner (it is drawn).
    drawn: bool,
    start: std::time::Instant,
    last_line: std::sync::Mutex<std::time::Instant>,
}

impl SynthesisProgress {
    /// A spinner saying `msg`, hidden with `quiet`.
    pub(crate) fn new(msg: &str, quiet: bool) -> Self {
        let bar = spinner(msg, quiet);
        if let Ok(style) = ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}") {
            bar.set_style(style);
        }
        let drawn = !bar.is_hidden();
        let now = std::time::Instant::now();
        Self {
            bar,
            lines: !quiet && !drawn,
            drawn,
            start: now,
            last_line: std::sync::Mutex::new(now),
        }
    }

    /// Remove the spinner.
    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }

    fn line(&self, text: &str, throttle: bool) {
        if self.lines {
            let now = std::time::Instant::now();
            if let Ok(mut last) = self.last_line.lock() {
                if throttle && now.duration_since(*last).as_secs_f64() < 10.0 {
                    return;
                }
                *last = now;
            }
            eprintln!(
                "[{:7.1} s] {text}",
                now.duration_since(self.start).as_secs_f64()
            );
        }
    }
}

impl ctmpc_metric::Progress for SynthesisProgress {
    fn event(&self, event: &ctmpc_metric::ProgressEvent) {
        use ctmpc_metric::ProgressEvent as E;
        match event {
            E::Round {
                round,
                samples,
                status,
                verified_margin,
                cuts,
                elapsed_s,
            } => {
                let text = format!(
                    "SDP round {round}: {samples} samples, {status:?}, verified margin {verified_margin:.3e}, {cuts} cuts ({elapsed_s:.1} s into this synthesis)"
                );
                self.bar.set_message(text.clone());
                self.line(&text, false);
            }
            E::ProofCells {
                what,
                cells,
                proven_share,
            } => {
                let text = format!(
                    "proving {what}: {cells} cells, {:.1}% of the box proven",
                    100.0 * proven_share
                );
                self.bar.set_message(text.clone());
                self.line(&text, true);
            }
            E::ProofDone {
                proven,
                cells,
                time_s,
            } => {
                let text = format!(
                    "proof {} after {cells} cells, {time_s:.1} s",
                    if *proven { "complete" } else { "failed" }
                );
                self.bar.set_message(text.clone());
                self.line(&text, false);
            }
            E::AttemptStarted {
                index,
                beta,
                w_degree,
                ..
            } => {
                self.bar.set_message(format!(
                    "attempt {index}: beta = {beta:.4e}, W of degree {w_degree}"
                ));
            }
            E::Attempt(a) => {
                let text = format!("metric search: {a}");
                if self.drawn {
                    self.bar.println(format!(
                        "[{:7.1} s] {text}",
                        self.start.elapsed().as_secs_f64()
                    ));
                }
                self.line(&text, false);
            }
            _ => {}
        }
    }
}
