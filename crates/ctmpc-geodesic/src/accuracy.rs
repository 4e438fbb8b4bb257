//! # Accuracy study (documentation only)
//!
//! Distance error against the path degree `D` (with `K = D + 1` Legendre-Gauss-Lobatto
//! nodes, default tolerance), cold starts. Reproduce with
//! `cargo test --release -p ctmpc-geodesic --test accuracy_study accuracy_study -- --ignored --nocapture`.
//!
//! Columns (all pairs are written `x* -> x`):
//! - **hyperbolic**: `W = x_2^2 I` on `[-2, 2] x [0.2, 5]`, `(-1, 0.5) -> (1.5, 3)`
//!   (distance 2.17), error against `arcosh(1 + |a - b|^2 / (2 a_2 b_2))`;
//! - **separable**: `W = diag(1 + x_1^2, 1 + x_2^2)`, `(-1.8, 1.5) -> (1.9, -1.7)`, error
//!   against `|asinh(b) - asinh(a)|`;
//! - **1-D exp**: `W = e^x` on `[-2, 2]`, `-2 -> 2`, error against
//!   `2 |e^{-a/2} - e^{-b/2}|` (`M` varies by `e^4` along the path);
//! - **LV near**: the synthesised Lotka-Volterra metric (`tests/data/lv_metric.json`),
//!   `(0.9, 1.0) -> (1.1, 1.05)`, relative error against `D = 48` (`d = 0.124997150412`);
//! - **LV far**: the far pair `(0.5, 0.5) -> (1.8, 1.8)`, relative error against
//!   `D = 48` (`d = 0.676514`), with Newton iterations and the number of node components
//!   on the box boundary.
//!
//! | D | hyperbolic | separable | 1-D exp | LV near | LV far (iterations, active) |
//! |---|---|---|---|---|---|
//! | 4 | +1.2e-3 | -1.7e-3 | +5.3e-3 | +4.0e-8 | -3.6e-2 (16 it, 1) |
//! | 5 | +1.6e-4 | -7.5e-4 | +1.2e-3 | -5.2e-10 | -1.1e-1 (11 it, 2) |
//! | 6 | +1.4e-5 | -2.4e-6 | +2.7e-4 | +8.2e-12 | -9.0e-2 (17 it, 2) |
//! | 7 | +1.2e-6 | -8.6e-6 | +6.1e-5 | +3.3e-13 | -8.4e-2 (16 it, 3) |
//! | 8 | +1.6e-7 | -9.7e-8 | +1.4e-5 | -7.5e-15 | -5.4e-2 (24 it, 3) |
//! | 9 | +1.5e-8 | -1.3e-7 | +3.0e-6 | -8.3e-15 | -4.0e-2 (26 it, 4) |
//! | **10** | **+1.2e-9** | **-1.7e-9** | **+6.4e-7** | **-2.6e-15** | **+2.7e-3 (27 it, 4)** |
//! | 12 | +1.2e-11 | -3.3e-11 | +3.0e-8 | -8.0e-15 | -3.6e-3 (26 it, 4) |
//! | 14 | +8.3e-14 | -6.5e-13 | +1.4e-9 | -9.9e-15 | -5.6e-3 (36 it, 4) |
//! | 16 | +1.3e-15 | -1.3e-14 | +6.5e-11 | -1.2e-14 | -4.1e-3 (31 it, 5) |
//! | 20 | 0 | -4.4e-16 | +1.4e-13 | -8.4e-15 | +8.9e-4 (34 it, 5) |
//! | 24 | 0 | -1.3e-15 | +3.6e-15 | -1.1e-14 | -1.1e-3 (28 it, 5) |
//! | 32 | +1.3e-15 | -4.4e-16 | +4.4e-15 | -8.4e-15 | -3.2e-4 (32 it, 6) |
//!
//! More Lotka-Volterra pairs (relative error against `D = 48`; `active` = node components
//! on the box boundary at `D = 48`):
//!
//! | pair `x* -> x` | d | active | D = 6 | D = 8 | D = 10 | D = 12 |
//! |---|---|---|---|---|---|---|
//! | (0.7, 1.3) -> (1.2, 0.9) | 0.0524 | 0 | +1.4e-12 | -1.7e-15 | -7.9e-16 | -1.1e-15 |
//! | (0.5, 1.0) -> (1.0, 0.5) | 0.1487 | 0 | +5.9e-8 | +1.2e-9 | +9.7e-12 | +3.7e-15 |
//! | (0.99, 0.99) -> (1.8, 0.3) | 0.2071 | 0 | +2.1e-5 | +2.4e-7 | +3.3e-9 | +4.0e-10 |
//! | (1.0, 1.0) -> (1.5, 1.4) | 0.2519 | 0 | +1.9e-3 | +1.9e-4 | +1.3e-5 | +6.6e-7 |
//! | (1.0, 1.0) -> (1.9, 1.9) | 0.3062 | 10 | +4.3e-3 | +5.4e-4 | +1.8e-4 | +6.6e-5 |
//! | (1.0, 1.0) -> (0.4, 0.4) | 0.4398 | 7 | +3.4e-3 | -2.1e-3 | -6.4e-4 | -1.8e-4 |
//!
//! **Reading.** Geodesics in the interior converge spectrally, at a rate set by how
//! sharply the path bends (one digit per degree for the closed forms; `D = 12` is below
//! `1e-8` for them, `D = 16` at round-off except the 1-D exp case). Under the synthesised
//! LV metric, short pairs are exact to round-off from `D = 8`, while some interior pairs
//! of length about 0.25 bend hard (`(1, 1) -> (1.5, 1.4)`: `1e-5` at `D = 10`).
//! A geodesic that runs along the box boundary (the LV far pair) has a kink in its
//! curvature where it meets the boundary, so a polynomial path converges only
//! algebraically and not monotonically: `5e-2` at `D = 8`, `3e-3` at `D = 10`, `3e-4` at
//! `D = 32`. (The issue quotes about `1e-2` at `D = 6` for this pair; we measure `9e-2`
//! against the `D = 48` reference, which is itself only good to about `1e-4`.)
//!
//! **Default `D = 10`.** Short pairs (the tracking regime of the MPC and of the
//! contracting feedback) are then exact to round-off, the closed forms to `2e-9`, bending
//! interior LV pairs to about `1e-5`, and far boundary-constrained pairs to a few `1e-3`.
//! Cost (`benches/geodesic.rs`, medians on this shared 2-core machine, which varied by up
//! to 2x with the other engineers' load): `geodesic/lv/warm/d10` 5.4-7.4 us,
//! `geodesic/lv/cold/d10` 7.5-9.1 us for tracking pairs, 52-75 us for random far pairs.
//! `D = 8` costs about 4 us warm (within the 5 us target) at `2e-4` error on bending
//! interior pairs and `5e-2` on the far pair; `D = 12` buys one to two digits for about
//! 40 % more time. Use [`crate::GeodesicSettings::with_degree`] to change it.
//!
//! **Rejected discretisations (measured with earlier versions of this crate).**
//! Chebyshev-Gauss-Lobatto nodes with Clenshaw-Curtis weights on the same nodes
//! (`K = D + 1`): hyperbolic error `-9.2e-8, -1.1e-7, -1.7e-8, -4.4e-9` at
//! `D = 8, 12, 16, 20` (algebraic, from the nearly free zig-zag mode `T_D`); the LV far
//! pair drifted from `0.58` to `0.676` between `D = 4` and `32`. Over-integration
//! (`K = 2D + 1` Clenshaw-Curtis nodes) is spectral in the interior (hyperbolic
//! `1.2e-7, 8.8e-12, 5.3e-15` at `D = 8, 12, 16`) but evaluates `M` between the
//! interpolation nodes, where boundary-constrained paths left the box by up to `0.2`.
