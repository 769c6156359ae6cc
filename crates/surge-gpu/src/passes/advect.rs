//! Pass module `advect` (being written).
