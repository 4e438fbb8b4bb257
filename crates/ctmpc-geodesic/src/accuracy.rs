//! # Accuracy study (documentation only)
//!
//! Measured distance error against the path degree `D` (to be filled with measured
//! numbers; see `tests/accuracy.rs`).
