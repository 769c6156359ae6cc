// Pass 2a, bin count: the cell of every particle (clamped floor of x/dx) and the per-cell particle counts.
//
// Twin: surge_cpu::bin::cell_of and the counting loop of surge_cpu::bin::bin_particles. Integer
// atomics only: the counts do not depend on scheduling. cell_count must be zero on entry (the host
// clears it in BinPass::record). One dispatch per particle chunk: `positions` is the chunk's
// (local index), `cell_of` is global (chunk.first + local).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> positions: array<vec4<f32>>;  // world metres
@group(0) @binding(2) var<storage, read_write> cell_of: array<u32>;
@group(0) @binding(3) var<storage, read_write> cell_count: array<atomic<u32>>;
@group(0) @binding(4) var<uniform> chunk: Chunk;

// Cell coordinate along one axis: floor(x·inv_dx) clamped into [0, n − 1]. The float is clamped
// before the conversion (as Rust's `max(0.0) as usize` then `min(n − 1)` do), so that positions far
// outside the grid, ±Inf included, land in the boundary cells.
fn cell_coord(x: f32, n: u32) -> u32 {
    let g = max(floor(x * params.inv_dx), 0.0);
    return min(u32(min(g, 4294967040.0)), n - 1u);
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let l = thread_index(gid);
    // chunk.count is the chunk's capacity; params.particle_count the live particles (emitters, sinks).
    if l >= chunk.count || chunk.first + l >= params.particle_count {
        return;
    }
    let x = positions[l].xyz;
    let c = vec3<u32>(
        cell_coord(x.x, params.dims.x),
        cell_coord(x.y, params.dims.y),
        cell_coord(x.z, params.dims.z),
    );
    let cell = cell_index(params.dims, c);
    cell_of[chunk.first + l] = cell;
    atomicAdd(&cell_count[cell], 1u);
}
