//! # ctmpc-model: plants, Jacobians, references, disturbances and forecasts
//!
//! The bottom layer of ctmpc. It holds the process model of the paper (McCloy, Wei, Bao,
//! *A contraction-constrained MPC for nonlinear processes using disturbance forecasts*):
//!
//! - eq. (pre cer sys) / (sys_dist_nom): the plant
//!   `x_{k+1} = f(x_k) + B_u(x_k) u_k + B_nu(x_k) nu_k`, as the [`Plant`] trait with state box
//!   `X`, input box `U` and exogenous range `V` ([`BoxSet`]);
//! - eq. (dsys_dist_nom): its differential dynamics
//!   `delta x_{k+1} = A delta x_k + B_u delta u_k + B_nu delta nu_k`, as [`Jacobians`] from
//!   forward-mode automatic differentiation ([`Plant::jacobians`], [`state_jacobian`]);
//! - Section V: the discrete Lotka-Volterra model [`LotkaVolterra`], plus a textbook
//!   non-isothermal CSTR [`Cstr`] and the quadruple-tank process [`QuadrupleTank`]
//!   (4 states, 2 inputs);
//! - plants written as equations ([`equations`]): text in the language of issue 22
//!   (`+ - * / ^`, `exp ln sqrt sin cos tanh`, `pi`), checked (names, box, domain,
//!   control-affine form), parsed once into a tape evaluated over every scalar below, and
//!   converted to a [`Plant`] of fixed shape ([`EquationPlant`]);
//! - feasible references `x*_{k+1} = f(x*_k) + B_u u*_k + B_nu nu*_k` ([`Trajectory`]);
//! - exogenous inputs with seeded noise, e.g. `nu_k = 0.1 sin(0.1 k) + 0.1 w_k`
//!   ([`Disturbance`], [`Signal`]), and `H`-step forecasts whose element 0 is the current
//!   measurement (Section III.A, [`Forecast`], [`ForecastModel`]);
//! - rigorous outward-rounded interval arithmetic [`Interval`], a [`Real`] scalar for
//!   guaranteed enclosures of `f`, `B_u`, `B_nu` and (over dual numbers) their derivatives
//!   on boxes.
//!
//! A plant is written once, generic over the scalar ([`Real`]); evaluation uses `f64`,
//! differentiation uses dual numbers. Sizes are const generics (`N` states, `M` inputs,
//! `P` exogenous inputs), so nothing here allocates in a control loop.
//!
//! # Example
//! ```
//! use ctmpc_model::{LotkaVolterra, Plant, Trajectory};
//! use nalgebra::{vector, SVector};
//! let lv = LotkaVolterra::default();
//! let reference = Trajectory::generate(
//!     &lv, &vector![0.99, 0.99], 300, |_| SVector::zeros(), |_| SVector::zeros(), true,
//! ).unwrap();
//! assert_eq!(reference.states.len(), 301);
//! ```
#![deny(missing_docs)]

mod bounds;
mod cstr;
mod disturbance;
pub mod equations;
mod error;
mod forecast;
mod interval;
mod lotka_volterra;
mod plant;
mod quadruple_tank;
mod reference;

pub use bounds::{check_finite, vector_from_slice, BoxSet};
pub use cstr::{Cstr, CstrDisturbance};
pub use disturbance::{Channel, Disturbance, Realisation, RealisationStream, Signal};
pub use equations::{EquationError, EquationModel, EquationPlant, EquationSpec, TimeKind};
pub use error::ModelError;
pub use forecast::{Forecast, ForecastModel};
pub use interval::Interval;
pub use lotka_volterra::LotkaVolterra;
pub use plant::{state_jacobian, Jacobians, Plant, Real};
pub use quadruple_tank::QuadrupleTank;
pub use reference::{Trajectory, TrajectoryGen, TrajectoryStep};

pub use nalgebra;
pub use num_dual;
