//! Pass 6b: implicit viscosity (`shaders/viscosity.wgsl`; CPU twin `surge_cpu::viscosity`).
//!
//! `(I − νΔt∇²) u* = u` on the faces next to liquid, solved in place in `field.velocity` by
//! Jacobi-preconditioned CG over all faces at once (u, v and w are independent systems; CG on their
//! direct sum converges to the same solution as the CPU's three MIC(0)-PCG solves). The host records
//! a fixed number of iterations per substep; the kernels read a done flag that the single-workgroup
//! kernels set on convergence. One recorded CG iteration is `matvec`, its reduction levels,
//! `alpha_step`, `update`, its levels, `beta`, `direction`: 5 dispatches plus 2 per reduction level
//! beyond the first (one level per factor 256 beyond 65536 faces). Nothing goes back to the host
//! inside a frame.
//!
//! The setup (`setup` … `direction`) is dispatched directly; every dispatch of the iterations is
//! indirect, from an entry of an argument buffer per thread count (the faces, one workgroup, each
//! reduction level), and a gate (`shaders/viscosity_gate.wgsl`, one workgroup, direct) after the
//! setup and after every [`GATE_EVERY`] iterations writes the entries: full counts while the solve
//! runs, zero once the done flag is set. So at most [`GATE_EVERY`] recorded iterations after
//! convergence launch workgroups (which return at once), and the rest launch none, as in the
//! pressure solve (`passes::pressure`, "No idle dispatches"). The kernels still test the flag, so
//! the results are those of direct dispatches, bit for bit.
//!
//! The pass's buffers ([`ViscosityBuffers`]: right-hand side, diagonal, r, s, q, partials, scalars)
//! belong to the scratch set but are allocated only for a viscous scene, by [`Viscosity::new`].

use surge_core::WallSlip;

use crate::buffers::FieldBuffers;
use crate::kernel::{Binding, ComputeKernel};
use super::krylov::{REDUCE_LEVELS, gate_table, level_uniform, middle_levels};
use crate::pass_module;
use crate::timestamps::Encoder;

/// Scalar word: u32, CG iterations done in the last solve.
pub const SCALAR_ITERATIONS: usize = 0;
/// Scalar word: f32, the last solve's relative residual `‖r‖∞/‖u‖∞`.
pub const SCALAR_RESIDUAL: usize = 1;
/// Scalar word: u32, 1 when the last solve met the tolerance.
pub const SCALAR_CONVERGED: usize = 2;
/// Scalar word: u32, 1 once the iteration stopped.
pub const SCALAR_DONE: usize = 3;
/// Words of the scalar block (see `shaders/viscosity.wgsl`); the first four form the report.
pub const SCALAR_WORDS: u64 = 8;
/// Recorded CG iterations between two gates (the most that still launch after convergence).
pub const GATE_EVERY: u32 = 4;

/// The pass's uniform block (`Viscosity` in the shader).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ViscosityUniform {
    /// Kinematic viscosity, m²/s.
    pub nu: f32,
    /// 1 for no-slip walls, 0 for free slip.
    pub no_slip: u32,
    /// Relative residual to reach.
    pub tolerance: f32,
    /// Padding.
    pub reserved: u32,
}

/// Pipelines of the viscosity pass, one per entry point.
#[derive(Debug)]
pub struct ViscosityPass {
    setup: ComputeKernel,
    reduce: ComputeKernel,
    begin: ComputeKernel,
    residual: ComputeKernel,
    beta: ComputeKernel,
    direction: ComputeKernel,
    matvec: ComputeKernel,
    alpha_step: ComputeKernel,
    update: ComputeKernel,
    gate: ComputeKernel,
}

/// Bindings of `viscosity.wgsl`, in `@binding` order: params, the pass uniform, the level uniform,
/// cell types, velocity (the iterate), b, diag, r, s, q, partials, scalars.
pub(crate) const BINDINGS: [Binding; 12] = [
    Binding::Uniform,
    Binding::Uniform,
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
    Binding::ReadWrite,
];

/// Bindings of `viscosity_gate.wgsl`: the scalar block, the gate table, the indirect arguments.
pub(crate) const GATE: [Binding; 3] = [Binding::ReadOnly, Binding::ReadOnly, Binding::ReadWrite];

