//! Pass 9: the pressure Poisson solve on the GPU by Jacobi, red-black SOR, Jacobi-preconditioned
//! CG or multigrid-preconditioned CG (`shaders/pressure_control.wgsl`, `pressure_jacobi.wgsl`,
//! `pressure_rbgs.wgsl`, `pressure_pcg.wgsl`, `pressure_mg.wgsl`, `reduce.wgsl`; CPU twin
//! `surge_cpu::pressure`).
//!
//! # The system
//! The matrix is never assembled: every kernel applies it on the fly from `field.cell_type`. Row c
//! of a fluid cell reads `Σ_{open n} (p_c − p_n) = b_c`: an air neighbour holds p = 0, a solid
//! neighbour or a domain wall (outside the grid) drops out, so the diagonal counts the non-solid
//! neighbours and fluid neighbours couple with weight 1 (`surge_cpu::pressure::PoissonSystem::
//! from_cell_types`). A fluid cell without a non-solid neighbour is no unknown (p = 0), as on the
//! CPU. The right-hand side is `scratch.rhs` (f32, scaled by the divergence pass so that p is in
//! Pa); the solution is `field.pressure` (f32, Pa; 0 on every cell that is not an unknown), which
//! also holds the warm start. Stopping rule (docs/NUMERICS.md, "Pressure projection"): `‖b − A·p‖∞
//! ≤ tolerance·‖b‖∞` over the unknowns. The residual is evaluated in the difference form `Σ (p_c −
//! p_n)`, whose terms are exact in f32 where neighbours are close (Sterbenz): evaluating `diag·p_c
//! − Σ p_n` instead would add rounding of order ε·diag·max|p|, which in a deep tank (max|p| ≫ ‖b‖∞)
//! is above 1e-5·‖b‖∞.
//!
//! # Precision: a double-float iterate, the f32 floor, and stalling
//! The returned p is f32, and rounding even the exact solution to f32 leaves a relative residual
//! of about `ulp(max|p|)/‖b‖∞` (the *f32 floor*), which grows with `max|p|/‖b‖∞`: linearly with
//! the depth for hydrostatic pressure (b = ρgΔx in the bottom row): 6.2e-7, 1.2e-6, 2.5e-6 and
//! 5.0e-6 for columns 8, 16, 32 and 64 cells deep. Plain f32 updates `p += δ` lose δ's low bits
//! every iteration and stall an order of magnitude above that floor (PCG on the 64-deep column:
//! 6.0e-5). So every method carries its iterate as an unevaluated sum hi + lo of two f32
//! (hi = `field.pressure`, lo = `scratch.precond`; Jacobi's second copy is `scratch.residual` +
//! `scratch.search`), updated with error-free sums (TwoSum), with residuals in difference form.
//! The iterates then follow the f64 CPU twin's to within an ulp, hi tends to the f32 nearest the
//! exact solution, and the checks test the residual of hi, which is what the host gets.
//! Measured (lavapipe), PCG on those columns: converged in 32, 48, 80 and 136 iterations, the last
//! at the floor (4.98e-6); RBGS converged in about the CPU's iterations up to 32 deep, and lags
//! at 64 (the residual of hi needs the iterate well below the floor).
//!
//! Error-free sums only work if the compiler keeps `(a + b) − a` as written; Mesa's optimiser
//! (and others') simplify float ops not marked exact, which WGSL cannot mark. The shaders therefore
//! OR a uniform zero ([`SolverUniform::zero`]) into the bits of the intermediate sums, which no
//! compiler can see through. If a compiler defeated even that, the result would be that of plain
//! f32 updates, not wrong.
//!
//! # Stopping at the f32 floor (the GPU's refinement of the stopping rule)
//! Where the floor exceeds the tolerance the rule cannot be met in f32, and that is common: not
//! only in very deep columns, but in any deep, nearly still liquid whose pressure varies along the
//! rows too. The sloshing tank of docs/NUMERICS.md, "Validation cases", case 3 (96×72×2 cells, 48
//! deep, released from rest: max|p| ≈ 508 Pa, ‖b‖∞ ≈ 10 Pa) has a floor of 0.9–1.4e-5 (the residual
//! of the exact solution rounded to f32, measured by `gpu_still`'s report). Without a floor-aware
//! rule every such solve ran until the stall detector below gave up: MGPCG 1432 iterations in its
//! first 12 substeps, nearly all of them reported not converged, against the CPU twin's 62.
//!
//! So a row whose residual exceeds `tolerance·‖b‖∞` is still accepted when it lies within its own
//! f32 floor. Rounding the exact solution p* to f32 moves every p by at most half its ulp, which
//! leaves a residual in row c of at most `F_c = ½ Σ_{open n} w_n·(ulp(p_c) + ulp(p_n))` (an air
//! neighbour holds p = 0 exactly; w the face weight, 1 without obstacles), and evaluating the
//! residual in f32 adds at most `E_c = 4ε·(|b_c| + Σ |w_n·(p_c − p_n)|)`. No f32 vector can be
//! promised a smaller residual in that row. Each residual pass (`floor_of` in
//! `pressure_control.wgsl`, from the iterate hi itself) flags a row with
//! `|r_c| > max(tolerance·‖b‖∞, F_c + E_c)`, and a check stops the solve as converged when no row
//! is flagged: [`CONVERGED_TOLERANCE`] when `‖r‖∞ ≤ tolerance·‖b‖∞` (the rule of docs/NUMERICS.md,
//! "Pressure projection", unchanged wherever it can be met), else [`CONVERGED_FLOOR`]
//! ([`PressureReport::at_floor`]), the reported residual then being above the tolerance by at most
//! the floor. Physically: a residual of `F_c` in Pa-scaled units leaves the divergence
//! `Δt/(ρΔx²)·F_c`, which is what storing the returned p in f32 leaves anyway (each face's pressure
//! difference is rounded by up to the same half-ulps), so iterating on cannot improve the projected
//! velocity.
//!
//! The rule admits no more error than the tolerance rule does with the same method in f64
//! (measured on the sloshing tank, `gpu_still`, in ulps of max|p*| against p* solved to 1e-13):
//! MGPCG stops in one check (8 iterations; CPU MGPCG 4–7) at 0.5 ulp, i.e. at the exact solution
//! rounded, where f64 MGPCG stopped by the tolerance leaves 0.3–2.9 ulp; PCG stops at 33–75 ulp
//! where f64 diagonal PCG at 1e-5 leaves 33–189 (CG leaves the smooth error modes of a residual
//! rule, whichever floor stops it).
//!
//! A safety net stays: when no check set a new smallest residual for [`STALL_CHECKS`] checks and
//! some row is still above its allowance, the solve is declared stalled: the iteration stops, and
//! the report says not converged, with the residual reached.
//!
//! # Methods
//! - **Jacobi**: `p ← p + D⁻¹(b − A·p)`, ping-ponging (`field.pressure`, `scratch.precond`) and
//!   (`scratch.residual`, `scratch.search`).
//! - **RBGS**: red (`i + j + k` even) then black half-sweeps with SOR factor ω, in place (a colour
//!   reads only the other colour).
//! - **PCG**: CG preconditioned by the diagonal (Jacobi). The CPU's MIC(0) preconditioner needs
//!   two sequential triangular solves per iteration and stays on the CPU. Vectors:
//!   `scratch.residual` (r), `scratch.search` (s), `scratch.product` (A·s), `scratch.precond`
//!   (the iterate's lo part; D⁻¹ is counted from the cell types where needed). At every check the
//!   true residual `b − A·(hi + lo)` replaces the recursive one (residual replacement), so CG never
//!   stops on a recursive residual that has drifted from the true one. A system with no Dirichlet row at all (a closed all-fluid box)
//!   is singular: as on the CPU, the mean of b over the unknowns is projected out and the returned
//!   p has zero mean. Unlike the CPU, the preconditioned residual is not re-projected every
//!   iteration (CG converges on a consistent singular system with any SPD preconditioner,
//!   Kaasschieter 1988); only b and the result are.
//! - **MGPCG**: the same CG loop, preconditioned by one geometric multigrid V-cycle from z = 0
//!   (`pressure_mg.wgsl`; CPU twin `surge_cpu::pressure::mgpcg`, whose hierarchy it copies:
//!   piecewise-constant prolongation, restriction 2·Pᵀ, Galerkin coarse matrices, classes
//!   unknown/Dirichlet/Neumann per level, coarse n = ceil(n/2), RBGS smoothing over-relaxed by
//!   1.15, 2 sweeps red→black before and 2 black→red after the coarse correction). The hierarchy
//!   (`scratch.multigrid`: a matrix row per cell and level, packed into one u32 a cell on the
//!   fine level, four f32 on the coarse ones; x and b per coarse level) is built on the GPU from
//!   the cell types at the start of every solve, 1 + 2·L dispatches for L coarse levels (one more
//!   with the ghost-fluid surface: its [`FineHook`] adds the ghost diagonal to the fine rows
//!   before the coarsening, `passes::ghost`). z lives in `scratch.product` between CG's update
//!   and its next A·s.
//!
//!   The levels halve down to at most 256 cells ([`crate::buffers::multigrid_levels`]: 32³ has 3
//!   coarse levels down to 4³, 64×33×32 3 down to 8×5×4, 64³ 4 down to 4³). That coarsest level
//!   is not factored as on the CPU but solved approximately by one workgroup in workgroup memory
//!   with [`COARSEST_SWEEPS`] red→black sweeps then as many black→red from zero: a palindrome of
//!   self-adjoint half-sweeps, so the V-cycle stays one fixed symmetric positive definite
//!   operator (which CG needs). Measured on lavapipe (random b to 1e-5, iterations found by
//!   capping): 6 on the 32³ and 64×33×32 tanks and 7 on 64³, as the CPU's exact coarsest solve;
//!   with 4 sweeps 7 and 8. Reported counts are whole checks: 8 for all of these. The V-cycle
//!   costs `10·L + 1` dispatches (see [`PressurePass::record`]), all indirect: zero workgroups
//!   once the solve stopped (and each kernel still returns at once when `SCALAR_DONE` is set).
//!
//!   On a singular system (no Dirichlet row) the V-cycle is only semi-definite and amplifies the
//!   constant that rounding leaves in r, so, as on the CPU and unlike PCG, z loses its mean every
//!   iteration (measured without: converged to 1.6e-6 in 4 iterations, then diverged to 0.24).
//!   Unlike PCG, MGPCG also restarts (β = 0) at every residual replacement: its recursive residual
//!   drops far below the true one within a few iterations, and β = ρ_new/ρ_old would then let the
//!   stale direction swamp the new z (measured: the iterate froze at 3× the f32 floor).
//!
//! # No CPU round trip (sync points: none inside the solve)
//! [`PressurePass::record`] records a fixed number of iterations. Every [`CHECK_INTERVAL`]
//! iterations the true residual's ∞-norm is reduced on the GPU and compared with the tolerance;
//! once it passes (or the solve stalls), `scalars[SCALAR_DONE]` is set, every later kernel
//! returns at once, and the gates (next section) turn the rest of the recorded iterations into
//! zero-workgroup dispatches. α
//! and β are computed on the GPU by single-workgroup kernels that also finish the reductions. The
//! outcome is left in `scratch.scalars` words 0..=2 (`SCALAR_ITERATIONS`, `SCALAR_RESIDUAL`,
//! `SCALAR_CONVERGED` of `common.wgsl`) for the host to read once, asynchronously with the frame,
//! or with [`read_report`]: a blocking readback for tests and tools, the only sync point this
//! module has, and outside the solve.
//!
//! # No idle dispatches: indirect dispatch and the gate
//! The setup (`prepare` … `begin`, and MGPCG's hierarchy, `1 + 2·L`) is dispatched directly.
//! Every later kernel is dispatched with `dispatch_workgroups_indirect` from an entry of the
//! bindings' argument buffer (`INDIRECT | STORAGE`): one entry of (x, y, z) workgroups per thread
//! count the solve dispatches (the cells, one workgroup, the middle reduction levels, each
//! multigrid level) and per condition ([`COND_ITERATING`]: not stopped; [`COND_SINGULAR_ITERATING`]
//! and [`COND_SINGULAR`]: the means a singular system removes; [`COND_FINALIZE`]: the clean-up of
//! p has work; [`COND_UNCONVERGED`]: no check accepted the solve, so the final report computes the
//! residual). A gate (`pressure_gate.wgsl`, one workgroup, dispatched directly because it writes
//! the buffer the others are dispatched from; a dispatch may not use one buffer both ways) runs
//! after the setup, which is where every solve gets its full counts, and after every check: it
//! writes each entry's full count where its condition holds and zero where it does not. So once a
//! check stops the solve, the rest of the recorded iterations, and the final report of a solve a
//! check accepted, launch no workgroups; and MGPCG's mean of z, which only a singular system
//! needs, launches none in any other. wgpu orders the dispatches of a pass (a gate's writes are
//! visible to the indirect reads after it: usage scopes are per dispatch). The kernels still
//! test their flags, so the results are bit for bit those of direct dispatches that return at
//! once. A breakdown between two checks (α's `s·q ≤ 0`) stops the solve there; the rest of that
//! segment still launches and returns at once, up to the next gate.
//!
//! Devices created with `wgpu::InstanceFlags::VALIDATION_INDIRECT_CALL` (wgpu's default) add one
//! single-workgroup validation dispatch of their own before each indirect dispatch, which clamps
//! the arguments to the device's limits; the gate writes only zeros or counts the host computed
//! within those limits (`crate::kernel::workgroups`), so Surge's own devices are created without
//! it and [`crate::instance_flags`] gives an app the flags for its own (on lavapipe the check made
//! a substep of the default scene 8.5 times slower and its resident memory 6 times larger).
//!
//! What an empty dispatch still costs is its recording (about 1 µs of CPU each to record and
//! validate), so the host records a cap near what the solves need (twice the last frame's
//! largest count plus 16, raised when a solve hits it) rather than a scene's `max_iterations` of
//! 1000 every substep. PCG records 5 dispatches per iteration (plus one reduction level per dot
//! product beyond 65536 cells), MGPCG 8 plus its V-cycle's `10·L + 1` (39 at 32³, 49 at 64³) and
//! the 2 of z's mean, RBGS 2, Jacobi 1, and each check 3 and its gate 1.
//!
//! The gates also count, into two words after the entries that add up over a frame, the indirect
//! dispatches they left open (from the host's [`GatePlan`] of the recording, written by
//! [`PressurePass::write_plan`]) and the gates that changed an entry; the simulation copies them
//! into every substep's row of the frame block (`crate::GpuSimulation::dispatch_counts`).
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
//! 0..=2 as in `common.wgsl`; word 3 (max divergence) is left alone; words 4..=17 are this pass's,
//! see the `SCALAR_*` constants below.

