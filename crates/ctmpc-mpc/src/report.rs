//! What one control step reports.

use serde::{Deserialize, Serialize};

/// The outcome of the horizon problem at one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The SQP converged: KKT residual below the tolerance.
    Solved,
    /// `E_0` at or below the floor: the state is on the reference; the predictions are the
    /// closed-form feasible inputs and the applied input is the contracting feedback at
    /// the feedforward (the feedforward itself at `d_0 = 0`).
    OnReference,
    /// The iteration cap was reached.
    MaxIterations,
    /// The time budget ran out.
    TimeBudget,
    /// The line search could not decrease the merit function, or stalled (three
    /// consecutive steps below 1% of the QP step): an infeasible horizon problem, or a
    /// `d_0` just above the floor where the merit is flat at round-off level.
    LineSearchFailed,
    /// A QP subproblem could not be solved (infeasible linearisation or numerical
    /// failure).
    QpFailed,
    /// A geodesic solve failed at the iterate (e.g. a predicted state left the metric's
    /// domain).
    OracleFailed,
    /// The controller has no horizon problem (the contracting feedback baseline, open
    /// loop).
    NoProblem,
}

impl Status {
    /// The status as a short name for records (`solved`, `on_reference`, ...), the same
    /// as its serde name.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Solved => "solved",
            Status::OnReference => "on_reference",
            Status::MaxIterations => "max_iterations",
            Status::TimeBudget => "time_budget",
            Status::LineSearchFailed => "line_search_failed",
            Status::QpFailed => "qp_failed",
            Status::OracleFailed => "oracle_failed",
            Status::NoProblem => "no_problem",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Which input was applied, and so why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Applied {
    /// `u_hat_0` of the converged NLP (eq. EMPCu).
    Optimal,
    /// On the reference: the contracting feedback at the least-squares feedforward
    /// (exactly the feedforward at `d_0 = 0`).
    ClosedForm,
    /// The contracting feedback with feedforward (Cor. cccontroller), because the NLP
    /// did not converge; the reason is the [`Status`].
    Fallback,
    /// The contracting feedback is the controller itself (baseline).
    Feedback,
    /// The reference's input `u*_k` without feedback (open loop, no controller).
    OpenLoop,
    /// The last good input held, because the measured state was not finite
    /// ([`crate::KeepControl`]; `u*_k` saturated, or the centre of `U`, before any good
    /// input).
    Held,
}

impl Applied {
    /// A short name for records (`optimal`, `closed_form`, `fallback`, `feedback`,
    /// `open_loop`, `held`), the same as its serde name.
    pub fn as_str(self) -> &'static str {
        match self {
            Applied::Optimal => "optimal",
            Applied::ClosedForm => "closed_form",
            Applied::Fallback => "fallback",
            Applied::Feedback => "feedback",
            Applied::OpenLoop => "open_loop",
            Applied::Held => "held",
        }
    }
}

/// The report of one control step. Plain data (no allocation); the per-stage verified
/// constraint values are available from the controller
/// ([`crate::CcMpc::verified_constraints`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// The step index `k` the caller passed.
    pub k: usize,
    /// The outcome of the horizon problem.
    pub status: Status,
    /// Which input was applied.
    pub applied: Applied,
    /// SQP iterations.
    pub iterations: usize,
    /// Total interior-point iterations over all QP subproblems.
    pub qp_iterations: usize,
    /// Final KKT residual (NaN when no NLP was solved).
    pub kkt_residual: f64,
    /// Horizon cost at the final iterate.
    pub cost: f64,
    /// The initial Riemannian distance `d_0 = d(x_k, x*_k)`.
    pub d0: f64,
    /// `max_i [ d(x_hat_{i+1}, x*_{i+1}) - (1-beta)^{(i+1)/2} d_0 ]` over the horizon
    /// (eq. cc_predH in distance form) at the input sequence whose first element was
    /// applied, from fresh cold-started geodesic solves; `<= 0` means every contraction
    /// constraint holds. NaN when verification is off.
    pub max_contraction_residual: f64,
    /// Whether the initial guess was the shifted previous solution (else the
    /// contracting-feedback rollout).
    pub warm_started: bool,
    /// Wall-clock time of the step in seconds, every geodesic solve included.
    pub solve_time: f64,
    /// What departed from the theory's assumptions at this step and how it was handled
    /// (empty on the normal path; set by [`crate::KeepControl`] and by the closed loop).
    #[serde(default)]
    pub faults: Faults,
}

impl StepReport {
    /// A report of step `k` with `status` and `applied` and nothing measured yet: no
    /// iterations, NaN residuals, cost and `d_0`, no warm start, zero time.
    pub fn new(k: usize, status: Status, applied: Applied) -> Self {
        Self {
            k,
            status,
            applied,
            iterations: 0,
            qp_iterations: 0,
            kkt_residual: f64::NAN,
            cost: f64::NAN,
            d0: f64::NAN,
            max_contraction_residual: f64::NAN,
            warm_started: false,
            solve_time: 0.0,
            faults: Faults::NONE,
        }
    }
}