impl ViscosityPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = pass_module!(device, "viscosity");
        let gate = pass_module!(device, "viscosity_gate");
        let k = |entry| ComputeKernel::new(device, &module, "viscosity", entry, &BINDINGS);
        Self {
            setup: k("setup"),
            reduce: k("reduce"),
            begin: k("begin"),
            residual: k("residual"),
            beta: k("beta"),
            direction: k("direction"),
            matvec: k("matvec"),
            alpha_step: k("alpha_step"),
            update: k("update"),
            gate: ComputeKernel::new(device, &gate, "viscosity_gate", "gate", &GATE),
        }
    }
}

/// The pass's work buffers (part of the scratch set; f32 per face unless said).
#[derive(Debug)]
pub struct ViscosityBuffers {
    /// Right-hand side: the velocity before diffusion.
    pub rhs: wgpu::Buffer,
    /// Diagonal of each row, 0 off the unknowns.
    pub diag: wgpu::Buffer,
    /// CG residual r.
    pub residual: wgpu::Buffer,
    /// CG search direction s.
    pub search: wgpu::Buffer,
    /// A·s.
    pub product: wgpu::Buffer,
    /// Reduction partials, pairs (f32 sum bits, u32 max bits), every level.
    pub partials: wgpu::Buffer,
    /// Scalar block ([`SCALAR_WORDS`] words, see the shader).
    pub scalars: wgpu::Buffer,
    /// The pass uniform ([`ViscosityUniform`]).
    pub uniform: wgpu::Buffer,
}

impl ViscosityBuffers {
    /// Allocates the buffers for `faces` faces.
    pub fn new(device: &wgpu::Device, faces: u64, uniform: ViscosityUniform) -> Self {
        let storage = |name: &str, bytes: u64| {
            crate::buffers::plain_storage(device, &format!("viscosity_{name}"), bytes)
        };
        let wg = u64::from(surge_core::gpu::WORKGROUP_SIZE);
        let (mut words, mut level) = (0, faces.div_ceil(wg));
        for _ in 0..=REDUCE_LEVELS {
            words += level;
            level = level.div_ceil(wg);
        }
        Self {
            rhs: storage("rhs", faces * 4),
            diag: storage("diag", faces * 4),
            residual: storage("residual", faces * 4),
            search: storage("search", faces * 4),
            product: storage("product", faces * 4),
            partials: storage("partials", words * 8),
            scalars: storage("scalars", SCALAR_WORDS * 4),
            uniform: crate::alloc::buffer_init(
                device,
                &wgpu::util::BufferInitDescriptor {
                    label: Some("surge.viscosity_settings"),
                    contents: bytemuck::bytes_of(&uniform),
                    usage: wgpu::BufferUsages::UNIFORM,
                },
            ),
        }
    }
}

/// Bind groups: `levels[0]` for every kernel, `levels[l]` for the `reduce` of level `l`; the gate's
/// and its buffers.
#[derive(Debug)]
pub struct ViscosityBindings {
    levels: Vec<wgpu::BindGroup>,
    /// The indirect arguments: (x, y, z, unused) workgroups per entry of [`Self::entries`].
    args: wgpu::Buffer,
    /// The thread count of each entry of `args`.
    entries: Vec<u32>,
    /// `viscosity_gate.wgsl`'s: scalars, table, args.
    gate: wgpu::BindGroup,
}

/// The viscosity pass of one simulation: pipelines, buffers and bind groups (built only for a
/// viscous scene).
#[derive(Debug)]
pub struct Viscosity {
    /// Pipelines (shared by the simulations on a device, see [`crate::Pipelines`]).
    pub pass: std::sync::Arc<ViscosityPass>,
    /// Work buffers.
    pub buffers: ViscosityBuffers,
    bind: ViscosityBindings,
    faces: u32,
}

impl Viscosity {
    /// Builds the pass for `faces` faces of `field`, with the scene's viscosity `nu` (m²/s), wall
    /// condition and tolerance, on pipelines of its own.
    pub fn new(
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
        faces: u32,
        nu: f64,
        walls: WallSlip,
        tolerance: f64,
    ) -> Self {
        let pass = std::sync::Arc::new(ViscosityPass::new(device));
        Self::with_pass(device, pass, params, field, faces, nu, walls, tolerance)
    }