use std::sync::atomic::{AtomicU32, Ordering};

use surge_core::PressureSolver;
use surge_core::gpu::WORKGROUP_SIZE;

use crate::GpuError;
use crate::buffers::{FieldBuffers, ScratchBuffers};
use crate::kernel::{Binding, ComputeKernel};
use crate::timestamps::Encoder;
use super::krylov::{REDUCE_LEVELS, gate_table, level_uniform, middle_levels};
use crate::pass_module;

/// Iterations between two convergence checks on the GPU (even, so a Jacobi check always finds the
/// iterate in `field.pressure`).
pub const CHECK_INTERVAL: u32 = 8;

/// [`SolverUniform::method`] of Jacobi.
pub const METHOD_JACOBI: u32 = 0;
/// [`SolverUniform::method`] of red-black SOR.
pub const METHOD_RBGS: u32 = 1;
/// [`SolverUniform::method`] of Jacobi-preconditioned CG.
pub const METHOD_PCG: u32 = 2;
/// [`SolverUniform::method`] of CG preconditioned by one multigrid V-cycle.
pub const METHOD_MGPCG: u32 = 3;

/// Symmetric RBGS sweeps of each direction on the coarsest multigrid level (`COARSEST_SWEEPS` in
/// `pressure_mg.wgsl`): 16 red→black then 16 black→red, from zero.
pub const COARSEST_SWEEPS: u32 = 16;

