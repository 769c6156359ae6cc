//! Pass 9: the pressure Poisson solve on the GPU by Jacobi, red-black SOR or Jacobi-preconditioned
//! CG (`shaders/pressure_control.wgsl`, `pressure_jacobi.wgsl`, `pressure_rbgs.wgsl`,
//! `pressure_pcg.wgsl`, `reduce.wgsl`; CPU twin `surge_cpu::pressure`).
//!
//! # The system
//! The matrix is never assembled: every kernel applies it on the fly from `field.cell_type`. Row c
//! of a fluid cell reads `Σ_{open n} (p_c − p_n) = b_c`: an air neighbour holds p = 0, a solid
//! neighbour or a domain wall (outside the grid) drops out, so the diagonal counts the non-solid
//! neighbours and fluid neighbours couple with weight 1 (`surge_cpu::pressure::PoissonSystem::
//! from_cell_types`). A fluid cell without a non-solid neighbour is no unknown (p = 0), as on the
//! CPU. The right-hand side is `scratch.rhs` (f32, scaled by the divergence pass so that p is in
//! Pa); the solution is `field.pressure` (f32, Pa; 0 on every cell that is not an unknown), which
//! also holds the warm start. Stopping rule (ALGORITHMS.md): `‖b − A·p‖∞ ≤ tolerance·‖b‖∞` over the
//! unknowns. The residual is evaluated in the difference form `Σ (p_c − p_n)`, whose terms are
//! exact in f32 where neighbours are close (Sterbenz), so the f32 solve reaches 1e-5 even in deep
//! tanks where p ≫ b.
//!
//! # Methods
//! - **Jacobi**: `p ← p + D⁻¹(b − A·p)`, ping-ponging `field.pressure` and `scratch.residual`.
//! - **RBGS**: red (`i + j + k` even) then black half-sweeps with SOR factor ω, in place (a colour
//!   reads only the other colour).
//! - **PCG**: CG preconditioned by the diagonal (Jacobi). The CPU's MIC(0) preconditioner needs
//!   two sequential triangular solves per iteration and stays on the CPU. Vectors:
//!   `scratch.residual` (r), `scratch.search` (s), `scratch.product` (A·s), `scratch.precond`
//!   (D⁻¹). At every check the true residual `b − A·p` replaces the recursive one (residual
//!   replacement), so f32 rounding cannot make CG stagnate above the tolerance or stop on a
//!   recursive residual that lies. A system with no Dirichlet row at all (a closed all-fluid box)
//!   is singular: as on the CPU, the mean of b over the unknowns is projected out and the returned
//!   p has zero mean. Unlike the CPU, the preconditioned residual is not re-projected every
//!   iteration (CG converges on a consistent singular system with any SPD preconditioner,
//!   Kaasschieter 1988); only b and the result are.
//!
//! # No CPU round trip
//! [`PressurePass::record`] records a fixed number of iterations. Every [`CHECK_INTERVAL`]
//! iterations the true residual's ∞-norm is reduced on the GPU and compared with the tolerance;
//! once it passes, `scalars[SCALAR_DONE]` is set and every later kernel returns at once, so the
//! rest of the recorded iterations cost only their (empty) dispatches. α and β are computed on the
//! GPU by single-workgroup kernels that also finish the reductions. The outcome is left in
//! `scratch.scalars` words 0..3 (`SCALAR_ITERATIONS`, `SCALAR_RESIDUAL`, `SCALAR_CONVERGED` of
//! `common.wgsl`) for the host to read once, asynchronously with the frame or with
//! [`read_report`] (a blocking readback, the only sync point, and not part of the solve).
//!
//! Iteration counts are those actually performed: a solve stops at the first check that passes, so
//! the count is a multiple of [`CHECK_INTERVAL`] (or the cap), up to K − 1 more than the CPU twin,
//! which checks every iteration.
//!
//! # Reductions
//! Deterministic multi-level trees: each producing kernel reduces its workgroup of 256 cells in
//! workgroup memory (fixed pairing) into `scratch.reduce_partials` level 1; while a level holds
//! more than 256 words, `reduce.wgsl` reduces it into the next; the last level (≤ 256 words) is
//! reduced by the single-workgroup kernel that consumes it. Sums are f32; maxima are taken on the
//! u32 bits of |x| (exact, order-free, and NaN above +inf so it cannot hide). Integer counts at
//! setup use u32 atomics (order-free). Results are bit-identical run to run on one adapter.
//!
//! # Solver scalars (`scratch.scalars`, u32/f32 words)
//! 0..=2 as in `common.wgsl`; word 3 (max divergence) is left alone; words 4..16 are this pass's,
//! see the `SCALAR_*` constants below.

