//! Pass module `boundary` (being written).