/// The [`SolverUniform::method`] code of `method` (`Auto` is MGPCG, see
/// [`PressureSolver::on_gpu`]). Every method of [`PressureSolver`] has one now; the `Result`
/// stays for a method the GPU backend may lack (refused, never a silent substitute).
pub fn method_code(method: PressureSolver) -> Result<u32, GpuError> {
    match method.on_gpu() {
        PressureSolver::Auto => Ok(METHOD_MGPCG),
        PressureSolver::Jacobi => Ok(METHOD_JACOBI),
        PressureSolver::Rbgs => Ok(METHOD_RBGS),
        PressureSolver::Pcg => Ok(METHOD_PCG),
        PressureSolver::Mgpcg => Ok(METHOD_MGPCG),
    }
}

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
/// Scalar word: f32, the smallest relative residual of any check so far.
pub const SCALAR_BEST: u32 = 14;
/// Scalar word: u32, checks since the last new smallest residual.
pub const SCALAR_STALE: u32 = 15;
/// Scalar word: f32, the mean of MGPCG's z over the unknowns, removed every iteration of a
/// singular solve.
pub const SCALAR_Z_MEAN: u32 = 16;
/// Scalar word: u32, 1 when the last residual pass met a row whose residual exceeds its allowance
/// `max(tolerance·‖b‖∞, f32 floor)` (see [the module docs](self)); read and cleared by each check.
pub const SCALAR_OVER: u32 = 17;
/// Scalar word: u32, gates of this solve run so far (`pressure_gate.wgsl`; the next gate's index
/// into [`GatePlan::segments`]).
pub const SCALAR_GATE: u32 = 18;
/// Checks without a new smallest residual after which a solve is declared stalled
/// (`STALL_CHECKS` in `pressure_control.wgsl`).
pub const STALL_CHECKS: u32 = 16;
/// Words 4.. of `scratch.scalars` this pass owns (cleared at the start of every solve).
const OWN_WORDS: u64 = 15;
/// `SCALAR_CONVERGED` (word 2) of a solve that met `‖b − A·p‖∞ ≤ tolerance·‖b‖∞`.
pub const CONVERGED_TOLERANCE: u32 = 1;
/// `SCALAR_CONVERGED` (word 2) of a solve stopped at its f32 floor: every row's residual within
/// `max(tolerance·‖b‖∞, F_c + E_c)` though not the whole within `tolerance·‖b‖∞` (see
/// [the module docs](self)).
pub const CONVERGED_FLOOR: u32 = 2;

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
    /// Always 0. The shaders OR it into the bits of intermediate sums, which keeps every compiler
    /// from simplifying the error-free sums of the double-float iterate away (see
    /// `pressure_control.wgsl`); [`PressurePass::set_solver`] writes 0.
    pub zero: u32,
}

impl Default for SolverUniform {
    /// PCG to 1e-5, ω = 1.
    fn default() -> Self {
        Self {
            tolerance: 1e-5,
            omega: 1.0,
            method: METHOD_PCG,
            zero: 0,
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
    /// Whether the stopping rule was met: `residual ≤ tolerance`, or (with [`Self::at_floor`])
    /// every row's residual within its f32 floor.
    pub converged: bool,
    /// Whether the solve converged at its f32 floor rather than at the tolerance
    /// ([`CONVERGED_FLOOR`]): `residual` may then exceed the tolerance, by no more than rounding
    /// the exact solution to f32 could leave.
    pub at_floor: bool,
}

/// Bindings of `reduce.wgsl`: level uniform, params, partials.
pub(crate) const REDUCE: [Binding; 3] = [Binding::Uniform, Binding::Uniform, Binding::ReadWrite];
/// Bindings of `pressure_control.wgsl`: params, solver, cell type, rhs, x (read), partials,
/// scalars, y (written), status, lo (the iterate's low part), face open fractions.
pub(crate) const CONTROL: [Binding; 11] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadOnly,
];
/// Bindings of `pressure_jacobi.wgsl`: params, cell type, rhs, src, src_lo, dst, dst_lo, scalars,
/// solver, face open fractions.
pub(crate) const JACOBI: [Binding; 10] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::Uniform,
    Binding::ReadOnly,
];
/// Bindings of `pressure_rbgs.wgsl`: params, solver, cell type, rhs, pressure, lo, scalars, face
/// open fractions.
pub(crate) const RBGS: [Binding; 8] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadOnly,
];
/// Bindings of `pressure_pcg.wgsl`: params, cell type, x, x_lo, r, s, q, partials, scalars, solver,
/// face open fractions.
pub(crate) const PCG: [Binding; 11] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::Uniform,
    Binding::ReadOnly,
];

/// Bindings of `pressure_mg.wgsl`: level uniform, cell type, this level's matrix, x, b, the next
/// coarser level's matrix, x, b, scalars.
pub(crate) const MG: [Binding; 9] = [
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

/// Bindings of `pressure_gate.wgsl`: scalars, the gate table (host-written), the indirect
/// arguments (written).
pub(crate) const GATE: [Binding; 3] = [Binding::ReadWrite, Binding::ReadOnly, Binding::ReadWrite];

/// Conditions of an indirect entry (`COND_*` in `pressure_gate.wgsl`): the gate gives an entry its
/// full workgroup count while its condition holds and zero otherwise.
pub const CONDITIONS: usize = 5;
/// The solve has not stopped (`SCALAR_DONE` clear): every kernel of the iterations and checks.
pub const COND_ITERATING: u32 = 0;
/// A singular system that has not stopped: MGPCG's mean of z after each V-cycle.
pub const COND_SINGULAR_ITERATING: u32 = 1;
/// A singular system: the mean of the solution, removed at the end.
pub const COND_SINGULAR: u32 = 2;
/// b = 0 or a singular system: the clean-up of p (`finalize`) has work.
pub const COND_FINALIZE: u32 = 3;
/// No check accepted the solve: the final report (true residual of the result) has work.
pub const COND_UNCONVERGED: u32 = 4;
/// Gates the gate table has rows for: enough for [`GATE_ITERATIONS`] recorded iterations (a gate
/// after the setup, one per check, and one more for Jacobi's final check). Gates beyond it still
/// switch the dispatches but are not counted ([`GatePlan`]).
const GATE_ROWS: u32 = GATE_ITERATIONS / CHECK_INTERVAL + 4;
/// Recorded iterations whose dispatches the gates can count: the gate table has a row for each
/// gate of a solve this long (a gate after the setup, one per check, and a few to spare).
pub const GATE_ITERATIONS: u32 = 4096;

/// The dispatches one recorded solve holds, counted by the host while it records, for the
/// accounting of [`crate::GpuSimulation::dispatch_counts`]: every dispatch is either *direct* (the
/// setup: always launched with its full workgroups), a *gate* (`pressure_gate.wgsl`, direct, one
/// workgroup) or *indirect* (every other kernel, its workgroups those its entry holds when it
/// runs).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GatePlan {
    /// Every dispatch recorded.
    pub recorded: u32,
    /// Direct dispatches of the setup.
    pub direct: u32,
    /// Gates.
    pub gates: u32,
    /// Indirect dispatches.
    pub indirect: u32,
    /// Indirect dispatches of each condition between two gates: segment 0 before the first gate
    /// (none), segment g + 1 after gate g (what gate g opens or closes).
    pub segments: Vec<[u32; CONDITIONS]>,
}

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
    z_sum: ComputeKernel,
    z_mean: ComputeKernel,
}

