//! Pass module `project` (being written).