use std::sync::atomic::{AtomicU32, Ordering};

use surge_core::PressureSolver;
use surge_core::gpu::WORKGROUP_SIZE;
use wgpu::util::DeviceExt;

use crate::GpuError;
use crate::buffers::{FieldBuffers, ScratchBuffers};
use crate::kernel::{Binding, ComputeKernel};
use crate::{shader, shader_source};

/// Iterations between two convergence checks on the GPU (even, so a Jacobi check always finds the
/// iterate in `field.pressure`).
pub const CHECK_INTERVAL: u32 = 8;

/// [`SolverUniform::method`] of Jacobi.
pub const METHOD_JACOBI: u32 = 0;
/// [`SolverUniform::method`] of red-black SOR.
pub const METHOD_RBGS: u32 = 1;
/// [`SolverUniform::method`] of Jacobi-preconditioned CG.
pub const METHOD_PCG: u32 = 2;

/// Scalar word: u32, 1 once the iteration stopped (converged, breakdown, NaN, or b = 0); every
/// kernel of the loop returns at once when it is set.
pub const SCALAR_DONE: u32 = 4;
/// Scalar word: f32, `‖b − mean‖∞` over the unknowns.
pub const SCALAR_BNORM: u32 = 5;
/// Scalar word: f32, mean of b over the unknowns that a singular PCG solve projects out (else 0).
pub const SCALAR_B_MEAN: u32 = 6;
/// Scalar word: f32, CG's ρ = z·r.
pub const SCALAR_RHO: u32 = 7;
/// Scalar word: f32, CG's α.
pub const SCALAR_ALPHA: u32 = 8;
/// Scalar word: f32, CG's β.
pub const SCALAR_BETA: u32 = 9;
/// Scalar word: u32, 1 when some unknown has an air neighbour (a Dirichlet row).
pub const SCALAR_OPEN: u32 = 10;
/// Scalar word: u32, the number of unknowns.
pub const SCALAR_UNKNOWNS: u32 = 11;
/// Scalar word: u32, 1 for a singular PCG solve (no Dirichlet row).
pub const SCALAR_SINGULAR: u32 = 12;
/// Scalar word: f32, the mean removed from the solution of a singular solve.
pub const SCALAR_X_MEAN: u32 = 13;
/// Words 4.. of `scratch.scalars` this pass owns (cleared at the start of every solve).
const OWN_WORDS: u64 = 12;

/// The solver's uniform block (`Solver` in the pressure shaders), written by
/// [`PressurePass::set_solver`].
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SolverUniform {
    /// Relative residual `‖b − A·p‖∞ / ‖b‖∞` to reach.
    pub tolerance: f32,
    /// SOR factor of RBGS (ignored by the others).
    pub omega: f32,
    /// [`METHOD_JACOBI`], [`METHOD_RBGS`] or [`METHOD_PCG`].
    pub method: u32,
    /// Unused; keeps the block 16 bytes.
    pub reserved: u32,
}

impl Default for SolverUniform {
    /// PCG to 1e-5, ω = 1.
    fn default() -> Self {
        Self {
            tolerance: 1e-5,
            omega: 1.0,
            method: METHOD_PCG,
            reserved: 0,
        }
    }
}

/// The default SOR factor `2/(1 + sin(π/n))`, n the largest dimension (as the CPU twin's
/// `rbgs::default_omega`); scenes may override it with `solver.sor_omega`.
pub fn default_omega(dims: [usize; 3]) -> f32 {
    let n = dims.iter().copied().max().unwrap_or(1).max(2) as f64;
    (2.0 / (1.0 + (std::f64::consts::PI / n).sin())) as f32
}

/// What a solve reports (`scratch.scalars` words 0..=2).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PressureReport {
    /// Iterations performed (sweeps for Jacobi/RBGS, CG iterations for PCG).
    pub iterations: u32,
    /// Relative residual `‖b − A·p‖∞ / ‖b‖∞` of the returned p (0 when b = 0; NaN or inf if the
    /// solve blew up).
    pub residual: f32,
    /// Whether `residual ≤ tolerance`.
    pub converged: bool,
}

