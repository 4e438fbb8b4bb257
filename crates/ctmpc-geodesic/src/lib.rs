//! ctmpc-geodesic (under construction).
