//! Pass 2′: reorder the particle arrays into cell order after binning (`shaders/reorder.wgsl`,
//! `reorder_affine.wgsl`), and put them back into the original order for frame output
//! (`shaders/reorder_restore.wgsl`). The twins are plain permutations (`tests/gpu_reorder.rs`).
//!
//! # Why
//! P2G gathers, for each face, the particles of the neighbouring cells through `sorted`; G2P and
//! advection read one particle per thread. Particles seeded in cell order drift apart as they
//! move, and the reads of a bin then land anywhere in the particle buffers. After this pass, slot
//! `cell_offset[c] + k` holds cell c's k-th particle, so every pass that follows reads the
//! particle arrays in cell order: neighbouring threads read neighbouring memory.
//!
//! # What it does
//! 1. `reorder.wgsl`: `spare[i] = live[sorted[i]]` for positions, velocities and `ids` (the
//!    original index of the particle in each slot).
//! 2. `reorder_affine.wgsl`: the same for the APIC affine vectors (three blocks), then
//!    `sorted[i] = i`, so that the bins name the new slots for P2G.
//! 3. Copies the spare buffers back over the live ones (`copy_buffer_to_buffer`).
//!
//! Copy back rather than ping-pong: the live buffers stay the same buffers for the life of the
//! simulation, so an embedding app binds them once (vertex buffers, bind groups) and the frame
//! ring copies from fixed buffers. A ping-pong of two sets with the bind groups chosen per substep
//! would save step 3, a sequential copy of 36 B a particle (84 with APIC), but the buffers an app
//! draws would swap with the parity of the substep count and every particle pass would need two
//! bind groups. Measured on lavapipe (2-core VM, `examples/reorder.rs`, FLIP dam break): the copy
//! alone takes 0.5–1.1 ms for 120 000 particles and 2–11 ms for 768 000, against 3–7 ms and
//! 23–67 ms for the whole pass and about 1–3 s for a whole substep: not worth the swap.
//!
//! The bin sort orders each bin by original id (`bin_sort.wgsl`), not by slot, so P2G adds each
//! face's terms in the same order whether the particles were reordered or not (the CPU's order):
//! reordering changes where particles are stored, not one bit of the results.
//!
//! # Several chunks: no reorder
//! With several particle chunks ([`crate::buffers::ParticleChunk`]) the pass is not run: the
//! gather reads any slot, so a chunk's dispatch would have to read every other chunk's buffers,
//! beyond what one bind group may bind (chunks exist precisely because the particles do not fit
//! one binding). The particles then stay in their original order and `ids` the identity.
//!
//! # Frame output
//! [`ReorderPass::record_restore`] scatters `out[ids[p]] = live[p]` (positions and velocities)
//! into the spare buffers: disjoint writes, so deterministic. The frame ring copies those.

use crate::buffers::ParticleBuffers;
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;
use crate::timestamps::Encoder;

/// Bind group 0 of `reorder.wgsl`, in `@binding` order.
pub(crate) const GATHER: [Binding; 8] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [
        Uniform, ReadOnly, ReadOnly, ReadOnly, ReadOnly, ReadWrite, ReadWrite, ReadWrite,
    ]
};
/// Bind group 0 of `reorder_affine.wgsl`, in `@binding` order.
pub(crate) const AFFINE: [Binding; 4] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [Uniform, ReadWrite, ReadOnly, ReadWrite]
};
/// Bind group 0 of `reorder_restore.wgsl`, in `@binding` order.
pub(crate) const RESTORE: [Binding; 6] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [Uniform, ReadOnly, ReadOnly, ReadOnly, ReadWrite, ReadWrite]
};

/// Pipelines of the reorder pass and of the frame-output restore.
#[derive(Debug)]
pub struct ReorderPass {
    gather: ComputeKernel,
    affine: ComputeKernel,
    restore: ComputeKernel,
}

/// One buffer-to-buffer copy of the copy back: source, target, bytes.
#[derive(Debug)]
struct Copy {
    from: wgpu::Buffer,
    to: wgpu::Buffer,
    bytes: u64,
}