    /// [`Self::new`] on shared pipelines `pass` (compiled on `device`).
    #[allow(clippy::too_many_arguments)]
    pub fn with_pass(
        device: &wgpu::Device,
        pass: std::sync::Arc<ViscosityPass>,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
        faces: u32,
        nu: f64,
        walls: WallSlip,
        tolerance: f64,
    ) -> Self {
        let uniform = ViscosityUniform {
            nu: nu as f32,
            no_slip: u32::from(walls == WallSlip::NoSlip),
            tolerance: tolerance as f32,
            reserved: 0,
        };
        let buffers = ViscosityBuffers::new(device, u64::from(faces), uniform);
        let levels = (0..=REDUCE_LEVELS as u32)
            .map(|level| {
                let level_uniform = level_uniform(device, "surge.viscosity_level", level);
                let b = &buffers;
                pass.setup.bind(
                    device,
                    &[
                        params,
                        &b.uniform,
                        &level_uniform,
                        &field.cell_type,
                        &field.velocity,
                        &b.rhs,
                        &b.diag,
                        &b.residual,
                        &b.search,
                        &b.product,
                        &b.partials,
                        &b.scalars,
                    ],
                )
            })
            .collect();
        // One indirect entry per thread count the iterations dispatch, and the gate's table of
        // their full workgroup counts.
        let wg = surge_core::gpu::WORKGROUP_SIZE;
        let mut entries = vec![faces, wg];
        for size in middle_levels(faces) {
            if !entries.contains(&size) {
                entries.push(size);
            }
        }
        let rows: Vec<_> = entries.iter().map(|&threads| (threads, 0)).collect();
        let table = gate_table(&rows);
        let table = crate::alloc::buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("surge.viscosity_gate_table"),
                contents: bytemuck::cast_slice(&table),
                usage: wgpu::BufferUsages::STORAGE,
            },
        );
        let args = crate::alloc::buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("surge.viscosity_args"),
                contents: bytemuck::cast_slice(&vec![0u32; 4 * entries.len()]),
                usage: wgpu::BufferUsages::INDIRECT | wgpu::BufferUsages::STORAGE,
            },
        );
        let gate = pass
            .gate
            .bind(device, &[&buffers.scalars, &table, &args]);
        Self {
            pass,
            buffers,
            bind: ViscosityBindings {
                levels,
                args,
                entries,
                gate,
            },
            faces,
        }
    }

    /// Records one solve of at most `iterations` CG iterations into `encoder`, in one compute
    /// pass (wgpu orders the dispatches of a pass; a gate's writes to the arguments are seen by the
    /// indirect dispatches after it).
    pub fn record(&self, encoder: &mut impl Encoder, iterations: u32) {
        let encoder = &mut encoder.timed();
        encoder.clear_buffer(&self.buffers.scalars, 0, None);
        let p = &self.pass;
        let b = &self.bind;
        let main = &b.levels[0];
        let levels: Vec<u32> = middle_levels(self.faces).collect();
        let mut pass = encoder.compute_pass("surge.viscosity");
        let wg = surge_core::gpu::WORKGROUP_SIZE;
        let faces = self.faces;
        // The setup is dispatched directly; the iterations indirectly, from the entry of their
        // thread count, which the gate zeroes once the solve is done.
        let run = |pass: &mut wgpu::ComputePass<'_>,
                   kernel: &ComputeKernel,
                   bind_group: &wgpu::BindGroup,
                   threads: u32,
                   direct: bool| {
            if direct {
                kernel.dispatch(pass, bind_group, threads);
            } else {
                let entry = b.entries.iter().position(|&t| t == threads);
                let entry = entry.expect("every thread count of the iterations has an entry");
                kernel.dispatch_indirect(pass, bind_group, &b.args, 16 * entry as u64);
            }
        };
        let reduce = |pass: &mut wgpu::ComputePass<'_>, direct: bool| {
            for (l, &size) in levels.iter().enumerate() {
                run(pass, &p.reduce, &b.levels[l + 1], size, direct);
            }
        };
        run(&mut pass, &p.setup, main, faces, true);
        reduce(&mut pass, true);
        run(&mut pass, &p.begin, main, wg, true);
        run(&mut pass, &p.residual, main, faces, true);
        reduce(&mut pass, true);
        run(&mut pass, &p.beta, main, wg, true);
        run(&mut pass, &p.direction, main, faces, true);
        for i in 0..iterations {
            if i % GATE_EVERY == 0 {
                p.gate.dispatch(&mut pass, &b.gate, wg);
            }
            run(&mut pass, &p.matvec, main, faces, false);
            reduce(&mut pass, false);
            run(&mut pass, &p.alpha_step, main, wg, false);
            run(&mut pass, &p.update, main, faces, false);
            reduce(&mut pass, false);
            run(&mut pass, &p.beta, main, wg, false);
            run(&mut pass, &p.direction, main, faces, false);
        }
    }
}
