//! Surge facade.
