//! Pass module `p2g` (being written).
