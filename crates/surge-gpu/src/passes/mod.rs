//! One small struct per pass, holding only its pipelines, apart from the buffer
//! sets that hold the state. Each records into the
//! caller's encoder; bind groups are built once by the caller and reused.

pub mod advect;
pub mod bin;
pub mod boundary;
pub mod classify;
pub mod divergence;
pub mod emit;
pub mod extrapolate;
pub mod g2p;
pub mod ghost;
pub mod gravity;
pub(crate) mod krylov;
pub mod max_speed;
pub mod p2g;
pub mod pressure;
pub mod project;
pub mod reorder;
pub mod solid;
pub mod tension;
pub mod viscosity;
pub mod volume;