/// One way a step can depart from the assumptions of the paper's guarantees, with what
/// the keep-control policy does about it (docs/design.md, "Keeping control").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fault {
    /// The measured state was NaN or infinite: the last good input was held
    /// ([`Applied::Held`]).
    Measurement,
    /// A forecast value (the measured `nu_k` included) lay outside the exogenous box `V`
    /// or was missing: it was clamped into `V` (a missing forecast is the measurement
    /// held). The guarantees still hold for the forecast the controller used: only the
    /// measured `nu_k` enters them, and a clamped `nu_k` is also a
    /// [`Fault::Disturbance`].
    Forecast,
    /// The measured state lay outside the metric's domain: the contracting feedback was
    /// applied at the state's projection onto the domain, saturated to `U`.
    Domain,
    /// The controller returned an error (a failed geodesic or QP at the measured state):
    /// the contracting feedback was applied instead, or the last good input held when
    /// that failed too.
    Controller,
    /// The actual disturbance `nu_k` lay outside `V`, where the metric is not proven.
    Disturbance,
    /// The controller was given a noisy measurement of the state (an injected fault).
    Noise,
    /// The simulated plant's parameters differ from the controller's model (an injected
    /// fault).
    Mismatch,
}

impl Fault {
    /// Every fault, in the order of reports.
    pub const ALL: [Fault; 7] = [
        Fault::Measurement,
        Fault::Forecast,
        Fault::Domain,
        Fault::Controller,
        Fault::Disturbance,
        Fault::Noise,
        Fault::Mismatch,
    ];

    /// A short name for records (`measurement`, `forecast`, `domain`, `controller`,
    /// `disturbance`, `noise`, `mismatch`), the same as its serde name.
    pub fn as_str(self) -> &'static str {
        match self {
            Fault::Measurement => "measurement",
            Fault::Forecast => "forecast",
            Fault::Domain => "domain",
            Fault::Controller => "controller",
            Fault::Disturbance => "disturbance",
            Fault::Noise => "noise",
            Fault::Mismatch => "mismatch",
        }
    }

    /// Whether the paper's bounds (Cor. cccontroller, eq. shrinking_Rdist) may fail at
    /// the step after it: every fault except [`Fault::Forecast`] (the bounds need only
    /// the exact measurement of `nu_k`, which a clamped `nu_k` breaks as
    /// [`Fault::Disturbance`]).
    pub fn breaks_theory(self) -> bool {
        self != Fault::Forecast
    }

    fn bit(self) -> u8 {
        1 << (self as u8)
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A set of [`Fault`]s (plain data, `Copy`); serialised as the list of their names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Faults(u8);

impl Faults {
    /// The empty set.
    pub const NONE: Faults = Faults(0);

    /// Add `fault`.
    pub fn insert(&mut self, fault: Fault) {
        self.0 |= fault.bit();
    }

    /// The set with `fault` added.
    #[must_use]
    pub fn with(mut self, fault: Fault) -> Self {
        self.insert(fault);
        self
    }

    /// Whether `fault` is in the set.
    pub fn contains(self, fault: Fault) -> bool {
        self.0 & fault.bit() != 0
    }

    /// Whether the set is empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The union of two sets.
    #[must_use]
    pub fn union(self, other: Faults) -> Self {
        Faults(self.0 | other.0)
    }

    /// Whether a fault of the set breaks the theory's assumptions
    /// ([`Fault::breaks_theory`]).
    pub fn breaks_theory(self) -> bool {
        self.iter().any(Fault::breaks_theory)
    }

    /// The faults in the set, in the order of [`Fault::ALL`].
    pub fn iter(self) -> impl Iterator<Item = Fault> {
        Fault::ALL.into_iter().filter(move |f| self.contains(*f))
    }
}

impl FromIterator<Fault> for Faults {
    fn from_iter<I: IntoIterator<Item = Fault>>(iter: I) -> Self {
        let mut s = Faults::NONE;
        iter.into_iter().for_each(|f| s.insert(f));
        s
    }
}

impl std::fmt::Display for Faults {
    /// The names joined by `+` (`domain+disturbance`), `-` for none.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_empty() {
            return f.write_str("-");
        }
        for (i, fault) in self.iter().enumerate() {
            if i > 0 {
                f.write_str("+")?;
            }
            f.write_str(fault.as_str())?;
        }
        Ok(())
    }
}

impl Serialize for Faults {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

impl<'de> Deserialize<'de> for Faults {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Vec::<Fault>::deserialize(d)?.into_iter().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_sets_hold_what_was_inserted() {
        let s: Faults = [Fault::Domain, Fault::Disturbance].into_iter().collect();
        assert!(s.contains(Fault::Domain) && s.contains(Fault::Disturbance));
        assert!(!s.contains(Fault::Forecast) && !s.is_empty());
        assert_eq!(s.to_string(), "domain+disturbance");
        assert_eq!(Faults::NONE.to_string(), "-");
        assert!(s.breaks_theory());
        assert!(!Faults::NONE.with(Fault::Forecast).breaks_theory());
        for f in Fault::ALL {
            let one = Faults::NONE.with(f);
            assert_eq!(one.iter().collect::<Vec<_>>(), vec![f]);
        }
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(json, r#"["domain","disturbance"]"#);
        assert_eq!(serde_json::from_str::<Faults>(&json).unwrap(), s);
    }
}
