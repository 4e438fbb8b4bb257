//! Settings of the horizon solver.

use serde::{Deserialize, Serialize};

use ctmpc_geodesic::GeodesicSettings;

use crate::{MpcError, QpSettings};

/// Which disturbance sequence the prediction uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForecastUse {
    /// The forecast `(nu_k, nu_hat_{k+1}, ..., nu_hat_{k+N-1})` (the paper's CCMPC).
    #[default]
    Forecast,
    /// The measurement `nu_k` held over the horizon (a baseline: CCMPC without forecasts).
    HoldMeasurement,
}

/// The terminal cost on the metric energy at the end of the horizon,
/// `V_f(x_N) = w_f E(x*_{k+N}, x_N)` (docs/theory.md, "A terminal cost from the
/// contraction rate"), added to the horizon cost of eq. EMPCini.
///
/// Under the contracting feedback the energy shrinks by `(1 - beta)` per step (Theorem
/// pre ctr con), so for a stage cost bounded by `c_x |x - x*|^2 + c_u |u - u*|^2`
/// ([`crate::StageCost::tail_weights`]) the cost-to-go of the feedback from `x_N` is at most
/// `(c_x + c_u kbar^2) / (m_lo beta) E_N` (a geometric series; `m_lo` the metric's lower
/// bound, `kbar` a bound of the differential gain): [`TerminalCost::Auto`] takes that
/// weight, and `V_f` then satisfies the decrease condition
/// `V_f(x_+) - V_f(x) <= -l(x, kappa(x))` of a terminal cost.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminalCost {
    /// No terminal energy term (the paper's controller; default).
    #[default]
    None,
    /// `w_f = (c_x + c_u kbar^2) / (m_lo beta)` from the stage cost's
    /// [`crate::StageCost::tail_weights`], the metric's bounds and rate, and `kbar` the
    /// largest Frobenius norm of the gain `K(x)` over the vertices and the centre of the
    /// state box (exact for a gain affine in `x`, whose norm is convex; an estimate
    /// otherwise). Needs a stage cost with tail weights (a tracking cost).
    Auto,
    /// A given weight `w_f >= 0` on `E(x*_{k+N}, x_N)`.
    Weight(f64),
}

