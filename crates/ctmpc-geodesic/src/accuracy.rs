//! # Accuracy study (documentation only)
//!
//! Distance error against the path degree `D` (with `K = D + 1` Legendre-Gauss-Lobatto
//! nodes, default tolerance), cold starts. Reproduce with
//! `cargo test --release -p ctmpc-geodesic --test accuracy_study -- --ignored --nocapture`.
//!
//! Columns (all pairs are written `x* -> x`):
//! - **hyperbolic**: `W = x_2^2 I` on `[-2, 2] x [0.2, 5]`, `(-1, 0.5) -> (1.5, 3)`
//!   (distance 2.17), error against `arcosh(1 + |a - b|^2 / (2 a_2 b_2))`;
//! - **separable**: `W = diag(1 + x_1^2, 1 + x_2^2)`, `(-1.8, 1.5) -> (1.9, -1.7)`, error
//!   against `|asinh(b) - asinh(a)|`;
//! - **1-D exp**: `W = e^x` on `[-2, 2]`, `-2 -> 2`, error against
//!   `2 |e^{-a/2} - e^{-b/2}|` (`M` varies by `e^4` along the path);
//! - **LV near**: the synthesised Lotka-Volterra metric (`tests/data/lv_metric.json`),
//!   `(0.9, 1.0) -> (1.1, 1.05)`, relative error against `D = 48` (`d = 0.136518558288`);
//! - **LV far**: the far pair `(0.5, 0.5) -> (1.8, 1.8)`, relative error against
//!   `D = 48` (`d = 0.674682`), with Newton iterations and the number of node components
//!   on the box boundary.
//!
//! | D | hyperbolic | separable | 1-D exp | LV near | LV far (iterations, active) |
//! |---|---|---|---|---|---|
//! | 4 | +1.2e-3 | -1.7e-3 | +5.3e-3 | +6.7e-7 | -3.6e-2 (22 it, 1) |
//! | 5 | +1.6e-4 | -7.5e-4 | +1.2e-3 | +1.7e-9 | -1.1e-1 (11 it, 2) |
//! | 6 | +1.4e-5 | -2.4e-6 | +2.7e-4 | -1.4e-10 | -9.4e-2 (21 it, 2) |
//! | 7 | +1.2e-6 | -8.6e-6 | +6.1e-5 | +1.8e-11 | -8.9e-2 (13 it, 3) |
//! | 8 | +1.6e-7 | -9.7e-8 | +1.4e-5 | +1.3e-13 | -5.6e-2 (17 it, 2) |
//! | 9 | +1.5e-8 | -1.3e-7 | +3.0e-6 | -9.8e-15 | -4.5e-2 (19 it, 4) |
//! | **10** | **+1.2e-9** | **-1.7e-9** | **+6.4e-7** | **0** | **-1.2e-2 (18 it, 3)** |
//! | 12 | +1.2e-11 | -3.3e-11 | +3.0e-8 | +1.2e-15 | -3.7e-3 (37 it, 4) |
//! | 14 | +8.3e-14 | -6.5e-13 | +1.4e-9 | +2.0e-16 | -5.6e-3 (19 it, 4) |
//! | 16 | +4.4e-16 | -1.4e-14 | +6.5e-11 | -3.0e-15 | -4.1e-3 (31 it, 5) |
//! | 20 | 0 | -8.9e-16 | +1.4e-13 | +3.9e-15 | +1.1e-3 (30 it, 5) |
//! | 24 | 0 | 0 | -8.9e-16 | +2.8e-15 | -1.2e-3 (30 it, 5) |
//! | 32 | +8.9e-16 | -4.4e-16 | +1.8e-15 | +4.1e-15 | -3.8e-4 (23 it, 5) |
//!
//! More Lotka-Volterra pairs (relative error against `D = 48`; `active` = node components
//! on the box boundary at `D = 48`):
//!
//! | pair `x* -> x` | d | active | D = 6 | D = 8 | D = 10 | D = 12 |
//! |---|---|---|---|---|---|---|
//! | (0.7, 1.3) -> (1.2, 0.9) | 0.0520 | 0 | +2.4e-12 | -5.3e-16 | 0 | -4.0e-16 |
//! | (0.5, 1.0) -> (1.0, 0.5) | 0.1531 | 0 | +4.8e-7 | -4.4e-10 | +1.2e-11 | +5.2e-14 |
//! | (0.99, 0.99) -> (1.8, 0.3) | 0.2083 | 1 | +2.8e-5 | -5.6e-6 | -4.8e-6 | -1.7e-6 |
//! | (1.0, 1.0) -> (1.5, 1.4) | 0.2506 | 0 | +1.9e-3 | +1.9e-4 | +1.3e-5 | +5.5e-7 |
//! | (1.0, 1.0) -> (1.9, 1.9) | 0.3049 | 10 | +4.1e-3 | +4.9e-4 | +1.8e-4 | +5.7e-5 |
//! | (1.0, 1.0) -> (0.4, 0.4) | 0.4395 | 7 | +2.3e-3 | -2.2e-3 | -5.4e-4 | -1.7e-4 |
//!
//! (Measured on the metric fixture as regenerated in session 1; the numbers do not move
//! with the solver's internal changes since then beyond round-off, checked against the
//! session-1 solver.)
//!
//! **Reading.** Geodesics in the interior converge spectrally, at a rate set by how
//! sharply the path bends (one digit per degree for the closed forms; `D = 12` is below
//! `1e-8` for them, `D = 16` at round-off except the 1-D exp case). Under the synthesised
//! LV metric, short pairs are exact to round-off from `D = 8`, while some interior pairs
//! of length about 0.25 bend hard (`(1, 1) -> (1.5, 1.4)`: `1e-5` at `D = 10`).
//! A geodesic that runs along the box boundary (the LV far pair) has a kink in its
//! curvature where it meets the boundary, so a polynomial path converges only
//! algebraically and not monotonically: `6e-2` at `D = 8`, `1e-2` at `D = 10`, `4e-3` at
//! `D = 12`, `4e-4` at `D = 32`. (The issue quotes about `1e-2` at `D = 6` for this pair;
//! we measure `9e-2`
//! against the `D = 48` reference, which is itself only good to about `1e-4`.)
//!
//! **Default `D = 10`.** Short pairs (the tracking regime of the MPC and of the
//! contracting feedback) are then exact to round-off, the closed forms to `2e-9`, bending
//! interior LV pairs to about `1e-5`, and far boundary-constrained pairs to `1e-4` to
//! `1e-2`.
//! Cost (`benches/geodesic.rs`, medians on this shared 2-core machine, session 2, after
//! the block Newton systems; the machine's load from other tenants moves them by up to
//! 1.5x): `geodesic/lv/warm/d10` 3.6 us (4.0-4.4 us under load), `geodesic/lv/cold/d10`
//! 5.5 us for tracking pairs, 38 us for random far pairs. `D = 8` costs 2.6 us warm at
//! `2e-4` error on bending interior pairs and `6e-2` on the far pair; `D = 12` buys one to
//! two digits for about 35 % more time (4.8 us warm). Use
//! [`crate::GeodesicSettings::with_degree`] to change it.
//!
//! **Rejected discretisations (measured with earlier versions of this crate).**
//! Chebyshev-Gauss-Lobatto nodes with Clenshaw-Curtis weights on the same nodes
//! (`K = D + 1`): hyperbolic error `-9.2e-8, -1.1e-7, -1.7e-8, -4.4e-9` at
//! `D = 8, 12, 16, 20` (algebraic, from the nearly free zig-zag mode `T_D`); the LV far
//! pair drifted from `0.58` to `0.676` between `D = 4` and `32`. Over-integration
//! (`K = 2D + 1` Clenshaw-Curtis nodes) is spectral in the interior (hyperbolic
//! `1.2e-7, 8.8e-12, 5.3e-15` at `D = 8, 12, 16`) but evaluates `M` between the
//! interpolation nodes, where boundary-constrained paths left the box by up to `0.2`.
