//! ctmpc-lapack (under construction).