/// Settings of [`crate::CcMpc`]: plain data with defaults, checked by
/// [`MpcSettings::validate`] when the controller is built. Every constant of the horizon
/// solver lives here (the SQP's in [`SqpSettings`], the QP's in [`QpSettings`], the
/// geodesics' in [`GeodesicSettings`]); `Default` is the controller the paper's results
/// were computed with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcSettings {
    /// Prediction horizon `N` (number of predicted inputs). Default 5 (the paper's).
    pub horizon: usize,
    /// Contraction rate `beta` of eq. cc_predH; `None` takes the metric's rate (the
    /// only value for which the contracting feedback is certified feasible).
    pub beta: Option<f64>,
    /// Whether the contraction constraint eq. cc_predH is imposed (false: the plain
    /// economic MPC baseline of eq. EMPCini without `r <= 0`).
    pub contraction: bool,
    /// Whether the linearised state box `x_hat_i in X` (intersected with the metric's
    /// domain) is imposed.
    pub state_constraints: bool,
    /// Which disturbance sequence the predictions use.
    pub forecast_use: ForecastUse,
    /// Stopping tolerance on the KKT residual (max of stationarity, complementarity and
    /// feasibility, infinity norms; the contraction constraints in the scaled form
    /// `E_{i+1} / ((1-beta)^{i+1} E_0) - 1 <= 0`). Default `1e-6`. Scenario files may
    /// call it `tolerance`.
    #[serde(alias = "tolerance")]
    pub kkt_tolerance: f64,
    /// SQP iteration cap. Default 25 (warm steps need about 5).
    pub max_iterations: usize,
    /// Opt-in wall-clock deadline of one step's NLP solve in seconds (`None`: no deadline,
    /// the default), checked before each SQP iteration and before each trial point of its
    /// line search, so a step overruns it by at most one QP solve and one trial point
    /// (rollout and geodesics). A step that hits it ends with [`crate::Status::TimeBudget`]
    /// (the best verified plan, else the fallback).
    ///
    /// Default `None`: the iteration limits alone end a step, so a simulation gives the
    /// same record on an idle laptop, a loaded CI machine and a cluster node. A deadline
    /// makes the result depend on the machine's load; set it for real-time use only.
    pub time_budget: Option<f64>,
    /// Floor on the squared initial distance `E_0 = d(x_k, x*_k)^2`: at or below it the
    /// state is taken to be on the reference, the feasible set of eq. cc_predH collapses
    /// to (a neighbourhood of) the reference itself: no NLP is solved, and the plan is the
    /// contracting feedback at the least-squares feedforward at every stage (equal to the
    /// feedforward at `d_0 = 0`; a feasible point of eq. cc_predH by Theorem pre ctr con,
    /// not the economic optimum). Default `1e-8` (`d_0 <= 1e-4`): between about `1e-10`
    /// and `1e-8` the energies are so small that the SQP's merit function is flat at
    /// round-off level and the NLP stalls before the KKT tolerance, after which the step
    /// fell back to the same contracting feedback anyway (0.3% of the steps of the paper's
    /// example with a floor of `1e-10`); the economic gain available within `d_0 <= 1e-4`
    /// is of that order too.
    pub e0_floor: f64,
    /// Whether the contraction constraints at the applied input sequence are verified by
    /// fresh, cold-started geodesic solves (reported in [`crate::StepReport`]).
    pub verify: bool,
    /// The economic band `rho >= 0` (a Riemannian radius; beyond the paper): the
    /// contraction constraint becomes
    /// `d(x_hat_{i+1}, x*_{i+1}) <= max((1 - beta)^{(i+1)/2} d_0, rho)`, so the controller
    /// may trade tracking for economy inside the band, and the closed loop obeys
    /// `d_k <= max((1 - beta)^{k/2} d_0, rho)` (docs/theory.md, "The economic band").
    /// Default 0: eq. cc_predH exactly.
    pub band: f64,
    /// The terminal cost on the metric energy at `x_N` (default none: the paper's
    /// controller). Needs the contraction constraint (its geodesics give the energy).
    pub terminal: TerminalCost,
    /// The SQP's line search, penalty, stall detection and Hessian shifts.
    pub sqp: SqpSettings,
    /// The interior-point QP solver of the SQP subproblems.
    pub qp: QpSettings,
    /// The geodesic solver of the controller's path oracles, as built by
    /// [`crate::CcMpc::with_geodesics`] and by `ctmpc-sim` (`[controller.geodesic]`). A
    /// controller built by [`crate::CcMpc::new`] with an oracle of its own uses that
    /// oracle's settings instead.
    pub geodesic: GeodesicSettings,
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self {
            horizon: 5,
            beta: None,
            contraction: true,
            state_constraints: true,
            forecast_use: ForecastUse::Forecast,
            kkt_tolerance: 1e-6,
            max_iterations: 25,
            time_budget: None,
            e0_floor: 1e-8,
            verify: true,
            band: 0.0,
            terminal: TerminalCost::None,
            sqp: SqpSettings::default(),
            qp: QpSettings::default(),
            geodesic: GeodesicSettings::default(),
        }
    }
}