/// The bind groups of [`ReorderPass`] for one buffer set (one chunk and its spare set).
#[derive(Debug)]
pub struct ReorderBindings {
    gather: wgpu::BindGroup,
    affine: wgpu::BindGroup,
    restore: wgpu::BindGroup,
    /// The copy back, spare to live: positions, velocities, ids, and the affine vectors with APIC.
    copies: Vec<Copy>,
    count: u32,
}

impl ReorderPass {
    /// Compiles the pass (three shaders).
    pub fn new(device: &wgpu::Device) -> Self {
        let gather =
            ComputeKernel::single(device, "reorder", shader_source!("reorder.wgsl"), &GATHER);
        let affine = ComputeKernel::single(
            device,
            "reorder_affine",
            shader_source!("reorder_affine.wgsl"),
            &AFFINE,
        );
        let restore = ComputeKernel::single(
            device,
            "reorder_restore",
            shader_source!("reorder_restore.wgsl"),
            &RESTORE,
        );
        Self {
            gather,
            affine,
            restore,
        }
    }

    /// Binds params (`particle_count`, `transfer`), `particles.sorted` (as
    /// [`super::bin::BinPass`] leaves it; left as the identity), the one chunk's `positions`,
    /// `velocities` and `affine`, `particles.ids`, and the spare set. `affine` says whether the
    /// affine buffers are real (APIC, [`crate::buffers::Sizes::affine`]); it must agree with the
    /// params' transfer being APIC, which is what the shader tests before moving them. `None`
    /// when the particles have no spare set (several chunks): nothing is reordered.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        particles: &ParticleBuffers,
        affine: bool,
    ) -> Option<ReorderBindings> {
        let spare = particles.spare.as_ref()?;
        let [chunk] = particles.chunks.as_slice() else {
            return None;
        };
        let gather = self.gather.bind(
            device,
            &[
                params,
                &particles.sorted,
                &chunk.positions,
                &chunk.velocities,
                &particles.ids,
                &spare.positions,
                &spare.velocities,
                &spare.ids,
            ],
        );
        let affine_group = self.affine.bind(
            device,
            &[params, &particles.sorted, &chunk.affine, &spare.affine],
        );
        let restore = self.restore.bind(
            device,
            &[
                params,
                &particles.ids,
                &chunk.positions,
                &chunk.velocities,
                &spare.positions,
                &spare.velocities,
            ],
        );
        let n = u64::from(chunk.count);
        let copy = |from: &wgpu::Buffer, to: &wgpu::Buffer, bytes: u64| Copy {
            from: from.clone(),
            to: to.clone(),
            bytes,
        };
        let mut copies = vec![
            copy(&spare.positions, &chunk.positions, 16 * n),
            copy(&spare.velocities, &chunk.velocities, 16 * n),
            copy(&spare.ids, &particles.ids, 4 * n),
        ];
        if affine {
            copies.push(copy(&spare.affine, &chunk.affine, 3 * 16 * n));
        }
        Some(ReorderBindings {
            gather,
            affine: affine_group,
            restore,
            copies,
            count: chunk.count,
        })
    }

    /// Records the reorder of the `bindings.count` particles (`params.particle_count`): the two
    /// gathers into the spare set, then the copy back into the live buffers. After it, slot i holds
    /// the particle that was in slot `sorted[i]`, `ids` follows, and `sorted` is the identity.
    pub fn record(&self, encoder: &mut impl Encoder, bindings: &ReorderBindings) {
        let encoder = &mut encoder.timed();
        self.gather
            .record(encoder, &bindings.gather, bindings.count);
        self.affine
            .record(encoder, &bindings.affine, bindings.count);
        for c in &bindings.copies {
            if c.bytes > 0 {
                encoder.copy_buffer_to_buffer(&c.from, 0, &c.to, 0, c.bytes);
            }
        }
    }

    /// Records the frame output: positions and velocities scattered into the spare set in the
    /// original order (`spare[ids[p]] = live[p]`). The live buffers are not changed; the spare set
    /// is overwritten by the next reorder.
    pub fn record_restore(&self, encoder: &mut impl Encoder, bindings: &ReorderBindings) {
        self.restore
            .record(encoder, &bindings.restore, bindings.count);
    }
}