/// Pipelines of `pressure_pcg.wgsl`.
#[derive(Debug)]
struct Pcg {
    rho: ComputeKernel,
    restart: ComputeKernel,
    beta: ComputeKernel,
    direction: ComputeKernel,
    matvec: ComputeKernel,
    alpha: ComputeKernel,
    update: ComputeKernel,
    update_x: ComputeKernel,
}

/// Pipelines of `pressure_mg.wgsl`.
#[derive(Debug)]
struct Mg {
    fine_matrix: ComputeKernel,
    coarsen_diag: ComputeKernel,
    coarsen_couplings: ComputeKernel,
    smooth_first: ComputeKernel,
    smooth_red: ComputeKernel,
    smooth_black: ComputeKernel,
    restrict: ComputeKernel,
    prolong: ComputeKernel,
    coarsest: ComputeKernel,
}

/// One level's bind group of `pressure_mg.wgsl`, with its cell count and the next level's.
#[derive(Debug)]
struct MgLevelBinding {
    group: wgpu::BindGroup,
    cells: u32,
    coarse_cells: u32,
}

/// The pipelines of the pressure solve (all four methods): what every simulation on a device can
/// share ([`crate::Pipelines`] holds one set). They hold no settings; a [`PressurePass`] adds its
/// own solver uniform.
#[derive(Debug)]
pub struct PressureKernels {
    reduce: Reduce,
    control: Control,
    jacobi: ComputeKernel,
    rbgs_red: ComputeKernel,
    rbgs_black: ComputeKernel,
    pcg: Pcg,
    mg: Mg,
    gate: ComputeKernel,
}

/// The pressure solve of one simulation: the shared pipelines ([`PressureKernels`]) and the solver
/// uniform they read. The method, tolerance and ω are settings of the pass ([`Self::set_solver`]),
/// shared by every buffer set bound with it, so each simulation has a pass of its own while
/// simulations on one device share the pipelines.
#[derive(Debug)]
pub struct PressurePass {
    kernels: std::sync::Arc<PressureKernels>,
    /// The solver uniform every bind group of this pass reads.
    solver: wgpu::Buffer,
    /// Host copy of the uniform's method, tolerance and ω (f32 bits): `record` needs the method.
    method: AtomicU32,
    tolerance: AtomicU32,
    omega: AtomicU32,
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
    /// x = scratch.product (MGPCG's z, read), y = scratch.search (not written): z's mean.
    control_read_z: wgpu::BindGroup,
    /// Jacobi: (pressure, precond) → (residual, search), then back.
    jacobi: [wgpu::BindGroup; 2],
    rbgs: wgpu::BindGroup,
    pcg: wgpu::BindGroup,
    /// `pressure_mg.wgsl`, one per level, fine first.
    mg: Vec<MgLevelBinding>,
    /// `pressure_gate.wgsl`: scalars, table, args.
    gate: wgpu::BindGroup,
    /// The indirect arguments: an entry of 4 words (x, y, z workgroups, unused) per
    /// `(threads, condition)` of [`Self::entries`], then the two frame counters (indirect
    /// dispatches enabled, gates that changed an entry).
    args: wgpu::Buffer,
    /// The gate table (`pressure_gate.wgsl`): header, entries, a row per gate.
    table: wgpu::Buffer,
    /// `(threads, condition)` of each entry of [`Self::args`], in order.
    entries: Vec<(u32, u32)>,
    /// A kernel MGPCG's setup runs right after `fine_matrix` (the ghost-fluid diagonal,
    /// `passes::ghost`); `None` by default.
    fine_hook: Option<FineHook>,
}

/// A kernel (and its bind group) that MGPCG's setup dispatches over the fine cells right after
/// building the fine matrix, to amend it ([`PressureBindings::set_fine_hook`]).
#[derive(Debug, Clone)]
pub struct FineHook {
    /// The kernel, one thread per fine cell.
    pub kernel: std::sync::Arc<ComputeKernel>,
    /// Its bind group.
    pub group: wgpu::BindGroup,
}

impl PressureBindings {
    /// Has MGPCG's setup run `hook` after building the fine matrix (the ghost-fluid surface's
    /// diagonal, `passes::ghost::GhostPass::fine_hook`).
    pub fn set_fine_hook(&mut self, hook: FineHook) {
        self.fine_hook = Some(hook);
    }

    /// The buffer and byte offset of the gates' two frame counters (u32, then 8 bytes of padding
    /// to 16): the indirect dispatches the gates enabled and the gates that changed an entry,
    /// summed over every solve recorded with these bindings since [`Self::clear_counters`].
    pub fn counters(&self) -> (&wgpu::Buffer, u64) {
        (&self.args, 16 * self.entries.len() as u64)
    }

    /// Zeroes the frame counters (before recording: the write lands at the next submit).
    pub fn clear_counters(&self, queue: &wgpu::Queue) {
        let (buffer, offset) = self.counters();
        queue.write_buffer(buffer, offset, bytemuck::bytes_of(&[0u32; 4]));
    }
}

impl PressureKernels {
    /// Compiles the pipelines of all four methods.
    pub fn new(device: &wgpu::Device) -> Self {
        let reduce = pass_module!(device, "reduce");
        let r = |entry| ComputeKernel::new(device, &reduce, "reduce", entry, &REDUCE);
        let control = pass_module!(device, "pressure_control");
        let c = |entry| ComputeKernel::new(device, &control, "pressure_control", entry, &CONTROL);
        let jacobi = pass_module!(device, "pressure_jacobi");
        let rbgs = pass_module!(device, "pressure_rbgs");
        let pcg =
            pass_module!(device, "pressure_pcg");
        let mg = pass_module!(device, "pressure_mg");
        let gate = pass_module!(device, "pressure_gate");
        let m = |entry| ComputeKernel::new(device, &mg, "pressure_mg", entry, &MG);
        let p = |entry| ComputeKernel::new(device, &pcg, "pressure_pcg", entry, &PCG);
        Self {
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
                z_sum: c("z_sum"),
                z_mean: c("z_mean"),
            },
            jacobi: ComputeKernel::new(device, &jacobi, "pressure_jacobi", "sweep", &JACOBI),
            rbgs_red: ComputeKernel::new(device, &rbgs, "pressure_rbgs", "red", &RBGS),
            rbgs_black: ComputeKernel::new(device, &rbgs, "pressure_rbgs", "black", &RBGS),
            pcg: Pcg {
                rho: p("rho"),
                restart: p("restart"),
                beta: p("beta"),
                direction: p("direction"),
                matvec: p("matvec"),
                alpha: p("alpha"),
                update: p("update"),
                update_x: p("update_x"),
            },
            mg: Mg {
                fine_matrix: m("fine_matrix"),
                coarsen_diag: m("coarsen_diag"),
                coarsen_couplings: m("coarsen_couplings"),
                smooth_first: m("smooth_first"),
                smooth_red: m("smooth_red"),
                smooth_black: m("smooth_black"),
                restrict: m("restrict_residual"),
                prolong: m("prolong"),
                coarsest: m("coarsest"),
            },
            gate: ComputeKernel::new(device, &gate, "pressure_gate", "gate", &GATE),
        }
    }
}