/// The SQP's constants (see the algorithm in the crate documentation). `Default` = the
/// values the paper's results were computed with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SqpSettings {
    /// Armijo constant of the backtracking line search on the l1 merit function.
    /// Default `1e-4`.
    pub armijo: f64,
    /// Maximum number of step reductions per line search. Default 20.
    pub max_backtracks: usize,
    /// Factor by which a rejected step is shortened. Default 0.5.
    pub backtrack_factor: f64,
    /// Whether a rejected full step is retried with a second-order correction
    /// (Maratos effect; Nocedal and Wright, Sec. 18.3). Default `true`.
    pub second_order_correction: bool,
    /// The l1 penalty is `rho >= penalty_factor * max multiplier + penalty_floor`.
    /// Default 1.5.
    pub penalty_factor: f64,
    /// See `penalty_factor`. Default `1e-8`.
    pub penalty_floor: f64,
    /// Slack of the Armijo test, relative to `1 + |phi_0|` (round-off of the merit
    /// function). Default `1e-12`.
    pub merit_slack: f64,
    /// A step whose length is below this fraction of the QP step counts as small.
    /// Default 0.01.
    pub stall_step: f64,
    /// This many consecutive small steps end the solve (status `LineSearchFailed`): the
    /// merit function is flat at round-off level or the problem is infeasible. Default 3.
    pub stall_count: usize,
    /// First diagonal shift of a Hessian with no Cholesky factor (nonconvex economic
    /// costs), relative to `1 + max |H_jj|`. Default `1e-8`.
    pub hessian_shift: f64,
    /// Growth of the shift per failed factorisation. Default 10.
    pub hessian_shift_growth: f64,
    /// Number of shifted factorisations tried. Default 30.
    pub max_hessian_shifts: usize,
    /// A side of the state box enters the QP only when the prediction is within this
    /// fraction of the box's width of it (the merit function and the KKT test see every
    /// bound). Default 0.25.
    pub state_screen: f64,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            armijo: 1e-4,
            max_backtracks: 20,
            backtrack_factor: 0.5,
            second_order_correction: true,
            penalty_factor: 1.5,
            penalty_floor: 1e-8,
            merit_slack: 1e-12,
            stall_step: 0.01,
            stall_count: 3,
            hessian_shift: 1e-8,
            hessian_shift_growth: 10.0,
            max_hessian_shifts: 30,
            state_screen: 0.25,
        }
    }
}

fn bad(name: &'static str, value: f64, reason: &'static str) -> Result<(), MpcError> {
    Err(MpcError::InvalidSettings {
        name,
        value,
        reason,
    })
}

impl SqpSettings {
    /// Check the settings.
    ///
    /// # Errors
    /// [`MpcError::InvalidSettings`] naming the first bad field (`sqp.` prefix).
    pub fn validate(&self) -> Result<(), MpcError> {
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return bad("sqp.armijo", self.armijo, "must lie in (0, 0.5)");
        }
        if !(self.backtrack_factor > 0.0 && self.backtrack_factor < 1.0) {
            return bad(
                "sqp.backtrack_factor",
                self.backtrack_factor,
                "must lie in (0, 1)",
            );
        }
        if !(self.penalty_factor >= 1.0 && self.penalty_factor.is_finite()) {
            return bad(
                "sqp.penalty_factor",
                self.penalty_factor,
                "must be finite and at least 1 (an exact penalty needs rho >= max multiplier)",
            );
        }
        for (name, value) in [
            ("sqp.penalty_floor", self.penalty_floor),
            ("sqp.merit_slack", self.merit_slack),
            ("sqp.hessian_shift", self.hessian_shift),
        ] {
            if !(value >= 0.0 && value.is_finite()) {
                return bad(name, value, "must be finite and nonnegative");
            }
        }
        if !(self.stall_step >= 0.0 && self.stall_step < 1.0) {
            return bad("sqp.stall_step", self.stall_step, "must lie in [0, 1)");
        }
        if self.stall_count == 0 {
            return bad("sqp.stall_count", 0.0, "must be at least 1");
        }
        if !(self.hessian_shift_growth > 1.0 && self.hessian_shift_growth.is_finite()) {
            return bad(
                "sqp.hessian_shift_growth",
                self.hessian_shift_growth,
                "must be finite and above 1",
            );
        }
        if !(self.state_screen > 0.0 && self.state_screen.is_finite()) {
            return bad(
                "sqp.state_screen",
                self.state_screen,
                "must be finite and positive (a fraction of the box width)",
            );
        }
        Ok(())
    }
}

