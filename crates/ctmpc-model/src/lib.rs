//! ctmpc-model (under construction).
