// Pass 2e, reorder: gathers positions, velocities and original ids into cell order (slot i takes the particle sorted[i]) in the spare buffers.
//
// Twin: a permutation, dst[i] = src[sorted[i]] (the test's `gather` in tests/gpu_reorder.rs). Runs
// after bin_sort, one thread per slot; every thread writes only its own slot, so the result does
// not depend on scheduling. `ids` holds each slot's original particle index (the user's order);
// gathering it with the rest keeps the map. The host then copies the spare buffers back over the
// live ones (ReorderPass::record). One particle chunk only: a gather across chunks would need a
// chunk's buffers to read another's (see passes/reorder.rs).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> sorted: array<u32>;                // slot -> old index, by cell
@group(0) @binding(2) var<storage, read> positions: array<vec4<f32>>;       // old order, world metres
@group(0) @binding(3) var<storage, read> velocities: array<vec4<f32>>;      // old order, m/s
@group(0) @binding(4) var<storage, read> ids: array<u32>;                   // old order
@group(0) @binding(5) var<storage, read_write> out_positions: array<vec4<f32>>;  // cell order
@group(0) @binding(6) var<storage, read_write> out_velocities: array<vec4<f32>>; // cell order
@group(0) @binding(7) var<storage, read_write> out_ids: array<u32>;              // cell order

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = thread_index(gid);
    if i >= params.particle_count {
        return;
    }
    let p = sorted[i];
    out_positions[i] = positions[p];
    out_velocities[i] = velocities[p];
    out_ids[i] = ids[p];
}
