//! Pass 2: bin particles by cell with a stable counting sort (`shaders/bin_count.wgsl`,
//! `bin_scan.wgsl`, `bin_scatter.wgsl`, `bin_sort.wgsl`; CPU twin `surge_cpu::bin::bin_particles`).
//!
//! Count (integer atomics) → multi-level exclusive scan into `cell_offset` → scatter with atomic
//! per-cell cursors → per-cell insertion sort by original particle id (`particles.ids`). The
//! scatter alone is not stable (its slots come in scheduling order); the sort orders each bin as
//! the CPU's `indices` does (ascending original index), so every float sum that gathers over the
//! bins is reproducible, and the same whether the reorder pass ([`super::reorder`]) moved the
//! particles or not. `cell_of` and `sorted` hold global indices (slots), so the result does not
//! depend on how the particles are chunked.

use surge_core::gpu::WORKGROUP_SIZE;

use crate::buffers::{ParticleBuffers, ScratchBuffers};
use crate::kernel::{Binding, ChunkBindGroup, ComputeKernel};
use crate::timestamps::Encoder;
use crate::pass_module;

/// Scan levels the pass supports: level l scans ⌈cells / 256^l⌉ elements, and four levels cover
/// any `u32` cell count (256⁴ = 2³²).
pub const MAX_SCAN_LEVELS: usize = 4;

/// Bind group 0 of `bin_count.wgsl`, in `@binding` order.
pub(crate) const COUNT: [Binding; 5] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [Uniform, ReadOnly, ReadWrite, ReadWrite, Uniform]
};
/// Bind group 0 of `bin_scan.wgsl` (every level), in `@binding` order.
pub(crate) const SCAN: [Binding; 4] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [Uniform, ReadOnly, ReadWrite, ReadWrite]
};
/// Bind group 0 of `bin_scatter.wgsl`, in `@binding` order.
pub(crate) const SCATTER: [Binding; 5] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [Uniform, ReadOnly, ReadOnly, ReadWrite, ReadWrite]
};
/// Bind group 0 of `bin_sort.wgsl`, in `@binding` order.
pub(crate) const SORT: [Binding; 4] = {
    use Binding::{ReadOnly, ReadWrite, Uniform};
    [Uniform, ReadOnly, ReadWrite, ReadOnly]
};

/// Pipelines of the binning pass.
#[derive(Debug)]
pub struct BinPass {
    count: ComputeKernel,
    /// `scan` at level 0 ..= 3 (`LEVEL` override), all on one bind group layout.
    scan: Vec<ComputeKernel>,
    /// `add` at level 1 ..= 3 (index l − 1), same layout as `scan`.
    add: Vec<ComputeKernel>,
    scatter: ComputeKernel,
    sort: ComputeKernel,
}

/// The bind groups of [`BinPass`] for one buffer set, and the counters it clears.
#[derive(Debug)]
pub struct BinBindings {
    /// One per particle chunk.
    count: Vec<ChunkBindGroup>,
    scan: wgpu::BindGroup,
    scatter: wgpu::BindGroup,
    sort: wgpu::BindGroup,
    cell_count: wgpu::Buffer,
    cell_cursor: wgpu::Buffer,
}

/// The pipeline of `entry` at scan level `level`, sharing `base`'s bind group layout so that one
/// bind group serves every level.
fn level_kernel(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    base: &ComputeKernel,
    entry: &str,
    level: usize,
) -> ComputeKernel {
    let label = format!("surge.bin.{entry}.level{level}");
    let constants = [("LEVEL", level as f64)];
    let pipeline =
        crate::kernel::create_pipeline(device, &label, &base.layout, module, entry, &constants);
    ComputeKernel {
        label,
        pipeline,
        layout: base.layout.clone(),
    }
}

/// `bin_scan.wgsl`'s kernels labelled `label`: `scan` at level 0 ..= 3, then `add` at level 1 ..= 3
/// (index l − 1), all on the bind group layout of level 0's `scan`.
pub(crate) fn scan_kernels(
    device: &wgpu::Device,
    label: &str,
) -> (Vec<ComputeKernel>, Vec<ComputeKernel>) {
    let module = pass_module!(device, "bin_scan");
    let scan0 = ComputeKernel::new(device, &module, label, "scan", &SCAN);
    let add = (1..MAX_SCAN_LEVELS)
        .map(|l| level_kernel(device, &module, &scan0, "add", l))
        .collect();
    let upper: Vec<ComputeKernel> = (1..MAX_SCAN_LEVELS)
        .map(|l| level_kernel(device, &module, &scan0, "scan", l))
        .collect();
    (std::iter::once(scan0).chain(upper).collect(), add)
}