impl PressurePass {
    /// Selects the method and writes the solver uniform (before recording: the write lands at the
    /// next submit, ahead of the recorded solve). `tolerance` is the relative residual
    /// `‖b − A·p‖∞ / ‖b‖∞` to reach; `omega` RBGS's SOR factor (see [`default_omega`]). A method the
    /// GPU does not have is refused ([`method_code`]) and changes nothing.
    pub fn set_solver(
        &self,
        queue: &wgpu::Queue,
        method: PressureSolver,
        tolerance: f32,
        omega: f32,
    ) -> Result<(), GpuError> {
        let settings = SolverUniform {
            tolerance,
            omega,
            method: method_code(method)?,
            zero: 0,
        };
        self.method.store(settings.method, Ordering::Relaxed);
        self.tolerance.store(tolerance.to_bits(), Ordering::Relaxed);
        self.omega.store(omega.to_bits(), Ordering::Relaxed);
        queue.write_buffer(&self.solver, 0, bytemuck::bytes_of(&settings));
        Ok(())
    }

    /// The settings last written by [`Self::set_solver`] (PCG to 1e-5, ω = 1 before that).
    pub fn settings(&self) -> SolverUniform {
        SolverUniform {
            tolerance: f32::from_bits(self.tolerance.load(Ordering::Relaxed)),
            omega: f32::from_bits(self.omega.load(Ordering::Relaxed)),
            method: self.method.load(Ordering::Relaxed),
            zero: 0,
        }
    }

    /// Compiles the pass (all four methods) for this pass alone; simulations share theirs with
    /// [`Self::with_kernels`].
    pub fn new(device: &wgpu::Device) -> Self {
        Self::with_kernels(device, std::sync::Arc::new(PressureKernels::new(device)))
    }

    /// A pass on `kernels` (compiled on `device`) with a solver uniform of its own (PCG to 1e-5,
    /// ω = 1 until [`Self::set_solver`]).
    pub fn with_kernels(device: &wgpu::Device, kernels: std::sync::Arc<PressureKernels>) -> Self {
        let settings = SolverUniform::default();
        Self {
            kernels,
            solver: crate::alloc::buffer_init(
                device,
                &wgpu::util::BufferInitDescriptor {
                    label: Some("surge.pressure_solver"),
                    contents: bytemuck::bytes_of(&settings),
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                },
            ),
            method: AtomicU32::new(settings.method),
            tolerance: AtomicU32::new(settings.tolerance.to_bits()),
            omega: AtomicU32::new(settings.omega.to_bits()),
        }
    }

    /// The pipelines this pass records.
    pub fn kernels(&self) -> &std::sync::Arc<PressureKernels> {
        &self.kernels
    }

