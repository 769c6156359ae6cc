//! The GPU simulation: the buffer sets, the pipelines, and the step as one straight-line function
//! recording every pass of docs/ARCHITECTURE.md, "The step" into the caller's encoder.
//!
//! # The loop and its sync points
//! One frame of [`GpuSimulation::frame`], host on the left, GPU on the right; `══▶` is recording
//! into the frame's one command encoder, `◀══` the host waiting for the GPU. There is one wait per
//! frame; nothing inside a substep or between substeps goes back to the host.
//!
//! ```text
//!  host                                  GPU: one command buffer, executed in this order
//!  ────                                  ────────────────────────────────────────────────
//!  begin_frame: n substeps and Δt from
//!   the last frame's max speed; pressure
//!   iterations to record from its report
//!   (the first frame: a fixed cap)
//!   (queue.write_buffer: params, status)
//!  step × n  ═══════════════════════════▶ substep × n, each pass its own compute pass:
//!                                          advect → bin (clear, count, scan up/down, scatter,
//!                                          sort by id) → reorder (gather ×2, copy back) → P2G
//!                                          (a pass per chunk) → classify → save (copy) → gravity
//!                                          → viscosity (viscous scenes: CG with a done flag and
//!                                          a gate every 4 iterations, like the pressure's) → boundary → divergence → pressure (one compute pass:
//!                                          every 8 iterations a check on the GPU and a gate; once
//!                                          converged or stalled, the remaining recorded indirect
//!                                          dispatches have zero workgroups) → project, max |∇·u|
//!                                          → extrapolate → G2P →
//!                                          report (copy the substep's solver words and status
//!                                          into its row of the frame block)
//!  end_frame ═══════════════════════════▶ max speed (reduction into status) → frame block →
//!                                          its staging buffer
//!  [with a ring] ═══════════════════════▶ restore the original order (scatter, when reordered)
//!                                          → copy into the ring's next free staging slot
//!  submit; map_async the ring slot
//!  finish_frame: map the frame block,
//!   poll(wait)  ◀═════════════════════════ the whole submission has run
//!   rows → statistics, NaN / divergence
//!   errors; max speed → next frame's n;
//!   iterations used → next frame's cap
//!  [CLI] ring.collect: the slot is mapped
//!   already; unpack, hand to the writer
//!   thread, which writes the PLY while the
//!   next frame is recorded and runs
//! ```
//!
//! - **Inside the command buffer** every pass reads what the previous one wrote: wgpu orders and
//!   synchronises compute passes, copies and clears of one command buffer in recording order, and
//!   the dispatches inside the pressure pass one after another. The substep loop is unrolled on
//!   the host: n and the pressure iteration count are fixed when the frame is recorded.
//! - **The pressure solve** does not come back to the host to decide convergence: its check
//!   kernels ([`crate::passes::pressure::CHECK_INTERVAL`] = 8 iterations apart) reduce the true
//!   residual on the GPU and set a done flag. Every kernel of the solve after its setup is
//!   dispatched indirectly, and a gate kernel after the setup and after every check rewrites the
//!   indirect arguments: full counts while the solve runs, zero once it stopped. The iterations
//!   after convergence are recorded but launch no workgroups (see
//!   [`crate::passes::pressure`], "No idle dispatches"). What the host steers, once per frame
//!   from the read-back report, is how many iterations to record (`plan_iterations`: twice the
//!   last frame's largest count plus 16, back to `max_iterations` after a solve that ran out; the
//!   first frame records `first_frame_iterations`), which bounds the host's recording work, not
//!   the GPU's. [`GpuSimulation::dispatch_counts`] splits the last frame's pressure dispatches
//!   into working, empty and idle ones ([`DispatchCounts`]) from the gates' counters in the frame
//!   block.
//! - **The one wait** is [`GpuSimulation::finish_frame`]'s `poll`: it returns when the frame's
//!   submission has finished, and the frame block it maps (32 bytes a substep plus the status
//!   words) gives the statistics, the typed errors and the next frame's substep count. The next
//!   frame is recorded only after it, so the GPU idles while the host plans and records.
//! - **Without the wait:** [`GpuSimulation::submit_frame`] and [`GpuSimulation::poll_frame`]
//!   (`sim/pipelined.rs`) record the next frame while the last one runs and submit it when the
//!   last one's block has been read, if its plan held (else it is recorded again): the same frames
//!   to the bit, and the host never blocks.
//! - **The frame ring** ([`crate::readback::FrameRing`]) overlaps the output with the simulation,
//!   not the copy: the copy into a staging slot is the tail of the frame's own command buffer and
//!   is covered by the same wait, with no round trip of its own, and its mapping completes in that
//!   wait. The CLI collects the slot right after [`GpuSimulation::frame`] returns (unpacking it
//!   on the main thread) and hands the particles to its writer thread, which writes the PLY file
//!   while the next frames are recorded and simulated. An embedder may leave up to `slots`
//!   frames uncollected; the ring records nothing into a full slot set, so the caller checks
//!   [`crate::readback::FrameRing::is_full`] first (the CLI then waits for the frames in flight
//!   with [`crate::readback::FrameRing::finish`]).
//! - [`GpuSimulation::profile_frame`] records like `frame`, with GPU timestamp queries around the
//!   passes where the device has them ([`crate::timestamps`]); without them it is the exception,
//!   one submission and wait per pass. [`GpuSimulation::read_particles`] and the other `read_*`
//!   helpers block.
//!
//! - **Obstacles** (`sim/obstacles.rs`, `passes::solid`): `begin_frame` also writes every
//!   substep's obstacle records (poses at the substep's start and end); each substep copies its
//!   own, saves the positions, advects, computes the solid at its end (node φ, face open
//!   fractions, solid velocities; once at creation for static obstacles) and constrains the
//!   particles, and runs the face-weighted classify, boundary, divergence, pressure and project.
//!   Without obstacles none of it is recorded and every solver binds all-open weights, which
//!   leaves its results bit-identical. With the ghost-fluid surface the weights are the open
//!   fractions over θ and the obstacles' projection divides by θ and adds surface tension's jump,
//!   as the plain projection does.
//!
//! # Particle order
//! With one particle chunk the `reorder` pass moves the particles into cell order every substep
//! ([`crate::passes::reorder`]), so the live buffers ([`GpuSimulation::particles`]) are in cell
//! order and [`GpuSimulation::ids`] maps each slot to its original index. Frames, statistics and
//! [`GpuSimulation::read_particles`] list particles in the original order. The bins are sorted by
//! original id, so the results do not depend on the order; [`GpuSimulation::set_reorder`] turns
//! the pass off.
//!
//! # Creation
//! A simulation starts from particles seeded ([`surge_core::seed`]) or given, checked, clamped and
//! given their capacity by [`surge_core::start`], the same code the CPU backend starts from. It
//! primes its grid with its own passes (bin, P2G, classify, the solid boundary, extrapolation), as
//! the CPU backend primes its own; particles at rest need nothing recorded (their primed field is
//! zero, what the buffers hold), and a start from moving particles waits once, for the P2G
//! weights that mark the known faces. No CPU simulation is built.
//!
//! # Time stepping
//! The host splits each frame into n equal substeps with
//! [`surge_core::timestep::frame_substeps`] from the last frame's max speed — the rule the CPU
//! backend uses too — so every frame lands exactly on k/fps without a per-substep round trip.

use std::sync::Arc;
use std::time::Instant;

use glam::Vec3;
use surge_core::gpu::GpuParams;
use surge_core::{FrameStats, Grid, PressureSolver, Scene};

use crate::GpuError;
use crate::Pipelines;
use crate::buffers::{
    FieldBuffers, ParticleBuffers, ParticleChunk, STATUS_WORDS, ScratchBuffers, Sizes,
    params_buffer,
};
use crate::kernel::ChunkBindGroup;
use crate::passes::bin::BinBindings;
use crate::passes::emit::EmitState;
use crate::passes::extrapolate::ExtrapolateBindings;
use crate::passes::pressure::{CHECK_INTERVAL, PressureBindings, PressurePass, default_omega};
use crate::passes::reorder::ReorderBindings;
use crate::passes::viscosity::Viscosity;
use crate::passes::volume::VolumePass;
use crate::readback::FrameSource;
use crate::timestamps::{Encoder, TimedEncoder};

mod checks;
mod obstacles;
mod pipelined;
mod profile;
mod state;

