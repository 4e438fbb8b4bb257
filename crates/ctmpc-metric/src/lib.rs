//! ctmpc-metric (under construction).
