//! Per-frame statistics, the rows of `stats.jsonl` (docs/ARCHITECTURE.md, "Command line, scene and
//! output"), produced by every backend.

/// What one frame cost and how the solver did in it.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct FrameStats {
    /// Frame number; frame 0 is the initial state.
    pub frame: u32,
    /// Simulated time at the end of the frame, seconds (exactly `frame / fps`).
    pub time: f64,
    /// Substeps taken to reach this frame from the previous one.
    pub substeps: u32,
    /// Particles alive at the end of the frame.
    pub particles: u64,
    /// Particles the emitters added during the frame.
    pub particles_emitted: u64,
    /// Particles the sinks removed during the frame.
    pub particles_removed: u64,
    /// Largest particle speed at the end of the frame, m/s.
    pub max_speed: f64,
    /// Largest |∇·u| over fluid cells after projection, over the frame's substeps, 1/s.
    pub max_divergence: f64,
    /// Pressure iterations summed over the frame's substeps.
    pub pressure_iterations: u64,
    /// Largest final relative pressure residual over the frame's substeps.
    pub pressure_residual: f64,
    /// Substeps of the frame whose pressure solve ended without meeting its stopping rule: at the
    /// iteration cap (`solver.max_iterations`; on the GPU also the fewer iterations recorded for
    /// the frame), on a breakdown, or (GPU) stalled. 0 when every solve converged; equal to
    /// [`Self::substeps`] when none did.
    pub pressure_unconverged: u32,
    /// Most particles found inside an obstacle or outside the domain at the end of a substep of
    /// the frame (must be 0; counted by backends that support obstacles).
    pub particles_in_solid: u64,
    /// Viscosity CG iterations summed over the frame's substeps (0 for an inviscid liquid).
    pub viscosity_iterations: u64,
    /// Largest final relative viscosity residual over the frame's substeps (0 for an inviscid
    /// liquid).
    pub viscosity_residual: f64,
    /// Substeps of the frame whose viscosity solve ended without meeting the tolerance (as
    /// [`Self::pressure_unconverged`]; on the CPU a substep counts once whichever of its three
    /// component solves failed). 0 for an inviscid liquid.
    pub viscosity_unconverged: u32,
    /// Wall-clock time spent simulating the frame, milliseconds.
    pub wall_ms: f64,
    /// Wall-clock milliseconds per pass, summed over the frame's substeps, in step order.
    pub pass_ms: Vec<(&'static str, f64)>,
}