impl MpcSettings {
    /// Check the settings, the nested ones included.
    ///
    /// # Errors
    /// [`MpcError::InvalidSettings`] naming the first bad field: horizon 0 or above
    /// 10000, `beta` outside `[1e-6, 1]`, a KKT tolerance outside `(0, 1e-2]`, a
    /// non-positive or non-finite budget or floor, a negative or non-finite band, zero iteration cap, a negative or non-finite
    /// terminal weight or a terminal cost without the contraction constraint; the checks of [`SqpSettings::validate`],
    /// [`QpSettings::validate`] and of the geodesic settings.
    pub fn validate(&self) -> Result<(), MpcError> {
        if self.horizon == 0 {
            return bad("horizon", 0.0, "must be at least 1");
        }
        if self.horizon > MAX_HORIZON {
            return bad(
                "horizon",
                self.horizon as f64,
                "must be at most 10000 (the workspace grows with N^2)",
            );
        }
        if let Some(b) = self.beta {
            if !(MIN_BETA..=1.0).contains(&b) {
                return bad(
                    "beta",
                    b,
                    "must lie in [1e-6, 1] (a smaller rate contracts by e only after 2e6 steps)",
                );
            }
        }
        if !(self.kkt_tolerance > 0.0 && self.kkt_tolerance <= 1e-2) {
            return bad(
                "kkt_tolerance",
                self.kkt_tolerance,
                "must lie in (0, 1e-2]: it bounds the relative violation of the contraction constraint E <= (1 + tol) r the solver accepts (default 1e-6)",
            );
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "must be at least 1");
        }
        if let Some(t) = self.time_budget {
            if t.is_nan() || t <= 0.0 {
                return bad("time_budget", t, "must be positive (or None for no limit)");
            }
        }
        if !(self.e0_floor >= 0.0 && self.e0_floor.is_finite()) {
            return bad("e0_floor", self.e0_floor, "must be finite and nonnegative");
        }
        if !(self.band >= 0.0 && self.band.is_finite()) {
            return bad(
                "band",
                self.band,
                "must be finite and nonnegative (a Riemannian radius; 0 is the paper's constraint)",
            );
        }
        match self.terminal {
            TerminalCost::Weight(w) if !(w >= 0.0 && w.is_finite()) => {
                return bad(
                    "terminal",
                    w,
                    "a terminal energy weight must be finite and nonnegative",
                );
            }
            TerminalCost::Weight(_) | TerminalCost::Auto if !self.contraction => {
                return bad(
                    "terminal",
                    f64::NAN,
                    "the terminal energy cost needs the contraction constraint (its geodesics give the energy at x_N); use terminal = none for the plain economic MPC",
                );
            }
            _ => {}
        }
        self.sqp.validate()?;
        self.qp.validate()?;
        self.geodesic.validate()?;
        Ok(())
    }
}

/// The smallest contraction rate `beta` the settings accept: below it a contraction
/// certificate says nothing a run could observe (a factor `e` after `2 / beta` steps).
pub const MIN_BETA: f64 = 1e-6;

/// The longest horizon [`MpcSettings::validate`] accepts.
pub const MAX_HORIZON: usize = 10_000;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip() {
        let s = MpcSettings::default();
        s.validate().unwrap();
        let json = serde_json::to_string(&s).unwrap();
        let back: MpcSettings = serde_json::from_str(&json).unwrap();
        assert_eq!(s, back);
        // Partial files take defaults; unknown keys are rejected.
        let partial: MpcSettings =
            serde_json::from_str(r#"{"horizon": 10, "forecast_use": "hold_measurement"}"#).unwrap();
        assert_eq!(partial.horizon, 10);
        assert_eq!(partial.forecast_use, ForecastUse::HoldMeasurement);
        assert!(serde_json::from_str::<MpcSettings>(r#"{"horizn": 10}"#).is_err());
    }

    #[test]
    fn bad_values_name_the_field() {
        let cases = [
            (
                MpcSettings {
                    sqp: SqpSettings {
                        armijo: 0.7,
                        ..SqpSettings::default()
                    },
                    ..MpcSettings::default()
                },
                "sqp.armijo",
            ),
            (
                MpcSettings {
                    e0_floor: -1.0,
                    ..MpcSettings::default()
                },
                "e0_floor",
            ),
            (
                MpcSettings {
                    max_iterations: 0,
                    ..MpcSettings::default()
                },
                "max_iterations",
            ),
            (
                MpcSettings {
                    time_budget: Some(0.0),
                    ..MpcSettings::default()
                },
                "time_budget",
            ),
        ];
        for (s, field) in cases {
            match s.validate() {
                Err(MpcError::InvalidSettings { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }
}
