//! Pass module `extrapolate` (being written).