    /// Binds the params uniform (dims), `field.cell_type` (read), `field.pressure` (warm start in,
    /// solution out), `scratch.rhs` (read) and the solver work buffers `scratch.residual`,
    /// `search`, `product`, `precond`, `reduce_partials`, `scalars` (words 0..=2 and 4..=17) and
    /// `status` (`STATUS_NAN_PRESSURE`), and the pass's solver uniform. Nothing needs clearing
    /// first.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
    ) -> PressureBindings {
        // Every face open: the weighted stencil is then the unweighted one, bit for bit.
        let faces = (field.velocity.size() / 4) as usize;
        let ones = crate::alloc::constant_f32(device, "surge.face_open_all", 1.0, faces);
        self.bind_weighted(device, params, field, scratch, &ones)
    }

    /// [`Self::bind`] with the obstacles' face open fractions `open` (f32 per face, u then v then
    /// w; `passes::solid`): every solver (Jacobi, RBGS, PCG, and `mgpcg`'s CG with its unweighted
    /// multigrid preconditioner) and every residual check then solve the weighted system of Batty
    /// et al. (2007), as `surge_cpu::solid::SolidField::rebuild_system` assembles it.
    pub fn bind_weighted(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
        open: &wgpu::Buffer,
    ) -> PressureBindings {
        let solver = &self.solver;
        let reduce = (1..=REDUCE_LEVELS as u32)
            .map(|level| {
                let uniform = level_uniform(device, "surge.reduce_level", level);
                self.kernels
                    .reduce
                    .sum
                    .bind(device, &[&uniform, params, &scratch.reduce_partials])
            })
            .collect();
        let control = |x: &wgpu::Buffer, y: &wgpu::Buffer| {
            self.kernels.control.prepare.bind(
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
                    &scratch.precond,
                    open,
                ],
            )
        };
        let control_read_p = control(&field.pressure, &scratch.residual);
        let control_write_p = control(&scratch.residual, &field.pressure);
        let control_read_z = control(&scratch.product, &scratch.search);
        let jacobi = |src: [&wgpu::Buffer; 2], dst: [&wgpu::Buffer; 2]| {
            self.kernels.jacobi.bind(
                device,
                &[
                    params,
                    &field.cell_type,
                    &scratch.rhs,
                    src[0],
                    src[1],
                    dst[0],
                    dst[1],
                    &scratch.scalars,
                    solver,
                    open,
                ],
            )
        };
        let (even, odd) = (
            [&field.pressure, &scratch.precond],
            [&scratch.residual, &scratch.search],
        );
        let jacobi = [jacobi(even, odd), jacobi(odd, even)];
        let rbgs = self.kernels.rbgs_red.bind(
            device,
            &[
                params,
                solver,
                &field.cell_type,
                &scratch.rhs,
                &field.pressure,
                &scratch.precond,
                &scratch.scalars,
                open,
            ],
        );
        let pcg = self.kernels.pcg.matvec.bind(
            device,
            &[
                params,
                &field.cell_type,
                &field.pressure,
                &scratch.precond,
                &scratch.residual,
                &scratch.search,
                &scratch.product,
                &scratch.reduce_partials,
                &scratch.scalars,
                solver,
                open,
            ],
        );
        let mg = self.bind_multigrid(device, field, scratch);
        let entries = gate_entries(&mg, &scratch.multigrid.fine_dims);
        let (args, table) = gate_buffers(device, &entries);
        let gate = self
            .kernels
            .gate
            .bind(device, &[&scratch.scalars, &table, &args]);
        PressureBindings {
            scalars: scratch.scalars.clone(),
            reduce,
            control_read_p,
            control_write_p,
            control_read_z,
            jacobi,
            rbgs,
            pcg,
            mg,
            gate,
            args,
            table,
            entries,
            fine_hook: None,
        }
    }

    /// One bind group per level of `scratch.multigrid`: level 0 is the fine matrix with x = z =
    /// `scratch.product` and b = r = `scratch.residual`; the coarse slots of the coarsest level
    /// hold the spare buffers.
    fn bind_multigrid(
        &self,
        device: &wgpu::Device,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
    ) -> Vec<MgLevelBinding> {
        let h = &scratch.multigrid;
        let mut levels: Vec<([u32; 3], [&wgpu::Buffer; 3])> = Vec::new();
        levels.push((
            h.fine_dims,
            [&h.fine_matrix, &scratch.product, &scratch.residual],
        ));
        for l in &h.coarse {
            levels.push((l.dims, [&l.matrix, &l.x, &l.b]));
        }
        let cells = |d: [u32; 3]| d[0] * d[1] * d[2];
        (0..levels.len())
            .map(|l| {
                let (dims, [mat, x, b]) = levels[l];
                let (cdims, [cm, cx, cb]) = match levels.get(l + 1) {
                    Some(&(d, bufs)) => (d, bufs),
                    None => ([0; 3], [&h.spare[0], &h.spare[1], &h.spare[2]]),
                };
                let uniform = crate::alloc::buffer_init(
                    device,
                    &wgpu::util::BufferInitDescriptor {
                        label: Some("surge.pressure_mg_level"),
                        contents: bytemuck::cast_slice(&[
                            dims[0],
                            dims[1],
                            dims[2],
                            cells(dims),
                            cdims[0],
                            cdims[1],
                            cdims[2],
                            cells(cdims),
                            u32::from(l == 0),
                            0,
                            0,
                            0,
                        ]),
                        usage: wgpu::BufferUsages::UNIFORM,
                    },
                );
                MgLevelBinding {
                    group: self.kernels.mg.fine_matrix.bind(
                        device,
                        &[
                            &uniform,
                            &field.cell_type,
                            mat,
                            x,
                            b,
                            cm,
                            cx,
                            cb,
                            &scratch.scalars,
                        ],
                    ),
                    cells: cells(dims),
                    coarse_cells: cells(cdims),
                }
            })
            .collect()
    }

    /// Records a whole solve of the method last set with [`Self::set_solver`] into `encoder`:
    /// setup, `max_iterations` iterations (checked on the GPU every [`CHECK_INTERVAL`], idle once
    /// converged or stalled), and the final report into `scratch.scalars` (read it with
    /// [`read_report`], or asynchronously with the frame). `cells` must be the cell count of the
    /// params block. No CPU round trip: nothing here waits for the GPU.
    ///
    /// Dispatches per V-cycle of MGPCG, for L coarse levels (levels 0..=L): on each level above
    /// the coarsest, pre-smoothing (the first red half-sweep from zero, black, red, black: 4),
    /// the restriction of the residual (1), and on the way up the prolongation (1) and
    /// post-smoothing (black, red, black, red: 4); the coarsest level is one single-workgroup
    /// dispatch. In all `10·L + 1`: 31 at 32³ (L = 3), 41 at 64³ (L = 4). Then 2 more (plus a
    /// reduction level beyond 65536 cells) for the mean of z, which only a singular solve uses.
    ///
    /// Two buffer clears (the scalar words), then one compute pass labelled
    /// `surge.pressure.<method>` holding every dispatch (the setup direct, the rest indirect,
    /// with a gate after the setup and after every check; see the module docs): wgpu synchronises the dispatches of a pass
    /// one after another, and one pass instead of one per dispatch keeps the CPU cost of
    /// recording and validating a solve of hundreds of iterations (5 dispatches each for PCG) to
    /// about a microsecond per dispatch.
    ///
    /// Writes `field.pressure` (the solution; 0 where not an unknown), the solver work buffers and
    /// scalar words 0..=2 and 4..=17; ORs `STATUS_NAN_PRESSURE` into `scratch.status` when the
    /// solve produced a NaN or inf. Reads `scratch.rhs` and `field.cell_type` only.
    pub fn record(
        &self,
        encoder: &mut impl Encoder,
        bindings: &PressureBindings,
        max_iterations: u32,
        cells: u32,
    ) {
        let encoder = &mut encoder.timed();
        // Words 0..=2 (report) and this pass's words; word 3 belongs to the projection.
        encoder.clear_buffer(&bindings.scalars, 0, Some(12));
        encoder.clear_buffer(&bindings.scalars, 16, Some(OWN_WORDS * 4));
        let method = self.method.load(Ordering::Relaxed);
        let label = match method {
            METHOD_JACOBI => "surge.pressure.jacobi",
            METHOD_RBGS => "surge.pressure.rbgs",
            METHOD_MGPCG => "surge.pressure.mgpcg",
            _ => "surge.pressure.pcg",
        };
        let mut pass = encoder.compute_pass(label);
        self.record_into(Some(&mut pass), bindings, max_iterations, cells);
    }

    /// What [`Self::record`] records with these arguments, counted without recording anything.
    pub fn plan(&self, bindings: &PressureBindings, max_iterations: u32, cells: u32) -> GatePlan {
        self.record_into(None, bindings, max_iterations, cells)
    }

    /// Writes the gate table's rows for solves recorded as `plan` (from [`Self::plan`]): how many
    /// indirect dispatches of each condition each gate opens, which the gates add up into the
    /// frame counters ([`PressureBindings::counters`]). Only the counting depends on it: a solve
    /// recorded without it runs the same, its gates count nothing.
    pub fn write_plan(&self, queue: &wgpu::Queue, bindings: &PressureBindings, plan: &GatePlan) {
        let rows: Vec<u32> = plan.segments[1..]
            .iter()
            .take(GATE_ROWS as usize)
            .flatten()
            .copied()
            .collect();
        let gates = (rows.len() / CONDITIONS) as u32;
        queue.write_buffer(&bindings.table, 4, bytemuck::bytes_of(&gates));
        let offset = 4 * (4 + 4 * bindings.entries.len() as u64);
        if !rows.is_empty() {
            queue.write_buffer(&bindings.table, offset, bytemuck::cast_slice(&rows));
        }
    }

    /// Records (into `pass`, or only counts without one) a whole solve: the setup directly, then a
    /// gate, then everything else from the indirect entries, with a gate after every check.
    fn record_into(
        &self,
        pass: Option<&mut wgpu::ComputePass<'_>>,
        bindings: &PressureBindings,
        max_iterations: u32,
        cells: u32,
    ) -> GatePlan {
        let method = self.method.load(Ordering::Relaxed);
        let mut run = Recorder {
            pass,
            b: bindings,
            reduce: &self.kernels.reduce,
            gate_kernel: &self.kernels.gate,
            cells,
            mode: Mode::Direct,
            plan: GatePlan {
                segments: vec![[0; CONDITIONS]],
                ..Default::default()
            },
        };
        self.record_setup(&mut run);
        if method == METHOD_MGPCG {
            self.record_multigrid_setup(&mut run);
        }
        // From here on every kernel is indirect: the first gate opens the iterations (or, when
        // the setup found b = 0, leaves them empty).
        run.gate();
        run.mode = Mode::Gated(COND_ITERATING);
        match method {
            METHOD_JACOBI => self.record_jacobi(&mut run, max_iterations),
            METHOD_RBGS => self.record_rbgs(&mut run, max_iterations),
            METHOD_MGPCG => self.record_pcg(&mut run, max_iterations, true),
            _ => self.record_pcg(&mut run, max_iterations, false),
        }
        run.plan
    }

    /// Zeroes p off the unknowns, detects a singular system, and computes `‖b − mean‖∞` (b = 0
    /// ends the solve right there).
    fn record_setup(&self, run: &mut Recorder<'_, '_>) {
        let c = &self.kernels.control;
        let (read_p, write_p) = (&run.b.control_read_p, &run.b.control_write_p);
        run.cells(&c.prepare, write_p);
        run.levels(false);
        run.one(&c.begin_mean, read_p);
        run.cells(&c.rhs_norm, read_p);
        run.levels(true);
        run.one(&c.begin, read_p);
    }

    /// The true residual of p, its norm reduced, and `then` (check or finish) reading it.
    fn record_residual(&self, run: &mut Recorder<'_, '_>, then: &ComputeKernel) {
        let read_p = &run.b.control_read_p;
        run.cells(&self.kernels.control.residual_norm, read_p);
        run.levels(true);
        run.one(then, read_p);
    }

    /// A check of Jacobi or RBGS: the residual, the check, and the gate that closes the
    /// iterations once it stopped the solve.
    fn record_check(&self, run: &mut Recorder<'_, '_>) {
        self.record_residual(run, &self.kernels.control.check);
        run.gate();
    }

    fn record_jacobi(&self, run: &mut Recorder<'_, '_>, max_iterations: u32) {
        let b = run.b;
        for t in 0..max_iterations {
            // Iterate t is in `pressure` for even t (CHECK_INTERVAL is even).
            if t % CHECK_INTERVAL == 0 {
                self.record_check(run);
            }
            run.cells(&self.kernels.jacobi, &b.jacobi[(t % 2) as usize]);
        }
        if max_iterations % 2 == 1 {
            run.cells(&self.kernels.control.finalize_copy, &b.control_write_p);
        }
        self.record_finish(run);
    }

    fn record_rbgs(&self, run: &mut Recorder<'_, '_>, max_iterations: u32) {
        let b = run.b;
        for t in 0..max_iterations {
            if t % CHECK_INTERVAL == 0 {
                self.record_check(run);
            }
            // One colour needs ny·nz·ceil(nx/2) ≤ cells threads; the rest return at once.
            run.cells(&self.kernels.rbgs_red, &b.rbgs);
            run.cells(&self.kernels.rbgs_black, &b.rbgs);
        }
        self.record_finish(run);
    }

    /// The hierarchy of `mgpcg` from the cell types: the fine matrix, then each coarse level's
    /// classes and diagonals and its couplings (1 + 2 dispatches a coarse level).
    fn record_multigrid_setup(&self, run: &mut Recorder<'_, '_>) {
        let (m, levels) = (&self.kernels.mg, &run.b.mg);
        run.dispatch(&m.fine_matrix, &levels[0].group, levels[0].cells);
        if let Some(h) = &run.b.fine_hook {
            run.dispatch(&h.kernel, &h.group, levels[0].cells);
        }
        for l in &levels[..levels.len() - 1] {
            run.dispatch(&m.coarsen_diag, &l.group, l.coarse_cells);
            run.dispatch(&m.coarsen_couplings, &l.group, l.coarse_cells);
        }
    }

    /// One V-cycle `z = M⁻¹r` from z = 0 (r in `scratch.residual`, z into `scratch.product`).
    /// Dispatches: 10 per level above the coarsest (pre-smoothing: the first red half-sweep from
    /// zero, black, red, black; the restriction; the prolongation; post-smoothing: black, red,
    /// black, red) and 1 for the coarsest level (one workgroup): `10·L + 1` for L coarse levels
    /// (31 at 32³, 41 at 64³).
    fn record_vcycle(&self, run: &mut Recorder<'_, '_>) {
        let (m, levels) = (&self.kernels.mg, &run.b.mg);
        let last = levels.len() - 1;
        for l in &levels[..last] {
            let (g, n) = (&l.group, l.cells);
            run.dispatch(&m.smooth_first, g, n);
            run.dispatch(&m.smooth_black, g, n);
            run.dispatch(&m.smooth_red, g, n);
            run.dispatch(&m.smooth_black, g, n);
            run.dispatch(&m.restrict, g, l.coarse_cells);
        }
        run.dispatch(&m.coarsest, &levels[last].group, WORKGROUP_SIZE);
        for l in levels[..last].iter().rev() {
            let (g, n) = (&l.group, l.cells);
            run.dispatch(&m.prolong, g, n);
            run.dispatch(&m.smooth_black, g, n);
            run.dispatch(&m.smooth_red, g, n);
            run.dispatch(&m.smooth_black, g, n);
            run.dispatch(&m.smooth_red, g, n);
        }
        // A singular system: z's mean (removed by `rho`); empty otherwise.
        let z = &run.b.control_read_z;
        let mode = run.mode;
        run.mode = Mode::Gated(COND_SINGULAR_ITERATING);
        run.cells(&self.kernels.control.z_sum, z);
        run.levels(false);
        run.one(&self.kernels.control.z_mean, z);
        run.mode = mode;
    }

    /// CG, preconditioned by the diagonal or (`multigrid`) by one V-cycle per iteration.
    fn record_pcg(&self, run: &mut Recorder<'_, '_>, max_iterations: u32, multigrid: bool) {
        let (c, p, b) = (&self.kernels.control, &self.kernels.pcg, run.b);
        // Start (and every check): r = b − A·x, its norm checked, then z = M⁻¹r and ρ = z·r.
        let fresh_residual = |run: &mut Recorder<'_, '_>| {
            run.cells(&c.residual_replace, &b.control_read_p);
            run.levels(true);
            run.one(&c.check, &b.control_read_p);
            run.gate();
            if multigrid {
                self.record_vcycle(run);
            }
            run.cells(&p.rho, &b.pcg);
            run.levels(false);
        };
        fresh_residual(run);
        run.one(&p.restart, &b.pcg);
        run.cells(&p.direction, &b.pcg);
        for t in 1..=max_iterations {
            run.cells(&p.matvec, &b.pcg);
            run.levels(false);
            run.one(&p.alpha, &b.pcg);
            if t == max_iterations {
                // The final report computes the true residual of x.
                run.cells(&p.update_x, &b.pcg);
                break;
            }
            let check = t % CHECK_INTERVAL == 0;
            if check {
                run.cells(&p.update_x, &b.pcg);
                fresh_residual(run);
            } else if multigrid {
                // update's ρ partials are the Jacobi one's: ρ = z·r needs the V-cycle first.
                run.cells(&p.update, &b.pcg);
                self.record_vcycle(run);
                run.cells(&p.rho, &b.pcg);
                run.levels(false);
            } else {
                run.cells(&p.update, &b.pcg);
                run.levels(false);
            }
            if check && multigrid {
                // MGPCG restarts at every residual replacement (as the CPU twin restarts): its
                // recursive residual falls far below the true one within a few iterations, so
                // β = ρ_new/ρ_old would be huge and the stale direction would swamp the new z
                // (measured: the iterate froze 3× above the f32 floor).
                run.one(&p.restart, &b.pcg);
            } else {
                run.one(&p.beta, &b.pcg);
            }
            run.cells(&p.direction, &b.pcg);
        }
        run.mode = Mode::Gated(COND_SINGULAR);
        run.cells(&c.x_sum, &b.control_read_p);
        run.levels(false);
        run.one(&c.x_mean, &b.control_read_p);
        self.record_finish(run);
    }

    /// Clean-up of p (b = 0, singular mean) and, unless a check already accepted it, the true
    /// residual of the result into the report: each from an entry that the last gate left open
    /// only where it has work.
    fn record_finish(&self, run: &mut Recorder<'_, '_>) {
        run.mode = Mode::Gated(COND_FINALIZE);
        run.cells(&self.kernels.control.finalize, &run.b.control_write_p);
        run.mode = Mode::Gated(COND_UNCONVERGED);
        self.record_residual(run, &self.kernels.control.finish);
    }
}