/// Element counts of the scan levels of `cells` cells: n₀ = cells, n_(l+1) = ⌈n_l / 256⌉, up to
/// and including the first level that fits one workgroup.
pub fn scan_levels(cells: u32) -> Vec<u32> {
    let mut levels = vec![cells];
    let mut n = cells;
    while n > WORKGROUP_SIZE {
        n = n.div_ceil(WORKGROUP_SIZE);
        levels.push(n);
    }
    levels
}

impl BinPass {
    /// Compiles the pass (its five shaders, the scan at every level).
    pub fn new(device: &wgpu::Device) -> Self {
        let count_module = pass_module!(device, "bin_count");
        let count = ComputeKernel::new(device, &count_module, "bin_count", "main", &COUNT);
        let (scan, add) = scan_kernels(device, "bin_scan");
        let scatter_module =
            pass_module!(device, "bin_scatter");
        let scatter = ComputeKernel::new(device, &scatter_module, "bin_scatter", "main", &SCATTER);
        let sort_module = pass_module!(device, "bin_sort");
        let sort = ComputeKernel::new(device, &sort_module, "bin_sort", "main", &SORT);
        Self {
            count,
            scan,
            add,
            scatter,
            sort,
        }
    }

    /// Binds params (`dims`, `inv_dx`, `particle_count`), every chunk's `positions` (read, world
    /// metres; the count runs one dispatch per chunk), and writes `particles.cell_of`,
    /// `particles.sorted` (each bin ordered by `particles.ids`, read), `scratch.cell_offset`
    /// (cells + 1 entries: bin starts, then the particle count), using `scratch.cell_count`, `scratch.cell_cursor` and
    /// `scratch.scan_partials` as work space. Nothing needs clearing first: [`Self::record`] clears
    /// the counters itself.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        particles: &ParticleBuffers,
        scratch: &ScratchBuffers,
    ) -> BinBindings {
        BinBindings {
            count: self.count.bind_chunks(device, &particles.chunks, |chunk| {
                vec![
                    params,
                    &chunk.positions,
                    &particles.cell_of,
                    &scratch.cell_count,
                    &chunk.info,
                ]
            }),
            scan: self.scan[0].bind(
                device,
                &[
                    params,
                    &scratch.cell_count,
                    &scratch.cell_offset,
                    &scratch.scan_partials,
                ],
            ),
            scatter: self.scatter.bind(
                device,
                &[
                    params,
                    &particles.cell_of,
                    &scratch.cell_offset,
                    &scratch.cell_cursor,
                    &particles.sorted,
                ],
            ),
            sort: self.sort.bind(
                device,
                &[
                    params,
                    &scratch.cell_offset,
                    &particles.sorted,
                    &particles.ids,
                ],
            ),
            cell_count: scratch.cell_count.clone(),
            cell_cursor: scratch.cell_cursor.clone(),
        }
    }

    /// Records the whole sort for `particles` particles on `cells` cells (`params.particle_count`,
    /// `params.dims.w`): clears the counters, counts (one dispatch per particle chunk), scans level
    /// by level up and back down, scatters (one dispatch over all particles: it reads only the
    /// unsplit `cell_of`), sorts each bin.
    pub fn record(
        &self,
        encoder: &mut impl Encoder,
        bindings: &BinBindings,
        particles: u32,
        cells: u32,
    ) {
        let encoder = &mut encoder.timed();
        encoder.clear_buffer(&bindings.cell_count, 0, None);
        encoder.clear_buffer(&bindings.cell_cursor, 0, None);
        self.count.record_chunks(encoder, &bindings.count);
        let levels = scan_levels(cells);
        let used = levels.len().min(MAX_SCAN_LEVELS);
        for (l, &n) in levels.iter().enumerate().take(used) {
            self.scan[l].record(encoder, &bindings.scan, n);
        }
        for l in (1..used).rev() {
            self.add[l - 1].record(encoder, &bindings.scan, levels[l - 1]);
        }
        self.scatter.record(encoder, &bindings.scatter, particles);
        self.record_sort(encoder, bindings, cells);
    }

    /// Records only the last stage: sorts each bin segment of `particles.sorted` (as delimited by
    /// `scratch.cell_offset`) by original particle id (`particles.ids`). [`Self::record`] ends with it; on its own it serves
    /// tests (the atomic scatter happens to come out in order on some adapters) and callers that
    /// fill the bins by other means.
    pub fn record_sort(&self, encoder: &mut impl Encoder, bindings: &BinBindings, cells: u32) {
        self.sort.record(encoder, &bindings.sort, cells);
    }
}
