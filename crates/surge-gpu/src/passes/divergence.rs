//! Pass module `divergence` (being written).
