//! Pass module `pressure` (being written).
