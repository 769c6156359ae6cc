//! Pass module `bin` (being written).