pub use checks::CHECK_PASSES;

/// Most substeps one frame may take (as on the CPU backend): more means runaway speeds.
pub const MAX_SUBSTEPS_PER_FRAME: u32 = surge_core::timestep::MAX_SUBSTEPS_PER_FRAME;

/// The passes of a GPU substep, in recording order (docs/ARCHITECTURE.md, "The step"). `Reorder`
/// moves the particles into cell order after binning and records nothing when reordering is off
/// or there are several chunks; `Report` is the bookkeeping copy of the solver report and status
/// flags. `pass as usize` is its index in [`GpuPass::ALL`] and [`GPU_PASSES`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GpuPass {
    /// Moves the particles (and, with obstacles, constrains them).
    Advect,
    /// Bins the particles by cell.
    Bin,
    /// Gathers the particles into cell order.
    Reorder,
    /// Particles to grid.
    P2g,
    /// Cell types.
    Classify,
    /// Keeps a copy of the grid velocity for FLIP.
    Save,
    /// Adds gravity.
    Gravity,
    /// The implicit viscosity solve (viscous scenes).
    Viscosity,
    /// Zeroes the normal velocity at solid faces.
    Boundary,
    /// The divergence (the pressure system's right-hand side).
    Divergence,
    /// The pressure solve.
    Pressure,
    /// Subtracts the pressure gradient; the largest remaining divergence.
    Project,
    /// Extends the velocity into the air.
    Extrapolate,
    /// Grid to particles (after the volume correction; then the emitters and sinks).
    G2p,
    /// Copies the substep's solver report and status words into the frame block.
    Report,
}

impl GpuPass {
    /// Every pass, in recording order.
    pub const ALL: [GpuPass; 15] = [
        Self::Advect,
        Self::Bin,
        Self::Reorder,
        Self::P2g,
        Self::Classify,
        Self::Save,
        Self::Gravity,
        Self::Viscosity,
        Self::Boundary,
        Self::Divergence,
        Self::Pressure,
        Self::Project,
        Self::Extrapolate,
        Self::G2p,
        Self::Report,
    ];

    /// The pass's name in statistics and benchmarks (`pass_ms` keys).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Advect => "advect",
            Self::Bin => "bin",
            Self::Reorder => "reorder",
            Self::P2g => "p2g",
            Self::Classify => "classify",
            Self::Save => "save",
            Self::Gravity => "gravity",
            Self::Viscosity => "viscosity",
            Self::Boundary => "boundary",
            Self::Divergence => "divergence",
            Self::Pressure => "pressure",
            Self::Project => "project",
            Self::Extrapolate => "extrapolate",
            Self::G2p => "g2p",
            Self::Report => "report",
        }
    }
}

/// The names of [`GpuPass::ALL`], in recording order.
pub const GPU_PASSES: [&str; GpuPass::ALL.len()] = {
    let mut names = [""; GpuPass::ALL.len()];
    let mut i = 0;
    while i < names.len() {
        // `ALL` lists the passes in declaration order, so a pass's discriminant is its index.
        assert!(GpuPass::ALL[i] as usize == i);
        names[i] = GpuPass::ALL[i].name();
        i += 1;
    }
    names
};

/// Bytes of one per-substep row of the frame block: scalars[0..4] then status[0..4].
const ROW: u64 = 32;
/// Bytes of a row in a viscous scene: [`ROW`], then the viscosity solve's report words 0..4.
const VISCOUS_ROW: u64 = ROW + 16;
/// Bytes of the frame block (the rows of [`MAX_SUBSTEPS_PER_FRAME`] substeps, the status words, the
/// emitters' state words and the gates' counters) of a scene with or without viscosity: one buffer, and its staging
/// copy, which the device's `max_buffer_size` must hold.
pub(crate) fn frame_block_bytes(viscous: bool) -> u64 {
    let row = if viscous { VISCOUS_ROW } else { ROW };
    u64::from(MAX_SUBSTEPS_PER_FRAME) * row
        + STATUS_WORDS * 4
        + crate::passes::emit::STATE_BYTES
        + GATE_BYTES
}

/// Bytes of the pressure gates' two frame counters (indirect dispatches enabled, gates that changed
/// an entry, both summed over the frame; see [`GpuSimulation::dispatch_counts`]) and two words of
/// padding, at the end of the frame block, after the status and the emitters' state words.
const GATE_BYTES: u64 = 16;
/// Word of a viscous row where the viscosity solve's report starts.
pub(crate) const VISCOSITY_WORD: usize = (ROW / 4) as usize;
/// Status words reset at the start of a frame: no NaN, no bad particle (u32::MAX), speed 0, no
/// particle in a solid (this substep's count, the frame's largest), no failed check, no runaway
/// speed (`sim/checks.rs`).
const STATUS_INIT: [u32; 8] = [0, 0, u32::MAX, 0, 0, 0, 0, 0];

/// Bind groups, built once (the particle passes': one per particle chunk).
struct BindGroups {
    advect: Vec<ChunkBindGroup>,
    bin: BinBindings,
    /// `None` with several chunks (no spare set: nothing is reordered).
    reorder: Option<ReorderBindings>,
    p2g: Vec<ChunkBindGroup>,
    classify: wgpu::BindGroup,
    gravity: wgpu::BindGroup,
    boundary: wgpu::BindGroup,
    divergence: wgpu::BindGroup,
    pressure: PressureBindings,
    project: wgpu::BindGroup,
    extrapolate: ExtrapolateBindings,
    g2p: Vec<ChunkBindGroup>,
    max_speed: Vec<ChunkBindGroup>,
}

/// A liquid simulation on a caller's device. It borrows the device and queue for each call and
/// never owns them; positions and velocities stay in [`Self::particles`] (one or more chunks) for
/// drawing, in cell order while particles are reordered ([`Self::set_reorder`]; [`Self::ids`]
/// maps them to their original order).
pub struct GpuSimulation {
    scene: Scene,
    grid: Grid,
    sizes: Sizes,
    params_buffer: wgpu::Buffer,
    params: GpuParams,
    particles: ParticleBuffers,
    field: FieldBuffers,
    scratch: ScratchBuffers,
    /// The device's shared pipelines.
    pipelines: Arc<Pipelines>,
    /// The pressure solve: the shared pipelines and this simulation's solver settings.
    pressure: PressurePass,
    bind: BindGroups,
    /// Per-substep rows of the frame block, then the status words.
    frame_rows: wgpu::Buffer,
    frame_staging: wgpu::Buffer,
    particle_count: u32,
    frame: u32,
    time: f64,
    /// Substeps of the current frame and how many were recorded.
    substeps_planned: u32,
    substeps_recorded: u32,
    max_speed: f64,
    /// The end (seconds) of the substep [`Self::step_by`] runs off the frame clock, until its
    /// statistics are read; `None` for frames.
    off_clock: Option<f64>,
    layers: u32,
    /// Pressure iterations recorded per substep this frame (see [`Self::begin_frame`]).
    recorded_iterations: u32,
    /// Whether substeps reorder the particles (when there is one chunk); see [`Self::set_reorder`].
    reorder: bool,
    /// Whether a reorder was recorded: the live buffers may then be out of the original order.
    permuted: bool,
    /// The viscosity pass, for a viscous scene only.
    viscosity: Option<Viscosity>,
    /// Viscosity CG iterations recorded per substep this frame (planned like the pressure's).
    viscosity_recorded: u32,
    /// Bytes of a frame-block row: [`ROW`], or [`VISCOUS_ROW`] with viscosity.
    row: u64,
    /// Emitters and sinks (`passes::emit`), for a scene with either.
    emit: Option<EmitState>,
    /// The obstacles' fields and passes, for a scene with obstacles only (`sim/obstacles.rs`).
    obstacles: Option<obstacles::Obstacles>,
    /// A test-only fault to inject (`sim/checks.rs`).
    fault: Option<checks::Fault>,
    /// The volume correction (`passes::volume`), when `physics.volume_correction` > 0.
    volume: Option<VolumePass>,
    /// The ghost-fluid free surface (`passes::ghost`), when `solver.free_surface` asks for it.
    ghost: Option<crate::passes::ghost::GhostRun>,
    /// Surface tension (`passes::tension`), when `physics.surface_tension` > 0 (with the
    /// ghost-fluid surface, which scene validation requires).
    tension: Option<crate::passes::tension::TensionRun>,
    /// What one pressure solve of this frame records (see [`Self::dispatch_counts`]).
    gate_plan: crate::passes::pressure::GatePlan,
    /// The dispatch counts of the last finished frame.
    dispatches: DispatchCounts,
    /// The non-blocking frames of [`Self::submit_frame`] (`sim/pipelined.rs`).
    pipeline: pipelined::FramePipeline,
}

