//! Surge core: what both backends stand on. The scene model and its validation, solver
//! parameters and grid geometry, and every rule the two backends must apply identically: the start
//! of a run ([`start`]), seeding ([`seed`]), the emission plan ([`emit`]), the CFL substep plan and
//! the runaway bound ([`timestep`]), the obstacles' geometry and constants ([`obstacle`]), the
//! checkpointable state, and the surface reconstruction's types ([`surface`]).
//!
//! This crate has no GPU code and no thread pool (seeding alone runs on scoped threads), so the
//! CPU backend, the GPU backend, the file tools and the tests build on it anywhere.
//! Units are SI throughout (metres, seconds, kilograms) and y is up.

pub mod emit;
pub mod emitter;
pub mod gpu;
pub mod gpu_obstacle;
pub mod gpu_surface;
pub mod grid;
pub mod memory;
pub mod mesh_sdf;
pub mod obj;
pub mod obstacle;
mod obstacle_file;
pub mod reference;
pub mod scene;
pub mod scene_file;
pub mod seed;
pub mod start;
pub mod state;
pub mod stats;
pub mod surface;
pub mod timestep;

pub use emitter::{Emitter, Region, Sink};
pub use grid::{CellType, Grid};
pub use obstacle::{Axis, Keyframe, MeshShape, Obstacle, ObstacleSet, ObstacleShape};
pub use scene::{
    AUTO_MGPCG_UNKNOWNS, DEFAULT_VOLUME_CORRECTION, Domain, FluidBox, FreeSurface, Kernel, Physics,
    PressureSolver, Problem, Scene, SolverSettings, TimeSettings, Transfer, WallSlip,
};
pub use scene_file::{SceneError, SceneFileError, load_scene, parse_scene};
pub use state::{SimState, scene_hash};
pub use stats::FrameStats;
