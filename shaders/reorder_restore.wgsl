// Frame output, restore: scatters positions and velocities from cell order back to the original particle order (out[ids[p]] = x[p]).
//
// Twin: the inverse permutation (the test's `scatter` in tests/gpu_reorder.rs). `ids` is a
// permutation of 0 .. n − 1 (the reorder gather only moves it), so the writes are disjoint and the
// result does not depend on scheduling. Writes the spare buffers, which the frame ring copies;
// the live buffers are not touched.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> ids: array<u32>;                   // slot -> original index
@group(0) @binding(2) var<storage, read> positions: array<vec4<f32>>;       // cell order, world metres
@group(0) @binding(3) var<storage, read> velocities: array<vec4<f32>>;      // cell order, m/s
@group(0) @binding(4) var<storage, read_write> out_positions: array<vec4<f32>>;  // original order
@group(0) @binding(5) var<storage, read_write> out_velocities: array<vec4<f32>>; // original order

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = thread_index(gid);
    if p >= params.particle_count {
        return;
    }
    let o = ids[p];
    out_positions[o] = positions[p];
    out_velocities[o] = velocities[p];
}
