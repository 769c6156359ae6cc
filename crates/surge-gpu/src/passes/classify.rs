//! Pass module `classify` (being written).