/// The `(threads, condition)` pairs of the indirect entries of a buffer set: every thread count a
/// gated kernel is dispatched with (the cells, one workgroup, the middle reduction levels, each
/// multigrid level's cells), under each condition.
fn gate_entries(mg: &[MgLevelBinding], fine_dims: &[u32; 3]) -> Vec<(u32, u32)> {
    let cells = fine_dims.iter().product::<u32>();
    let mut threads = vec![cells, WORKGROUP_SIZE];
    threads.extend(middle_levels(cells));
    for l in mg {
        threads.extend([l.cells, l.coarse_cells]);
    }
    threads.retain(|&t| t > 0);
    threads.sort_unstable();
    threads.dedup();
    (0..CONDITIONS as u32)
        .flat_map(|cond| threads.iter().map(move |&t| (t, cond)))
        .collect()
}

/// The indirect argument buffer (zeroed: every gate writes all entries before any is read) and
/// the gate table with its header and entries (the per-gate rows are written by
/// [`PressurePass::write_plan`]).
fn gate_buffers(device: &wgpu::Device, entries: &[(u32, u32)]) -> (wgpu::Buffer, wgpu::Buffer) {
    assert!(
        entries.len() <= WORKGROUP_SIZE as usize,
        "the gate writes one entry per thread"
    );
    let counters = 4;
    let args = crate::alloc::buffer_init(
        device,
        &wgpu::util::BufferInitDescriptor {
            label: Some("surge.pressure_args"),
            contents: bytemuck::cast_slice(&vec![0u32; 4 * entries.len() + counters]),
            usage: wgpu::BufferUsages::INDIRECT
                | wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        },
    );
    let mut table = gate_table(entries);
    table.resize(table.len() + CONDITIONS * GATE_ROWS as usize, 0);
    let table = crate::alloc::buffer_init(
        device,
        &wgpu::util::BufferInitDescriptor {
            label: Some("surge.pressure_gate_table"),
            contents: bytemuck::cast_slice(&table),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        },
    );
    (args, table)
}