/// Bindings of `reduce.wgsl`: level uniform, params, partials.
const REDUCE: [Binding; 3] = [Binding::Uniform, Binding::Uniform, Binding::ReadWrite];
/// Bindings of `pressure_control.wgsl`: params, solver, cell type, rhs, x (read), partials,
/// scalars, y (written), status.
const CONTROL: [Binding; 9] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
];
/// Bindings of `pressure_jacobi.wgsl`: params, cell type, rhs, src, dst, scalars.
const JACOBI: [Binding; 6] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
];
/// Bindings of `pressure_rbgs.wgsl`: params, solver, cell type, rhs, pressure, scalars.
const RBGS: [Binding; 6] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
];
/// Bindings of `pressure_pcg.wgsl`: params, cell type, x, r, s, q, D⁻¹, partials, scalars.
const PCG: [Binding; 9] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
];

/// Levels of `reduce.wgsl` a reduction may need beyond the first: level 1 has ceil(cells/256)
/// words; levels 1 and 2 reduced bring any u32 cell count to ≤ 256 words.
const REDUCE_LEVELS: usize = 2;

/// Pipelines of `reduce.wgsl`.
#[derive(Debug)]
struct Reduce {
    sum: ComputeKernel,
    max: ComputeKernel,
}

/// Pipelines of `pressure_control.wgsl`.
#[derive(Debug)]
struct Control {
    prepare: ComputeKernel,
    begin_mean: ComputeKernel,
    rhs_norm: ComputeKernel,
    begin: ComputeKernel,
    residual_norm: ComputeKernel,
    residual_replace: ComputeKernel,
    check: ComputeKernel,
    finish: ComputeKernel,
    finalize_copy: ComputeKernel,
    finalize: ComputeKernel,
    x_sum: ComputeKernel,
    x_mean: ComputeKernel,
}

/// Pipelines of `pressure_pcg.wgsl`.
#[derive(Debug)]
struct Pcg {
    diagonal: ComputeKernel,
    rho: ComputeKernel,
    restart: ComputeKernel,
    beta: ComputeKernel,
    direction: ComputeKernel,
    matvec: ComputeKernel,
    alpha: ComputeKernel,
    update: ComputeKernel,
    update_x: ComputeKernel,
}

/// Pipelines of the pressure solve (all three methods) and the solver uniform they read: the
/// method, tolerance and ω are settings of the pass ([`Self::set_solver`]), shared by every buffer
/// set bound with it.
#[derive(Debug)]
pub struct PressurePass {
    /// The solver uniform every bind group of this pass reads.
    solver: wgpu::Buffer,
    /// Host copy of the uniform's method, tolerance and ω (f32 bits): `record` needs the method.
    method: AtomicU32,
    tolerance: AtomicU32,
    omega: AtomicU32,
    reduce: Reduce,
    control: Control,
    jacobi: ComputeKernel,
    rbgs_red: ComputeKernel,
    rbgs_black: ComputeKernel,
    pcg: Pcg,
}

/// Bind groups of one buffer set, built once by [`PressurePass::bind`]. Every entry point of one
/// shader file shares that file's layout (group-equivalent in WebGPU's terms), so one bind group
/// serves them all.
#[derive(Debug)]
pub struct PressureBindings {
    scalars: wgpu::Buffer,
    reduce: Vec<wgpu::BindGroup>,
    /// x = pressure (read), y = scratch.residual (written): residual norms and PCG's replacement.
    control_read_p: wgpu::BindGroup,
    /// x = scratch.residual (read), y = pressure (written): setup, Jacobi's copy, clean-up.
    control_write_p: wgpu::BindGroup,
    /// Jacobi: pressure → residual, then residual → pressure.
    jacobi: [wgpu::BindGroup; 2],
    rbgs: wgpu::BindGroup,
    pcg: wgpu::BindGroup,
}

impl PressurePass {
    /// Selects the method and writes the solver uniform (before recording: the write lands at the
    /// next submit, ahead of the recorded solve). `tolerance` is the relative residual
    /// `‖b − A·p‖∞ / ‖b‖∞` to reach; `omega` RBGS's SOR factor (see [`default_omega`]).
    pub fn set_solver(
        &self,
        queue: &wgpu::Queue,
        method: PressureSolver,
        tolerance: f32,
        omega: f32,
    ) {
        let settings = SolverUniform {
            tolerance,
            omega,
            method: match method {
                PressureSolver::Jacobi => METHOD_JACOBI,
                PressureSolver::Rbgs => METHOD_RBGS,
                PressureSolver::Pcg => METHOD_PCG,
            },
            reserved: 0,
        };
        self.method.store(settings.method, Ordering::Relaxed);
        self.tolerance.store(tolerance.to_bits(), Ordering::Relaxed);
        self.omega.store(omega.to_bits(), Ordering::Relaxed);
        queue.write_buffer(&self.solver, 0, bytemuck::bytes_of(&settings));
    }