/// Dispatches of the pressure solves (the substep's own and the volume correction's) of a frame,
/// summed over its substeps ([`GpuSimulation::dispatch_counts`]). Every recorded dispatch is
/// exactly one of *working*, *empty* or *idle*:
///
/// - **recorded**: dispatch commands the host encoded (direct and indirect; wgpu's own
///   validation dispatches of indirect arguments, if the device has them, are not counted).
/// - **working**: dispatches that launched workgroups with work to do: the setup's direct
///   dispatches, the indirect dispatches a gate left open (counted on the GPU by the gates), and
///   the gates that changed an entry (counted on the GPU).
/// - **empty**: indirect dispatches whose entry was zero when they ran: recorded commands for
///   which the GPU schedules no workgroup (the idle tail after convergence).
/// - **idle**: the rest, `recorded − working − empty`: launched, but with nothing to do (the gates
///   after the one that closed the solve, which rewrite the same zeros).
///
/// Open entries are counted as working even after a breakdown in the middle of a segment (the
/// rest of that segment's kernels then return at once); a solve that stops at a check, as every
/// converging solve does, is counted exactly.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DispatchCounts {
    /// Substeps counted.
    pub substeps: u32,
    /// Dispatches recorded.
    pub recorded: u64,
    /// Dispatches that did work.
    pub working: u64,
    /// Zero-workgroup (indirect) dispatches.
    pub empty: u64,
}

impl DispatchCounts {
    /// Recorded dispatches that launched workgroups without work: `recorded − working − empty`.
    pub fn idle(&self) -> u64 {
        self.recorded.saturating_sub(self.working + self.empty)
    }
}

