//! ctmpc-mpc (under construction).
