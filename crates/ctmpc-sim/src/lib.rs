//! ctmpc-sim (under construction).
