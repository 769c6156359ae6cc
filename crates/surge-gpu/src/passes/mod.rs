//! One small struct per pass, holding only its pipelines (STYLE.md 5). Each records into the
//! caller's encoder; bind groups are built once by the caller and reused.

pub mod gravity;
