//! Unit tests of the internals (assembly against the dense LMI).