impl GpuSimulation {
    /// Seeds the scene's liquid (the same particles as the CPU backend) and uploads it, compiling
    /// a set of pipelines of its own ([`Self::with_pipelines`] shares one).
    ///
    /// A device short of the limits the scene needs ([`crate::required_limits_for_scene`]) is
    /// refused with [`GpuError::Limit`] naming the limit, before anything is created.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
    ) -> Result<Self, GpuError> {
        Self::seeded(device, queue, scene, None)
    }

    /// [`Self::new`] on `pipelines` (made on `device` by [`Pipelines::new`], or taken from another
    /// simulation with [`Self::pipelines`]): nothing of the step is compiled again, and an optional
    /// pass (viscosity, volume correction, emitters, obstacles) only the first time a scene on the
    /// device needs it. [`GpuError::OtherDevice`] when they belong to another device.
    pub fn with_pipelines(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        pipelines: &Arc<Pipelines>,
    ) -> Result<Self, GpuError> {
        Self::seeded(device, queue, scene, Some(pipelines))
    }

    fn seeded(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        pipelines: Option<&Arc<Pipelines>>,
    ) -> Result<Self, GpuError> {
        if let Some(p) = scene.validate(None).first() {
            return Err(GpuError::InvalidScene(p.to_string()));
        }
        crate::check_supported(scene)?;
        crate::limits::check_scene(device, scene)?;
        let positions = surge_core::seed::seed_particles(scene);
        let velocities = vec![Vec3::ZERO; positions.len()];
        Self::build(device, queue, scene, &positions, &velocities, pipelines)
    }

    /// Starts from given particles (world metres, m/s), clamped into the domain like the CPU
    /// backend, on pipelines of its own.
    pub fn from_particles(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        positions: &[Vec3],
        velocities: &[Vec3],
    ) -> Result<Self, GpuError> {
        Self::build(device, queue, scene, positions, velocities, None)
    }

    /// [`Self::from_particles`] on shared `pipelines` (see [`Self::with_pipelines`]).
    pub fn from_particles_with_pipelines(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        positions: &[Vec3],
        velocities: &[Vec3],
        pipelines: &Arc<Pipelines>,
    ) -> Result<Self, GpuError> {
        Self::build(device, queue, scene, positions, velocities, Some(pipelines))
    }

    /// The device's pipelines this simulation records: hand them to the next simulation on the
    /// device ([`Self::with_pipelines`]) so that it compiles nothing.
    pub fn pipelines(&self) -> &Arc<Pipelines> {
        &self.pipelines
    }

    fn build(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        positions: &[Vec3],
        velocities: &[Vec3],
        pipelines: Option<&Arc<Pipelines>>,
    ) -> Result<Self, GpuError> {
        // Refuse a solver, a feature or a device limit the GPU lacks before building anything.
        crate::check_supported(scene)?;
        crate::passes::pressure::method_code(scene.solver.pressure)?;
        crate::limits::check_scene(device, scene)?;
        if let Some(p) = pipelines {
            p.check_device(device)?;
        }
        let ph = &scene.physics;
        // Validation, clamping into the domain and the capacity, as on the CPU backend.
        let start = surge_core::start::prepare(scene, positions.to_vec(), velocities.to_vec())
            .map_err(GpuError::InvalidScene)?;
        let grid = scene.grid();
        let count = u32::try_from(positions.len()).map_err(|_| GpuError::Limit {
            what: "particle count",
            need: format!("{} particles", positions.len()),
            limit: format!("{}", u32::MAX),
        })?;
        let apic = scene.solver.transfer == surge_core::Transfer::Apic;
        // With emitters or sinks the buffers hold the capacity (`solver.max_particles`, else the
        // particles given plus the emission bound) and the live count changes.
        let emits = !scene.emitter.is_empty() || !scene.sink.is_empty();
        let capacity = if emits {
            u32::try_from(start.max_particles).map_err(|_| GpuError::Limit {
                what: "particle count",
                need: format!("solver.max_particles = {}", start.max_particles),
                limit: format!("{}", u32::MAX),
            })?
        } else {
            count
        };
        // Particle buffers are split into chunks that fit the device's binding limits; what cannot
        // be split is refused here, before anything is allocated.
        let limits = device.limits();
        let sizes = Sizes::new(&grid, u64::from(capacity))
            .with_affine(apic)
            .with_limits(&limits);
        sizes.check(&limits)?;
        let block = frame_block_bytes(scene.physics.viscosity > 0.0);
        if block > limits.max_buffer_size {
            return Err(GpuError::Limit {
                what: "max_buffer_size",
                need: format!(
                    "{block} bytes in one buffer (the frame block: a row for each of up to {MAX_SUBSTEPS_PER_FRAME} substeps)"
                ),
                limit: limits.max_buffer_size.to_string(),
            });
        }
        let pipelines = match pipelines {
            Some(p) => p.clone(),
            None => Pipelines::new(device)?,
        };

        // Validation errors (a driver refusing a shader, say) become typed errors, not panics.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let particles = ParticleBuffers::new(device, &sizes);
        let field = FieldBuffers::new(device, &sizes);
        let scratch = ScratchBuffers::new(device, &sizes);
        let params_buffer = params_buffer(device);
        let pressure = pipelines.pressure_pass();
        let pb = &params_buffer;
        // The obstacles first: the ghost-fluid surface's face weights start from their open
        // fractions. Their grid passes are bound below, once the projection's θ and jump exist.
        let mut obstacles =
            obstacles::Obstacles::new(device, queue, &pipelines, scene, pb, &particles, &scratch)?;
        let ghost_on = scene.solver.free_surface == surge_core::FreeSurface::GhostFluid;
        let tension_on = ghost_on && ph.surface_tension > 0.0;
        let ghost = if ghost_on {
            Some(crate::passes::ghost::GhostRun::new(
                device,
                pipelines.ghost()?,
                pb,
                (
                    scene.domain.cell_size as f32,
                    scene.solver.particles_per_cell,
                ),
                &particles,
                &field,
                &scratch,
                obstacles.as_ref().map(|o| &o.buffers.open),
                (
                    obstacles.as_ref().map(|o| &o.buffers.node_phi),
                    // As the CPU's `CpuSimulation::ghost_system`: normalised in f64.
                    glam::DVec3::from(ph.gravity)
                        .normalize_or_zero()
                        .as_vec3()
                        .to_array(),
                ),
                (sizes.cells as u32, sizes.faces as u32),
            ))
        } else {
            None
        };
        let tension = match &ghost {
            Some(g) if tension_on => Some(crate::passes::tension::TensionRun::new(
                device,
                pipelines.tension()?,
                pb,
                (scene.domain.cell_size as f32, ph.surface_tension),
                &particles,
                &field,
                &scratch,
                (&g.bindings.theta, &g.open),
                (sizes.cells as u32, sizes.faces as u32),
            )),
            _ => None,
        };
        // Both projections' (the plain one's and the obstacles' grid passes') face θ and jump:
        // the ghost-fluid surface's θ and surface tension's p_Γ, or all 1 and all 0 without them,
        // with which they change no bit.
        let face_count = sizes.faces as usize;
        let unit_theta =
            (!ghost_on).then(|| crate::passes::project::unit_theta(device, face_count));
        let zero_jump = tension
            .is_none()
            .then(|| crate::passes::project::zero_jump(device, face_count));
        let face_theta = match (&ghost, &unit_theta) {
            (Some(g), _) => &g.bindings.theta,
            (None, Some(t)) => t,
            (None, None) => unreachable!("the ghost-fluid surface without its pass"),
        };
        let face_jump = match (&tension, &zero_jump) {
            (Some(t), _) => &t.face_jump,
            (None, Some(z)) => z,
            (None, None) => unreachable!("no surface tension and no all-zero jump"),
        };
        if let Some(o) = obstacles.as_mut() {
            o.bind_grid(device, pb, &field, &scratch, face_theta, face_jump);
        }
        let bind = BindGroups {
            advect: pipelines
                .advect
                .bind(device, pb, &particles, &field, &scratch),
            bin: pipelines.bin.bind(device, pb, &particles, &scratch),
            reorder: pipelines.reorder.bind(device, pb, &particles, apic),
            p2g: pipelines.p2g.bind(device, pb, &particles, &field, &scratch),
            classify: pipelines.classify.bind(device, pb, &scratch, &field),
            gravity: pipelines
                .gravity
                .bind(device, pb, &field.weight, &field.velocity),
            boundary: pipelines.boundary.bind(device, pb, &field),
            divergence: pipelines.divergence.bind(device, pb, &field, &scratch),
            // The ghost-fluid weights (open/θ, the obstacles' open fractions over θ where there
            // are obstacles) win over the bare open fractions, and MGPCG's fine matrix gets the
            // ghost-fluid diagonal in either case.
            pressure: match (&obstacles, &ghost) {
                (_, Some(g)) => {
                    let mut b =
                        pressure.bind_weighted(device, pb, &field, &scratch, &g.bindings.weight);
                    b.set_fine_hook(g.fine_hook());
                    b
                }
                (Some(o), None) => {
                    pressure.bind_weighted(device, pb, &field, &scratch, &o.buffers.open)
                }
                (None, None) => pressure.bind(device, pb, &field, &scratch),
            },
            project: pipelines
                .project
                .bind_ghost(device, pb, &field, face_theta, Some(face_jump)),
            extrapolate: pipelines.extrapolate.bind(device, pb, &field, &scratch),
            g2p: pipelines.g2p.bind(device, pb, &particles, &field, &scratch),
            max_speed: pipelines.max_speed.bind(device, pb, &particles, &scratch),
        };
        let viscosity = if ph.viscosity > 0.0 {
            Some(Viscosity::with_pass(
                device,
                pipelines.viscosity()?,
                pb,
                &field,
                sizes.faces as u32,
                ph.viscosity,
                ph.viscous_walls,
                scene.solver.tolerance,
            ))
        } else {
            None
        };
        let row = if viscosity.is_some() {
            VISCOUS_ROW
        } else {
            ROW
        };
        let volume = if ph.volume_correction > 0.0 {
            let ppc = f64::from(scene.solver.particles_per_cell);
            let phi = obstacles.as_ref().map(|o| &o.buffers.node_phi);
            let k = [ph.volume_correction, ppc];
            let kernels = pipelines.volume()?;
            Some(VolumePass::new(
                device, kernels, pb, k, &particles, &field, &scratch, phi,
            ))
        } else {
            None
        };
        let emit = if emits {
            Some(EmitState::new(
                device,
                pipelines.emit()?,
                pb,
                scene,
                &particles,
            )?)
        } else {
            None
        };
        // The frame block: the rows, the status words, and the emitters' state words.
        let rows_bytes = frame_block_bytes(viscosity.is_some());
        let frame_rows = crate::alloc::buffer(
            device,
            &wgpu::BufferDescriptor {
                label: Some("surge.frame_rows"),
                size: rows_bytes,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            },
        );
        let frame_staging = crate::alloc::buffer(
            device,
            &wgpu::BufferDescriptor {
                label: Some("surge.frame_rows_staging"),
                size: rows_bytes,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            },
        );

        let to4 = |v: &[Vec3], w: f32| -> Vec<[f32; 4]> {
            v.iter().map(|x| [x.x, x.y, x.z, w]).collect()
        };
        // One upload per chunk, each no larger than the chunk's buffers.
        for chunk in &particles.chunks {
            let end = chunk.range().end.min(count) as usize;
            let range = (chunk.first as usize).min(end)..end;
            queue.write_buffer(
                &chunk.positions,
                0,
                bytemuck::cast_slice(&to4(&start.positions[range.clone()], 1.0)),
            );
            queue.write_buffer(
                &chunk.velocities,
                0,
                bytemuck::cast_slice(&to4(&start.velocities[range], 0.0)),
            );
        }
        // The field starts at zero (wgpu zero-initialises every buffer): pressure 0, the warm start
        // of the first solve, and velocity 0 until `prime_grid` fills it from moving particles.

        let s = &scene.solver;
        pressure.set_solver(
            queue,
            s.pressure,
            s.tolerance as f32,
            s.sor_omega
                .map_or_else(|| default_omega(grid.dims), |w| w as f32),
        )?;
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        let max_speed = surge_core::start::max_speed(&start.velocities);
        let params = crate::params::gpu_params(scene, &grid, count, 0.0);
        let sim = Self {
            scene: scene.clone(),
            grid,
            sizes,
            params_buffer,
            params,
            particles,
            field,
            scratch,
            pipelines,
            pressure,
            bind,
            frame_rows,
            frame_staging,
            particle_count: count,
            frame: 0,
            time: 0.0,
            substeps_planned: 0,
            substeps_recorded: 0,
            max_speed,
            off_clock: None,
            layers: scene.time.cfl.ceil() as u32 + 2,
            recorded_iterations: first_frame_iterations(&scene.solver),
            // The reorder would have to renumber the ids at every removal: off with emitters/sinks.
            reorder: !emits,
            permuted: false,
            viscosity,
            viscosity_recorded: scene.solver.max_iterations,
            row,
            emit,
            obstacles,
            fault: None,
            volume,
            ghost,
            tension,
            gate_plan: Default::default(),
            dispatches: DispatchCounts::default(),
            pipeline: Default::default(),
        };
        sim.prime_grid(device, queue, &start.velocities)?;
        Ok(sim)
    }

    /// Fills the grid from the initial particles, so that the first substep's advection moves
    /// particles that start with a velocity: the CPU backend's priming (`CpuSimulation::
    /// from_particles`) done with this simulation's own passes — bin, P2G, classify (with the
    /// obstacles at time 0), every face a particle reached known (`valid = weight > 0`, set on the
    /// host from the read-back weights), the solid boundary, and extrapolation. Particles at rest
    /// give a field of zeros (the solid velocities at time 0 are zero too, a substep of zero
    /// length), which the buffers already hold, so then nothing is recorded and the start is the
    /// same, bit for bit, as with a primed grid.
    fn prime_grid(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        velocities: &[Vec3],
    ) -> Result<(), GpuError> {
        if velocities.iter().all(|&v| v == Vec3::ZERO) {
            return Ok(());
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        // The grid passes read dims, Δx and the live count from the parameter block.
        queue.write_buffer(&self.params_buffer, 0, bytemuck::bytes_of(&self.params));
        let label = Some("surge.prime_grid");
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label });
        {
            let encoder = &mut encoder.timed();
            if let Some(o) = self.obstacles.as_ref().filter(|o| o.moving) {
                // Static obstacles' fields were computed at creation; moving ones' at time 0 now
                // (their records of time 0 are the current ones).
                o.pass.record_grid(encoder, &o.groups, &self.grid);
            }
            for pass in [GpuPass::Bin, GpuPass::P2g, GpuPass::Classify] {
                self.record_pass(encoder, pass);
            }
        }
        queue.submit([encoder.finish()]);
        let faces = self.sizes.faces as usize;
        let weight: Vec<f32> =
            crate::transfer::read_named(device, queue, &self.field.weight, faces, "face weights")?;
        let valid: Vec<u32> = weight.iter().map(|&w| u32::from(w > 0.0)).collect();
        queue.write_buffer(&self.field.valid, 0, bytemuck::cast_slice(&valid));
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label });
        {
            let encoder = &mut encoder.timed();
            for pass in [GpuPass::Boundary, GpuPass::Extrapolate] {
                self.record_pass(encoder, pass);
            }
        }
        queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        Ok(())
    }

    /// Plans the next frame: its substep count and Δt from the CFL rule, written into the parameter
    /// block, and the status flags reset. Returns the substep count; record that many [`Self::step`]s,
    /// then [`Self::end_frame`], submit, and [`Self::finish_frame`].
    pub fn begin_frame(&mut self, queue: &wgpu::Queue) -> Result<u32, GpuError> {
        let target = f64::from(self.frame + 1) / self.scene.time.fps;
        let n = self.plan_substeps()?;
        self.off_clock = None;
        self.begin_interval(queue, target, n)?;
        Ok(n)
    }

    /// Plans `n` substeps of equal Δt from now to `end` (seconds) as the CPU backend steps them:
    /// the emitters' batches, the obstacles' records, Δt and the runaway bound into the parameter
    /// block, the status flags reset, the pressure solve's gate plan.
    fn begin_interval(&mut self, queue: &wgpu::Queue, end: f64, n: u32) -> Result<(), GpuError> {
        if let Some(e) = &mut self.emit {
            let span = (self.time, end);
            e.plan_frame(queue, &self.scene, self.frame, span, n, self.particle_count)?;
        }
        self.params.particle_count = self.particle_count;
        // As the CPU: the interval over n (a frame's length when the clock is on a frame).
        let dt = (end - self.time) / f64::from(n);
        self.params.gravity_dt[3] = dt as f32;
        // The runaway bound both backends use for this Δt (G2P checks it, `sim/checks.rs`).
        self.params.runaway_speed = surge_core::timestep::runaway_speed(&self.scene, dt) as f32;
        if let Some(o) = &self.obstacles {
            o.plan_frame(queue, self.time, dt, n);
        }
        queue.write_buffer(&self.params_buffer, 0, bytemuck::bytes_of(&self.params));
        queue.write_buffer(&self.scratch.status, 0, bytemuck::cast_slice(&STATUS_INIT));
        // The pressure solve's gate table for this frame's recorded iterations, and its counters
        // from zero (both solves of a substep, pressure and volume, record the same plan).
        let cells = self.sizes.cells as u32;
        self.gate_plan = self
            .pressure
            .plan(&self.bind.pressure, self.recorded_iterations, cells);
        self.pressure
            .write_plan(queue, &self.bind.pressure, &self.gate_plan);
        self.bind.pressure.clear_counters(queue);
        self.substeps_planned = n;
        self.substeps_recorded = 0;
        Ok(())
    }

    /// One substep of `dt` seconds outside the frame clock (the CPU backend's
    /// `CpuSimulation::step`, for tests of single steps and control from code): the simulated
    /// time advances by `dt`, the frame index does not, and the next [`Self::frame`] runs from
    /// there to the end of the frame, as on the CPU. Emitters, sinks and moving obstacles act over
    /// `(t, t + dt]`. Blocks until the GPU is done; returns the substep's figures as a frame's
    /// statistics (one substep; `frame` is the frame index, unchanged). `dt` is not checked
    /// against the CFL condition.
    pub fn step_by(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        dt: f64,
    ) -> Result<FrameStats, GpuError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(GpuError::InvalidScene(format!(
                "step: dt must be a positive number of seconds, not {dt}"
            )));
        }
        self.run_blocking(device, queue, None, |sim, queue| {
            let end = sim.time + dt;
            sim.begin_interval(queue, end, 1)?;
            sim.off_clock = Some(end);
            Ok(1)
        })
    }

    /// The next frame's substep count, from the CFL rule on the last frame's max speed (and the
    /// obstacles' speed over the frame); [`GpuError::Unstable`] beyond
    /// [`MAX_SUBSTEPS_PER_FRAME`].
    fn plan_substeps(&self) -> Result<u32, GpuError> {
        let target = f64::from(self.frame + 1) / self.scene.time.fps;
        // The CFL speed includes the obstacles' (a fast wall must not cross a cell per substep).
        let solid_speed = self
            .obstacles
            .as_ref()
            .map_or(0.0, |o| o.max_speed(self.time, target));
        let n = surge_core::timestep::frame_substeps(&self.scene, self.max_speed.max(solid_speed));
        if n > f64::from(MAX_SUBSTEPS_PER_FRAME) {
            return Err(GpuError::Unstable {
                frame: self.frame + 1,
                substep: 0,
                pass: "cfl",
                what: format!(
                    "the CFL limit (max speed {:.3e} m/s) asks for {n:.0} substeps in this frame, beyond the cap of {MAX_SUBSTEPS_PER_FRAME}",
                    self.max_speed
                ),
            });
        }
        Ok(n as u32)
    }

    /// Records one substep, every pass of docs/ARCHITECTURE.md, "The step", in order, into
    /// `encoder` (a `CommandEncoder`, or a [`TimedEncoder`] whose timer times each pass).
    pub fn step(&mut self, encoder: &mut impl Encoder) {
        let encoder = &mut encoder.timed();
        for pass in GpuPass::ALL {
            encoder.begin_pass(pass as usize);
            self.record_pass(encoder, pass);
            encoder.end_pass();
        }
        self.permuted |= self.reorders();
        self.substeps_recorded += 1;
    }

    /// Turns reordering on (the default) or off. On, every substep moves the particles into cell
    /// order after binning (pass `reorder`), so that P2G, G2P and advection read memory in cell
    /// order; off, the particles stay where they are. Either way the results are the same to the
    /// bit (the bins are sorted by original id, see `passes::reorder`) and frames come out in the
    /// original order. Turning it off does not move particles back: [`Self::ids`] still maps them.
    /// With several particle chunks nothing is reordered whatever this says ([`Self::reorders`]).
    pub fn set_reorder(&mut self, on: bool) {
        self.reorder = on;
    }

    /// Whether substeps reorder the particles: [`Self::set_reorder`] is on and there is one chunk.
    pub fn reorders(&self) -> bool {
        self.reorder && self.bind.reorder.is_some() && self.emit.is_none()
    }

    /// Records pass `pass` of the substep.
    fn record_pass(&self, encoder: &mut TimedEncoder<'_>, pass: GpuPass) {
        let (p, b) = (&self.pipelines, &self.bind);
        // An upper bound of the live count (exact without emitters and sinks).
        let n = self.particle_bound();
        let cells = self.sizes.cells as u32;
        let faces = self.sizes.faces as u32;
        let obstacles = self.obstacles.as_ref();
        match pass {
            GpuPass::Advect => match obstacles {
                // Save the positions, advect, the solid at the substep's end, the constraint.
                Some(o) => {
                    o.record_substep_records(encoder, self.substeps_recorded);
                    o.pass.record_save(encoder, &o.buffers, &self.particles);
                    p.advect.record(encoder, &b.advect);
                    if o.moving {
                        o.pass.record_grid(encoder, &o.groups, &self.grid);
                    }
                    o.pass
                        .record_constrain_counted(encoder, &o.groups, &self.scratch.status);
                }
                None => p.advect.record(encoder, &b.advect),
            },
            GpuPass::Bin => p.bin.record(encoder, &b.bin, n, cells),
            GpuPass::Reorder => {
                if let Some(r) = b.reorder.as_ref().filter(|_| self.reorder) {
                    p.reorder.record(encoder, r);
                }
            }
            GpuPass::P2g => p.p2g.record(encoder, &b.p2g, faces),
            GpuPass::Classify => match obstacles {
                Some(o) => o.grid_pass.record_classify(
                    encoder,
                    o.grid_bind(),
                    &o.buffers,
                    &self.field,
                    cells,
                ),
                None => p.classify.record(encoder, &b.classify, cells),
            },
            GpuPass::Save => encoder.copy_buffer_to_buffer(
                &self.field.velocity,
                0,
                &self.field.velocity_old,
                0,
                self.sizes.faces * 4,
            ),
            GpuPass::Gravity => p.gravity.record(encoder, &b.gravity, faces),
            GpuPass::Viscosity => {
                if let Some(v) = &self.viscosity {
                    v.record(encoder, self.viscosity_recorded);
                }
            }
            GpuPass::Boundary => match obstacles {
                Some(o) => o.grid_pass.record_boundary(encoder, o.grid_bind(), faces),
                None => p.boundary.record(encoder, &b.boundary, faces),
            },
            GpuPass::Divergence => match obstacles {
                Some(o) => o.grid_pass.record_rhs(encoder, o.grid_bind(), cells),
                None => p.divergence.record(encoder, &b.divergence, cells),
            },
            GpuPass::Pressure => {
                // The ghost-fluid surface's θ and face weights, timed with the solve they serve.
                if let Some(g) = &self.ghost {
                    g.record(encoder);
                }
                // Surface tension's jump on θ, into the right-hand side before the solve reads it.
                if let Some(t) = &self.tension {
                    t.record(encoder);
                }
                self.pressure
                    .record(encoder, &b.pressure, self.recorded_iterations, cells)
            }
            GpuPass::Project => match obstacles {
                Some(o) => {
                    o.grid_pass.record_project(encoder, o.grid_bind(), faces);
                    o.grid_pass
                        .record_max_partial(encoder, o.grid_bind(), cells);
                    p.divergence.record_max_final(encoder, &b.divergence);
                }
                None => {
                    p.project.record(encoder, &b.project, faces);
                    p.divergence
                        .record_max_divergence(encoder, &b.divergence, cells);
                }
            },
            GpuPass::Extrapolate => {
                p.extrapolate
                    .record(encoder, &b.extrapolate, faces, self.layers)
            }
            GpuPass::G2p => {
                // The volume correction (pass 12b), timed with G2P: it moves the particles just
                // before G2P samples the grid (the CPU twin's order, `surge_cpu::volume`).
                if let Some(v) = &self.volume {
                    let it = self.recorded_iterations;
                    v.record(
                        encoder,
                        &self.pressure,
                        &b.pressure,
                        &self.field,
                        &self.scratch,
                        it,
                        cells,
                    );
                }
                match self.fault_now() {
                    None => p.g2p.record(encoder, &b.g2p),
                    Some(f) => self.record_faulted_g2p(f, encoder),
                }
                // The end of the substep (sinks, emitters, nozzles), timed with G2P.
                if let Some(e) = &self.emit {
                    e.record(encoder, self.substeps_recorded);
                }
            }
            GpuPass::Report => {
                // The substep's row of the frame block: solver report and status flags.
                let row =
                    u64::from(self.substeps_recorded.min(MAX_SUBSTEPS_PER_FRAME - 1)) * self.row;
                encoder.copy_buffer_to_buffer(&self.scratch.scalars, 0, &self.frame_rows, row, 16);
                encoder.copy_buffer_to_buffer(
                    &self.scratch.status,
                    0,
                    &self.frame_rows,
                    row + 16,
                    16,
                );
                if let Some(v) = &self.viscosity {
                    encoder.copy_buffer_to_buffer(
                        &v.buffers.scalars,
                        0,
                        &self.frame_rows,
                        row + ROW,
                        16,
                    );
                }
            }
        }
    }

    /// Records the end of a frame: the max-speed reduction and the copy of the frame block into its
    /// staging buffer, into `encoder` (the same encoder types as [`Self::step`]: a
    /// `CommandEncoder` or a [`TimedEncoder`]; nothing of it is timed, it is outside every step
    /// pass).
    pub fn end_frame(&mut self, encoder: &mut impl Encoder) {
        let encoder = &mut encoder.timed();
        self.pipelines
            .max_speed
            .record(encoder, &self.bind.max_speed);
        let tail = u64::from(MAX_SUBSTEPS_PER_FRAME) * self.row;
        encoder.copy_buffer_to_buffer(
            &self.scratch.status,
            0,
            &self.frame_rows,
            tail,
            STATUS_WORDS * 4,
        );
        if let Some(e) = &self.emit {
            encoder.copy_buffer_to_buffer(
                &e.state,
                0,
                &self.frame_rows,
                tail + STATUS_WORDS * 4,
                crate::passes::emit::STATE_BYTES,
            );
        }
        // The pressure gates' counters of the whole frame (pressure and volume solves alike).
        let (counters, offset) = self.bind.pressure.counters();
        encoder.copy_buffer_to_buffer(
            counters,
            offset,
            &self.frame_rows,
            tail + STATUS_WORDS * 4 + crate::passes::emit::STATE_BYTES,
            GATE_BYTES,
        );
        let rows = u64::from(self.substeps_recorded.min(MAX_SUBSTEPS_PER_FRAME)) * self.row;
        if rows > 0 {
            encoder.copy_buffer_to_buffer(&self.frame_rows, 0, &self.frame_staging, 0, rows);
        }
        encoder.copy_buffer_to_buffer(
            &self.frame_rows,
            tail,
            &self.frame_staging,
            tail,
            STATUS_WORDS * 4 + crate::passes::emit::STATE_BYTES + GATE_BYTES,
        );
    }

    /// The once-per-frame sync point: waits for the frame's small block, turns the status flags into
    /// errors, and returns the frame's statistics (`wall_ms` is left for the caller).
    pub fn finish_frame(&mut self, device: &wgpu::Device) -> Result<FrameStats, GpuError> {
        self.check_no_frame_in_flight()?;
        let (tx, rx) = std::sync::mpsc::channel();
        let slice = self.frame_staging.slice(..);
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let frame = self.frame + 1;
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::DeviceLost(format!("while waiting for frame {frame}: {e}")))?;
        let fail = |reason: String| GpuError::Readback {
            buffer: "surge.frame_rows_staging".into(),
            reason,
        };
        rx.recv()
            .map_err(|e| fail(e.to_string()))?
            .map_err(|e| fail(e.to_string()))?;
        let words = self.read_frame_block()?;
        self.frame_block_stats(&words)
    }

    /// The mapped frame block's words (then unmapped).
    fn read_frame_block(&self) -> Result<Vec<u32>, GpuError> {
        let slice = self.frame_staging.slice(..);
        let words: Vec<u32> = {
            let view = slice.get_mapped_range().map_err(|e| GpuError::Readback {
                buffer: "surge.frame_rows_staging".into(),
                reason: e.to_string(),
            })?;
            bytemuck::cast_slice(&view).to_vec()
        };
        self.frame_staging.unmap();
        Ok(words)
    }

    /// The frame's statistics and errors from its block (`words`), and the state the next frame
    /// is planned from: frame index, time, max speed, iterations to record, live count.
    fn frame_block_stats(&mut self, words: &[u32]) -> Result<FrameStats, GpuError> {
        let frame = self.frame + 1;
        let tail = (u64::from(MAX_SUBSTEPS_PER_FRAME) * self.row / 4) as usize;
        let status = &words[tail..tail + STATUS_WORDS as usize];
        let mut stats = FrameStats {
            frame,
            substeps: self.substeps_recorded,
            ..Default::default()
        };
        if let Some(e) = self.instability(frame, words, status) {
            return Err(e);
        }
        for s in 0..self.substeps_recorded.min(MAX_SUBSTEPS_PER_FRAME) as usize {
            let row = &words[s * (self.row / 4) as usize..][..(self.row / 4) as usize];
            let residual = f64::from(f32::from_bits(row[1]));
            if self.viscosity.is_some() {
                // The viscosity solve's iterations, residual and converged flag.
                let v = &row[VISCOSITY_WORD..];
                stats.viscosity_iterations += u64::from(v[0]);
                let residual = f64::from(f32::from_bits(v[1]));
                stats.viscosity_residual = stats.viscosity_residual.max(residual);
                stats.viscosity_unconverged += u32::from(v[2] == 0);
            }
            stats.pressure_iterations += u64::from(row[0]);
            stats.pressure_residual = stats.pressure_residual.max(residual);
            // Word 2 is 0 unless the stopping rule was met (at the tolerance or, the GPU's
            // refinement, within the f32 floor): a solve that ran out of its recorded iterations
            // (fewer than `solver.max_iterations` when planned from the last frame), stalled or
            // broke down counts as unconverged.
            stats.pressure_unconverged += u32::from(row[2] == 0);
            stats.max_divergence = stats.max_divergence.max(f64::from(f32::from_bits(row[3])));
        }
        self.count_dispatches(words);
        self.plan_iterations(words);
        if let Some(e) = &self.emit {
            let state = &words[tail + STATUS_WORDS as usize..][..4];
            if state[1] != 0 {
                return Err(GpuError::ParticlesFull {
                    max: self.sizes.particles,
                    frame,
                    time: e.substep_end(state[3]),
                    needed: u64::from(state[2]),
                });
            }
            let start = u64::from(self.particle_count);
            stats.particles_emitted = e.planned_emitted;
            stats.particles_removed =
                (start + e.planned_emitted).saturating_sub(u64::from(state[0]));
            self.particle_count = state[0];
        }
        self.max_speed = f64::from(f32::from_bits(status[3]));
        if self.obstacles.is_some() {
            // The largest substep's count, as on the CPU.
            stats.particles_in_solid = u64::from(status[5]);
        }
        match self.off_clock.take() {
            // One substep of Self::step_by: the clock moves, the frame index does not.
            Some(end) => {
                stats.frame = self.frame;
                self.time = end;
            }
            None => {
                self.frame = frame;
                self.time = f64::from(frame) / self.scene.time.fps;
            }
        }
        stats.time = self.time;
        stats.particles = u64::from(self.particle_count);
        stats.max_speed = self.max_speed;
        Ok(stats)
    }

    /// Splits the frame's pressure dispatches into working, empty and idle ones from the host's
    /// gate plan and the gates' counters in the frame block ([`Self::dispatch_counts`]).
    fn count_dispatches(&mut self, words: &[u32]) {
        let solves = 1 + u64::from(self.volume.is_some());
        let plan = &self.gate_plan;
        let rows = u64::from(self.substeps_recorded.min(MAX_SUBSTEPS_PER_FRAME));
        // The gates' counters, summed over the frame's solves on the GPU.
        let at = (u64::from(MAX_SUBSTEPS_PER_FRAME) * self.row / 4) as usize
            + STATUS_WORDS as usize
            + (crate::passes::emit::STATE_BYTES / 4) as usize;
        let (enabled, changed) = (u64::from(words[at]), u64::from(words[at + 1]));
        let indirect = rows * solves * u64::from(plan.indirect);
        self.dispatches = DispatchCounts {
            substeps: rows as u32,
            recorded: rows * solves * u64::from(plan.recorded),
            working: rows * solves * u64::from(plan.direct) + enabled + changed,
            empty: indirect.saturating_sub(enabled),
        };
    }

    /// How the pressure solves' dispatches of the last finished frame split into working, empty
    /// and idle ones ([`DispatchCounts`]): recorded from the host's own count of what it recorded,
    /// working and empty from the counters the gates keep on the GPU. Only frames recorded through
    /// [`Self::begin_frame`] are counted (it writes the gate table).
    pub fn dispatch_counts(&self) -> DispatchCounts {
        self.dispatches
    }

    /// Sets how many pressure iterations the next frame records per substep (the first frame:
    /// [`first_frame_iterations`]). The GPU cannot end a recorded loop early: the iterations after
    /// convergence are zero-workgroup indirect dispatches, which cost the GPU no workgroups but
    /// still cost the host their recording (and, on a device that keeps wgpu's indirect validation,
    /// a validation dispatch each: [`crate::instance_flags`]), so the host
    /// records what recent solves needed: twice the last frame's largest count plus 16,
    /// never more than `max_iterations`; a solve that used up its recorded iterations without
    /// converging sends the next frame back to the full `max_iterations`. Solves still stop at the
    /// tolerance; only the idle tail is trimmed.
    fn plan_iterations(&mut self, words: &[u32]) {
        let cap = self.scene.solver.max_iterations;
        let mut largest = 0;
        let mut starved = false;
        for s in 0..self.substeps_recorded.min(MAX_SUBSTEPS_PER_FRAME) as usize {
            let row = &words[s * (self.row / 4) as usize..][..(self.row / 4) as usize];
            largest = largest.max(row[0]);
            starved |= row[2] == 0 && row[0] >= self.recorded_iterations;
        }
        self.recorded_iterations = if starved {
            cap
        } else {
            (2 * largest + 16).next_multiple_of(CHECK_INTERVAL).min(cap)
        };
        // The viscosity solve alike (its report in the row: iterations, converged).
        if self.viscosity.is_some() {
            let (mut largest, mut starved) = (0, false);
            for s in 0..self.substeps_recorded.min(MAX_SUBSTEPS_PER_FRAME) as usize {
                let row = &words[s * (self.row / 4) as usize..][..(self.row / 4) as usize];
                let v = &row[VISCOSITY_WORD..];
                largest = largest.max(v[0]);
                starved |= v[2] == 0 && v[0] >= self.viscosity_recorded;
            }
            self.viscosity_recorded = if starved {
                cap
            } else {
                (2 * largest + 16).min(cap)
            };
        }
    }

    /// Simulates the next frame on `device`: plan, record every substep into one encoder, submit,
    /// wait once. When `ring` is given, the frame's particles are copied into it and mapped
    /// asynchronously; collect them with [`crate::readback::FrameRing::collect`].
    pub fn frame(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        ring: Option<&mut crate::readback::FrameRing>,
    ) -> Result<FrameStats, GpuError> {
        self.run_blocking(device, queue, ring, Self::begin_frame)
    }

    /// [`Self::frame`] and [`Self::step_by`]: `plan` plans the substeps (returning their count),
    /// then they are recorded with the frame's end (and the copy into `ring`), submitted, and
    /// waited for; the statistics carry the wall time.
    fn run_blocking(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        mut ring: Option<&mut crate::readback::FrameRing>,
        plan: impl FnOnce(&mut Self, &wgpu::Queue) -> Result<u32, GpuError>,
    ) -> Result<FrameStats, GpuError> {
        let start = Instant::now();
        self.check_no_frame_in_flight()?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let n = plan(self, queue)?;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("surge.frame"),
        });
        for _ in 0..n {
            self.step(&mut encoder);
        }
        self.end_frame(&mut encoder);
        if let Some(r) = ring.as_deref_mut() {
            let output = self.record_original_order(&mut encoder);
            // The live count is known after the frame (sinks): copy the bound, trim below.
            r.record_copy(
                &mut encoder,
                &output,
                u64::from(self.particle_bound()),
                self.frame + 1,
            );
        }
        queue.submit([encoder.finish()]);
        if let Some(r) = ring.as_deref_mut() {
            r.map();
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            self.off_clock = None;
            return Err(GpuError::Validation(e.to_string()));
        }
        let mut stats = self.finish_frame(device)?;
        if let Some(r) = ring {
            r.trim(self.frame, u64::from(self.particle_count));
        }
        stats.wall_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(stats)
    }

    /// Statistics of the initial state (frame 0).
    pub fn initial_stats(&self) -> FrameStats {
        FrameStats {
            frame: 0,
            time: 0.0,
            particles: u64::from(self.particle_count),
            max_speed: self.max_speed,
            ..Default::default()
        }
    }

    /// Copies the particles to the host (blocking; for tests and tools — frame output uses the ring),
    /// chunk by chunk, in the original order (particle i is the i-th particle given or seeded).
    pub fn read_particles(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> Result<(Vec<Vec3>, Vec<Vec3>), GpuError> {
        let (positions, velocities) = self.read_slots(device, queue)?;
        if !self.permuted {
            return Ok((positions, velocities));
        }
        let ids = self.read_ids(device, queue)?;
        let (mut x, mut v) = (positions.clone(), velocities.clone());
        for (slot, &id) in ids.iter().enumerate() {
            let Some(target) = x.get_mut(id as usize) else {
                return Err(GpuError::Readback {
                    buffer: "surge.particle_ids".into(),
                    reason: format!("slot {slot} names particle {id} of {}", ids.len()),
                });
            };
            *target = positions[slot];
            v[id as usize] = velocities[slot];
        }
        Ok((x, v))
    }

    /// Copies the particles to the host as they are stored (blocking; for tests and tools): slot
    /// by slot, in cell order after a reorder (the particle in slot i is [`Self::read_ids`]'s i-th).
    pub fn read_slots(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> Result<(Vec<Vec3>, Vec<Vec3>), GpuError> {
        let n = self.particle_count as usize;
        let to3 = |w: &[f32; 4]| Vec3::new(w[0], w[1], w[2]);
        let (mut positions, mut velocities) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for chunk in &self.particles.chunks {
            let live = self
                .particle_count
                .saturating_sub(chunk.first)
                .min(chunk.count) as usize;
            let p: Vec<[f32; 4]> = crate::transfer::read_named(
                device,
                queue,
                &chunk.positions,
                live,
                "particle positions",
            )?;
            let v: Vec<[f32; 4]> = crate::transfer::read_named(
                device,
                queue,
                &chunk.velocities,
                live,
                "particle velocities",
            )?;
            positions.extend(p.iter().map(to3));
            velocities.extend(v.iter().map(to3));
        }
        Ok((positions, velocities))
    }

    /// Copies [`Self::ids`] to the host (blocking; for tests and tools): the original index of the
    /// particle in each slot.
    pub fn read_ids(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> Result<Vec<u32>, GpuError> {
        crate::transfer::read_named(
            device,
            queue,
            &self.particles.ids,
            self.particle_count as usize,
            "particle ids",
        )
    }

    /// The particle chunks, in slot order: each holds the particles of its
    /// [`ParticleChunk::range`] of slots in its own `positions` and `velocities` buffers
    /// (`array<vec4<f32>>`, world metres with w = 1 and m/s with w = 0), usable as vertex or
    /// storage buffers. Draw one instanced/vertex draw per chunk (instances `0..chunk.count`).
    /// There is one chunk unless the particles outgrow the device's
    /// `max_storage_buffer_binding_size` or `max_buffer_size`.
    ///
    /// The buffers are the same for the life of the simulation (bind them once), but while
    /// particles are reordered ([`Self::reorders`], the default with one chunk) every substep
    /// moves the particles among the slots into cell order: slot i holds particle `ids[i]` of
    /// [`Self::ids`], not particle i. Drawing points needs no identity; an app that does (trails,
    /// per-particle colours, motion vectors) reads `ids`, or records
    /// [`Self::record_original_order`] and reads the buffers it returns.
    pub fn particles(&self) -> &[ParticleChunk] {
        &self.particles.chunks
    }

    /// `array<u32>`, one per slot (global index: slot `chunk.first + l` of chunk `chunk`): the
    /// original index of the particle stored there — its index in the positions given to
    /// [`Self::from_particles`] or seeded by [`Self::new`], which is its index in every frame
    /// file. A permutation of `0..particle_count`, the identity while nothing was reordered (always
    /// with several chunks). Usable as a storage or vertex buffer; changes every reordered substep.
    pub fn ids(&self) -> &wgpu::Buffer {
        &self.particles.ids
    }

    /// Records into `encoder` what puts the particles back into their original order on the GPU,
    /// and returns the chunks to read them from: after the substeps and before the reads, so that
    /// particle i of the returned buffers is the i-th particle given or seeded. While the particles
    /// are in their original order (nothing reordered yet, or several chunks) it records nothing
    /// and returns [`Self::particles`]; otherwise it scatters positions and velocities
    /// (`out[ids[p]] = x[p]`, disjoint writes) into the spare buffers and returns those as one
    /// chunk. The spare buffers are overwritten by the next substep's reorder. [`Self::frame`]
    /// uses this for the frame ring.
    pub fn record_original_order(
        &self,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Vec<FrameSource<'_>> {
        let chunks = || {
            self.particles
                .chunks
                .iter()
                .map(|c| FrameSource {
                    positions: &c.positions,
                    velocities: &c.velocities,
                    first: c.first,
                    count: c.count,
                })
                .collect()
        };
        if !self.permuted {
            return chunks();
        }
        let (Some(bind), Some(spare)) = (&self.bind.reorder, &self.particles.spare) else {
            return chunks();
        };
        self.pipelines.reorder.record_restore(encoder, bind);
        vec![FrameSource {
            positions: &spare.positions,
            velocities: &spare.velocities,
            first: 0,
            count: spare.count,
        }]
    }

    /// Every particle buffer: the chunks, the unsplit binning arrays (`cell_of`, `sorted`), the
    /// original ids and the reorder's spare set.
    #[cfg(feature = "testing")]
    pub fn particle_buffers(&self) -> &ParticleBuffers {
        &self.particles
    }

    /// Field buffers.
    #[cfg(feature = "testing")]
    pub fn field(&self) -> &FieldBuffers {
        &self.field
    }

    /// Scratch buffers (the last substep's pressure rhs and solver scalars, for tests and tools).
    #[cfg(feature = "testing")]
    pub fn scratch(&self) -> &ScratchBuffers {
        &self.scratch
    }

    /// The ghost-fluid surface's level set at the cell centres (m) as of the last substep, `None`
    /// without the ghost-fluid surface (for tests).
    #[cfg(feature = "testing")]
    pub fn ghost_phi(&self) -> Option<&wgpu::Buffer> {
        self.ghost.as_ref().map(|g| &g.bindings.phi)
    }

    /// The ghost-fluid surface's θ per face (u, then v, then w; 1 except between a fluid and an
    /// air cell) as of the last substep, `None` without the ghost-fluid surface (for tests).
    #[cfg(feature = "testing")]
    pub fn ghost_theta(&self) -> Option<&wgpu::Buffer> {
        self.ghost.as_ref().map(|g| &g.bindings.theta)
    }

    /// Live particles (as of the last finished frame).
    pub fn particle_count(&self) -> u32 {
        self.particle_count
    }

    /// An upper bound of the live particles at the end of the frame being recorded: the live
    /// count plus what the frame's emitters add (at most the capacity); the live count itself
    /// without emitters and sinks.
    pub fn particle_bound(&self) -> u32 {
        match &self.emit {
            Some(e) => e.frame_bound(self.particle_count),
            None => self.particle_count,
        }
    }

    /// Frames completed.
    pub fn frame_index(&self) -> u32 {
        self.frame
    }

    /// Simulated time, seconds.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Control from code between frames (after a frame ended, before the next begins): obstacle
    /// `index` (scene order) moves from where it is now to `position` (world metres, its local
    /// origin) and `rotation` (Euler angles, degrees, as in the scene file) over the next frame,
    /// and stays there: the CPU backend's `CpuSimulation::move_obstacle`, the same motion (two
    /// keyframes, `surge_core::ObstacleSet::move_to`). A scene whose obstacles were all at rest
    /// starts computing its solid every substep.
    pub fn move_obstacle(
        &mut self,
        device: &wgpu::Device,
        index: usize,
        position: [f64; 3],
        rotation: [f64; 3],
    ) -> Result<(), GpuError> {
        let count = self.scene.obstacles.len();
        let frame = 1.0 / self.scene.time.fps;
        let time = self.time;
        self.obstacles
            .as_mut()
            .and_then(|o| o.move_to(device, index, time, frame, position, rotation))
            .unwrap_or(Err(GpuError::NoObstacle { index, count }))
    }

    /// The scene's obstacles as the simulation moves them: their keyframes include the motion set
    /// from code ([`Self::move_obstacle`]), so `Obstacle::pose_at(t)` is where the solid is at t
    /// (for drawing them; empty without obstacles).
    pub fn obstacles(&self) -> &[surge_core::Obstacle] {
        self.obstacles.as_ref().map_or(&[], |o| &o.set.obstacles)
    }

    /// The grid.
    pub fn grid(&self) -> Grid {
        self.grid
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The pressure solver in use (the scene's, with `auto` resolved: MGPCG).
    pub fn pressure_solver(&self) -> PressureSolver {
        self.scene.solver.pressure.on_gpu()
    }
}

/// Pressure iterations the first frame records per substep, before any solve has been measured:
/// `max_iterations`, except for `mgpcg` (and `auto`, which is MGPCG here), which converges in ≤ 30
/// (the target of docs/ARCHITECTURE.md, "Targets", tested), so 64 leave twice that margin without
/// dispatching hundreds of idle V-cycles (about 47 dispatches each); a first frame that runs out
/// sends the next one back to `max_iterations` (see `plan_iterations`).
fn first_frame_iterations(solver: &surge_core::SolverSettings) -> u32 {
    match solver.pressure.on_gpu() {
        surge_core::PressureSolver::Mgpcg => solver.max_iterations.min(64),
        _ => solver.max_iterations,
    }
}