    /// The settings last written by [`Self::set_solver`] (PCG to 1e-5, ω = 1 before that).
    pub fn settings(&self) -> SolverUniform {
        SolverUniform {
            tolerance: f32::from_bits(self.tolerance.load(Ordering::Relaxed)),
            omega: f32::from_bits(self.omega.load(Ordering::Relaxed)),
            method: self.method.load(Ordering::Relaxed),
            reserved: 0,
        }
    }

    /// Compiles the pass (all three methods).
    pub fn new(device: &wgpu::Device) -> Self {
        let reduce = shader::module(device, "reduce", shader_source!("reduce.wgsl"));
        let r = |entry| ComputeKernel::new(device, &reduce, "reduce", entry, &REDUCE);
        let control = shader::module(
            device,
            "pressure_control",
            shader_source!("pressure_control.wgsl"),
        );
        let c = |entry| ComputeKernel::new(device, &control, "pressure_control", entry, &CONTROL);
        let jacobi = shader::module(
            device,
            "pressure_jacobi",
            shader_source!("pressure_jacobi.wgsl"),
        );
        let rbgs = shader::module(
            device,
            "pressure_rbgs",
            shader_source!("pressure_rbgs.wgsl"),
        );
        let pcg = shader::module(device, "pressure_pcg", shader_source!("pressure_pcg.wgsl"));
        let p = |entry| ComputeKernel::new(device, &pcg, "pressure_pcg", entry, &PCG);
        let settings = SolverUniform::default();
        Self {
            solver: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("surge.pressure_solver"),
                contents: bytemuck::bytes_of(&settings),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            }),
            method: AtomicU32::new(settings.method),
            tolerance: AtomicU32::new(settings.tolerance.to_bits()),
            omega: AtomicU32::new(settings.omega.to_bits()),
            reduce: Reduce {
                sum: r("reduce_sum"),
                max: r("reduce_max"),
            },
            control: Control {
                prepare: c("prepare"),
                begin_mean: c("begin_mean"),
                rhs_norm: c("rhs_norm"),
                begin: c("begin"),
                residual_norm: c("residual_norm"),
                residual_replace: c("residual_replace"),
                check: c("check"),
                finish: c("finish"),
                finalize_copy: c("finalize_copy"),
                finalize: c("finalize"),
                x_sum: c("x_sum"),
                x_mean: c("x_mean"),
            },
            jacobi: ComputeKernel::new(device, &jacobi, "pressure_jacobi", "sweep", &JACOBI),
            rbgs_red: ComputeKernel::new(device, &rbgs, "pressure_rbgs", "red", &RBGS),
            rbgs_black: ComputeKernel::new(device, &rbgs, "pressure_rbgs", "black", &RBGS),
            pcg: Pcg {
                diagonal: p("diagonal"),
                rho: p("rho"),
                restart: p("restart"),
                beta: p("beta"),
                direction: p("direction"),
                matvec: p("matvec"),
                alpha: p("alpha"),
                update: p("update"),
                update_x: p("update_x"),
            },
        }
    }

    /// Binds the params uniform (dims), `field.cell_type` (read), `field.pressure` (warm start in,
    /// solution out), `scratch.rhs` (read) and the solver work buffers `scratch.residual`,
    /// `search`, `product`, `precond`, `reduce_partials`, `scalars` (words 0..=2 and 4..16) and
    /// `status` (`STATUS_NAN_PRESSURE`), and the pass's solver uniform. Nothing needs clearing
    /// first.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
    ) -> PressureBindings {
        let solver = &self.solver;
        let reduce = (1..=REDUCE_LEVELS as u32)
            .map(|level| {
                let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("surge.reduce_level"),
                    contents: bytemuck::bytes_of(&[level, 0, 0, 0]),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                self.reduce
                    .sum
                    .bind(device, &[&uniform, params, &scratch.reduce_partials])
            })
            .collect();
        let control = |x: &wgpu::Buffer, y: &wgpu::Buffer| {
            self.control.prepare.bind(
                device,
                &[
                    params,
                    solver,
                    &field.cell_type,
                    &scratch.rhs,
                    x,
                    &scratch.reduce_partials,
                    &scratch.scalars,
                    y,
                    &scratch.status,
                ],
            )
        };
        let control_read_p = control(&field.pressure, &scratch.residual);
        let control_write_p = control(&scratch.residual, &field.pressure);
        let jacobi = |src: &wgpu::Buffer, dst: &wgpu::Buffer| {
            self.jacobi.bind(
                device,
                &[
                    params,
                    &field.cell_type,
                    &scratch.rhs,
                    src,
                    dst,
                    &scratch.scalars,
                ],
            )
        };
        let jacobi = [
            jacobi(&field.pressure, &scratch.residual),
            jacobi(&scratch.residual, &field.pressure),
        ];
        let rbgs = self.rbgs_red.bind(
            device,
            &[
                params,
                solver,
                &field.cell_type,
                &scratch.rhs,
                &field.pressure,
                &scratch.scalars,
            ],
        );
        let pcg = self.pcg.matvec.bind(
            device,
            &[
                params,
                &field.cell_type,
                &field.pressure,
                &scratch.residual,
                &scratch.search,
                &scratch.product,
                &scratch.precond,
                &scratch.reduce_partials,
                &scratch.scalars,
            ],
        );
        PressureBindings {
            scalars: scratch.scalars.clone(),
            reduce,
            control_read_p,
            control_write_p,
            jacobi,
            rbgs,
            pcg,
        }
    }

    /// Records a whole solve of the method last set with [`Self::set_solver`] into
    /// `encoder`: setup, `max_iterations` iterations (checked on the GPU every
    /// [`CHECK_INTERVAL`], idle once converged), and the final report into `scratch.scalars`
    /// (read it with [`read_report`], or asynchronously with the frame). `cells` must be the cell
    /// count of the params block. No CPU round trip: nothing here waits for the GPU.
    ///
    /// Writes `field.pressure` (the solution; 0 where not an unknown), the solver work buffers and
    /// scalar words 0..=2 and 4..16; ORs `STATUS_NAN_PRESSURE` into `scratch.status` when the
    /// solve produced a NaN or inf. Reads `scratch.rhs` and `field.cell_type` only.
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bindings: &PressureBindings,
        max_iterations: u32,
        cells: u32,
    ) {
        self.record_setup(encoder, bindings, cells);
        match self.method.load(Ordering::Relaxed) {
            METHOD_JACOBI => self.record_jacobi(encoder, bindings, max_iterations, cells),
            METHOD_RBGS => self.record_rbgs(encoder, bindings, max_iterations, cells),
            _ => self.record_pcg(encoder, bindings, max_iterations, cells),
        }
    }

    /// Clears the scalars, zeroes p off the unknowns, detects a singular system, and computes
    /// `‖b − mean‖∞` (b = 0 ends the solve right there).
    fn record_setup(&self, encoder: &mut wgpu::CommandEncoder, b: &PressureBindings, cells: u32) {
        // Words 0..=2 (report) and this pass's words; word 3 belongs to the projection.
        encoder.clear_buffer(&b.scalars, 0, Some(12));
        encoder.clear_buffer(&b.scalars, 16, Some(OWN_WORDS * 4));
        let c = &self.control;
        c.prepare.record(encoder, &b.control_write_p, cells);
        self.record_levels(encoder, b, false, cells);
        c.begin_mean
            .record(encoder, &b.control_read_p, WORKGROUP_SIZE);
        c.rhs_norm.record(encoder, &b.control_read_p, cells);
        self.record_levels(encoder, b, true, cells);
        c.begin.record(encoder, &b.control_read_p, WORKGROUP_SIZE);
    }

    /// The middle levels of a tree reduction over `cells` values (none up to 65536 cells).
    fn record_levels(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        b: &PressureBindings,
        max: bool,
        cells: u32,
    ) {
        let kernel = if max {
            &self.reduce.max
        } else {
            &self.reduce.sum
        };
        let mut size = cells.div_ceil(WORKGROUP_SIZE);
        let mut level = 0;
        while size > WORKGROUP_SIZE && level < b.reduce.len() {
            kernel.record(encoder, &b.reduce[level], size);
            size = size.div_ceil(WORKGROUP_SIZE);
            level += 1;
        }
    }

    /// The true residual of p, its norm reduced, and `kernel` (check or finish) reading it.
    fn record_residual(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        b: &PressureBindings,
        then: &ComputeKernel,
        cells: u32,
    ) {
        self.control
            .residual_norm
            .record(encoder, &b.control_read_p, cells);
        self.record_levels(encoder, b, true, cells);
        then.record(encoder, &b.control_read_p, WORKGROUP_SIZE);
    }

    fn record_jacobi(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        b: &PressureBindings,
        max_iterations: u32,
        cells: u32,
    ) {
        for t in 0..max_iterations {
            // Iterate t is in `pressure` for even t (CHECK_INTERVAL is even).
            if t % CHECK_INTERVAL == 0 {
                self.record_residual(encoder, b, &self.control.check, cells);
            }
            self.jacobi
                .record(encoder, &b.jacobi[(t % 2) as usize], cells);
        }
        if max_iterations % 2 == 1 {
            self.control
                .finalize_copy
                .record(encoder, &b.control_write_p, cells);
        }
        self.record_finish(encoder, b, cells);
    }

    fn record_rbgs(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        b: &PressureBindings,
        max_iterations: u32,
        cells: u32,
    ) {
        for t in 0..max_iterations {
            if t % CHECK_INTERVAL == 0 {
                self.record_residual(encoder, b, &self.control.check, cells);
            }
            // One colour needs ny·nz·ceil(nx/2) ≤ cells threads; the rest return at once.
            self.rbgs_red.record(encoder, &b.rbgs, cells);
            self.rbgs_black.record(encoder, &b.rbgs, cells);
        }
        self.record_finish(encoder, b, cells);
    }

    fn record_pcg(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        b: &PressureBindings,
        max_iterations: u32,
        cells: u32,
    ) {
        let (c, p) = (&self.control, &self.pcg);
        let one = WORKGROUP_SIZE;
        p.diagonal.record(encoder, &b.pcg, cells);
        // Start (and every check): r = b − A·x, its norm checked; ρ = z·r; s = z (after a start)
        // or z + β·s.
        let fresh_residual = |encoder: &mut wgpu::CommandEncoder| {
            c.residual_replace.record(encoder, &b.control_read_p, cells);
            self.record_levels(encoder, b, true, cells);
            c.check.record(encoder, &b.control_read_p, one);
            p.rho.record(encoder, &b.pcg, cells);
            self.record_levels(encoder, b, false, cells);
        };
        fresh_residual(encoder);
        p.restart.record(encoder, &b.pcg, one);
        p.direction.record(encoder, &b.pcg, cells);
        for t in 1..=max_iterations {
            p.matvec.record(encoder, &b.pcg, cells);
            self.record_levels(encoder, b, false, cells);
            p.alpha.record(encoder, &b.pcg, one);
            if t == max_iterations {
                // The final report computes the true residual of x.
                p.update_x.record(encoder, &b.pcg, cells);
                break;
            }
            if t % CHECK_INTERVAL == 0 {
                p.update_x.record(encoder, &b.pcg, cells);
                fresh_residual(encoder);
            } else {
                p.update.record(encoder, &b.pcg, cells);
                self.record_levels(encoder, b, false, cells);
            }
            p.beta.record(encoder, &b.pcg, one);
            p.direction.record(encoder, &b.pcg, cells);
        }
        c.x_sum.record(encoder, &b.control_read_p, cells);
        self.record_levels(encoder, b, false, cells);
        c.x_mean.record(encoder, &b.control_read_p, one);
        self.record_finish(encoder, b, cells);
    }

    /// Clean-up of p (b = 0, singular mean) and, unless a check already accepted it, the true
    /// residual of the result into the report.
    fn record_finish(&self, encoder: &mut wgpu::CommandEncoder, b: &PressureBindings, cells: u32) {
        self.control
            .finalize
            .record(encoder, &b.control_write_p, cells);
        self.record_residual(encoder, b, &self.control.finish, cells);
    }
}

/// Reads the report of the last recorded solve (`scratch.scalars` words 0..=2), waiting for the
/// GPU: a sync point for tests and tools; the simulation reads these words with its frame's
/// asynchronous readback instead.
pub fn read_report(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    scratch: &ScratchBuffers,
) -> Result<PressureReport, GpuError> {
    let words: Vec<u32> = crate::testing::read(device, queue, &scratch.scalars, 3)?;
    Ok(PressureReport {
        iterations: words[0],
        residual: f32::from_bits(words[1]),
        converged: words[2] != 0,
    })
}
