// Pass 2c, bin scatter: writes every particle's index into its cell's bin segment, at a slot from an atomic per-cell cursor.
//
// The slots within a cell come in scheduling order, so the segments are NOT yet ordered: bin_sort.wgsl
// sorts each segment afterwards, which makes the result the CPU's stable order
// (surge_cpu::bin::bin_particles). cell_cursor must be zero on entry (BinPass::record clears it).
// It reads only the unsplit cell_of (global indices), so it runs once over all particles whatever
// the particle chunks.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_of: array<u32>;
@group(0) @binding(2) var<storage, read> cell_offset: array<u32>;
@group(0) @binding(3) var<storage, read_write> cell_cursor: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> sorted: array<u32>;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = thread_index(gid);
    if p >= params.particle_count {
        return;
    }
    let c = cell_of[p];
    let slot = cell_offset[c] + atomicAdd(&cell_cursor[c], 1u);
    sorted[slot] = p;
}
