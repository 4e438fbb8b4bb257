//! # ctmpc
//!
//! Facade over the ctmpc workspace: contraction-constrained model predictive control with
//! disturbance forecasts. Each layer is its own crate; this crate re-exports them so that
//! the top-level `examples/` and `benches/` can use one dependency.
//!
//! | layer | crate | paper |
//! |---|---|---|
//! | plants, Jacobians | [`model`] | eqs. (sys_dist_nom), (dsys_dist_nom) |
//! | metric synthesis | [`metric`] | eqs. (tractable_con), (LMI_dd) |
//! | geodesics, feedback | [`geodesic`] | eqs. (Riemannian distance), (geodesic), (pre ctl int) |
//! | MPC | [`mpc`] | eqs. (EMPCini), (cc_predH), (EMPCu) |
//! | closed loop, CLI | [`sim`] | Section V |

pub use ctmpc_geodesic as geodesic;
pub use ctmpc_metric as metric;
pub use ctmpc_model as model;
pub use ctmpc_mpc as mpc;
pub use ctmpc_sim as sim;

/// Everything the paper's loop needs from one import, `use ctmpc::prelude::*;`: the MPC
/// layer's prelude (plants, metrics, synthesis and proof, controllers, settings) plus the
/// closed-loop runner.
pub mod prelude {
    pub use ctmpc_mpc::prelude::*;
    pub use ctmpc_sim::{simulate, GeodesicDistance, RunSetup, Summary, Tracked, Tracking};
}