/// Bytes of the gate's buffers (args and table) for a grid of `dims` with `levels` multigrid
/// levels (the device memory estimate, `crate::memory`).
pub(crate) fn gate_bytes(dims: [u32; 3]) -> u64 {
    let levels = crate::buffers::multigrid_levels(dims);
    let cells = dims.iter().product::<u32>();
    let mut threads = vec![cells, WORKGROUP_SIZE];
    threads.extend(middle_levels(cells));
    threads.extend(levels.iter().map(|d| d.iter().product::<u32>()));
    threads.sort_unstable();
    threads.dedup();
    let entries = (threads.len() * CONDITIONS) as u64;
    4 * (4 * entries + 4) + 4 * (4 + 4 * entries + (CONDITIONS as u64) * u64::from(GATE_ROWS))
}

/// How the dispatches being recorded are issued.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    /// Directly, with their full workgroups (the setup).
    Direct,
    /// Indirectly from the entry of their thread count under this condition.
    Gated(u32),
}

/// The compute pass a solve is recorded into (none for a dry run that only counts, see
/// [`PressurePass::plan`]), with what every dispatch needs and the count of what was recorded.
struct Recorder<'p, 'e> {
    pass: Option<&'p mut wgpu::ComputePass<'e>>,
    b: &'p PressureBindings,
    reduce: &'p Reduce,
    gate_kernel: &'p ComputeKernel,
    cells: u32,
    mode: Mode,
    plan: GatePlan,
}

impl Recorder<'_, '_> {
    /// `kernel` over `threads` threads, directly or from its indirect entry as [`Self::mode`] says.
    fn dispatch(&mut self, kernel: &ComputeKernel, bind_group: &wgpu::BindGroup, threads: u32) {
        if threads == 0 {
            return;
        }
        self.plan.recorded += 1;
        let entry = match self.mode {
            Mode::Direct => None,
            Mode::Gated(cond) => self.b.entries.iter().position(|&e| e == (threads, cond)),
        };
        match (entry, self.mode) {
            (Some(index), Mode::Gated(cond)) => {
                self.plan.indirect += 1;
                if let Some(segment) = self.plan.segments.last_mut() {
                    segment[cond as usize] += 1;
                }
                if let Some(pass) = self.pass.as_deref_mut() {
                    kernel.dispatch_indirect(pass, bind_group, &self.b.args, 16 * index as u64);
                }
            }
            // The setup, or a thread count without an entry (a caller's own cell count):
            // direct, the kernel's flags making it return at once where it has nothing to do.
            _ => {
                self.plan.direct += 1;
                if let Some(pass) = self.pass.as_deref_mut() {
                    kernel.dispatch(pass, bind_group, threads);
                }
            }
        }
    }

    /// The gate: every indirect entry to its full count or to zero, from the solver's flags
    /// (after the setup and after every check).
    fn gate(&mut self) {
        self.plan.recorded += 1;
        self.plan.gates += 1;
        self.plan.segments.push([0; CONDITIONS]);
        if let Some(pass) = self.pass.as_deref_mut() {
            self.gate_kernel
                .dispatch(pass, &self.b.gate, WORKGROUP_SIZE);
        }
    }

    /// `kernel` over every cell.
    fn cells(&mut self, kernel: &ComputeKernel, bind_group: &wgpu::BindGroup) {
        self.dispatch(kernel, bind_group, self.cells);
    }

    /// `kernel` as one workgroup (the single-workgroup scalar steps).
    fn one(&mut self, kernel: &ComputeKernel, bind_group: &wgpu::BindGroup) {
        self.dispatch(kernel, bind_group, WORKGROUP_SIZE);
    }

    /// The middle levels of a tree reduction over the cells (none up to 65536 cells).
    fn levels(&mut self, max: bool) {
        let (reduce, b) = (self.reduce, self.b);
        let kernel = if max { &reduce.max } else { &reduce.sum };
        for (level, size) in middle_levels(self.cells).enumerate() {
            self.dispatch(kernel, &b.reduce[level], size);
        }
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
    let words: Vec<u32> = crate::transfer::read_named(device, queue, &scratch.scalars, 3, "pressure scalars")?;
    Ok(PressureReport {
        iterations: words[0],
        residual: f32::from_bits(words[1]),
        converged: words[2] != 0,
        at_floor: words[2] == CONVERGED_FLOOR,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_method_has_a_distinct_gpu_code() {
        let codes = [
            PressureSolver::Jacobi,
            PressureSolver::Rbgs,
            PressureSolver::Pcg,
            PressureSolver::Mgpcg,
        ]
        .map(|m| method_code(m).expect("a GPU method"));
        assert_eq!(
            codes,
            [METHOD_JACOBI, METHOD_RBGS, METHOD_PCG, METHOD_MGPCG]
        );
    }

    /// The hierarchy halves every axis rounding up down to at most one workgroup of cells.
    #[test]
    fn multigrid_levels_end_within_one_workgroup() {
        use crate::buffers::multigrid_levels;
        assert_eq!(
            multigrid_levels([32, 32, 32]),
            vec![[32, 32, 32], [16, 16, 16], [8, 8, 8], [4, 4, 4]]
        );
        assert_eq!(multigrid_levels([13, 7, 5]), vec![[13, 7, 5], [7, 4, 3]]);
        assert_eq!(multigrid_levels([6, 6, 6]), vec![[6, 6, 6]]);
        assert_eq!(multigrid_levels([1000, 1, 1]).last(), Some(&[250, 1, 1]));
        for dims in [[64, 32, 32], [97, 33, 61], [500, 9, 9]] {
            let last = *multigrid_levels(dims).last().expect("a level");
            assert!(
                last.iter().product::<u32>() <= WORKGROUP_SIZE,
                "{dims:?} → {last:?}"
            );
        }
    }
}
