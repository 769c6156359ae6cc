// Pass 2d, bin sort: sorts each cell's bin segment by original particle id (insertion sort, one thread per cell), making the binning stable.
//
// The key of slot p is ids[p], the particle's index in the user's order (identity until the
// reorder pass permutes the particle arrays; see reorder.wgsl). After this the segments list each
// cell's particles in the order of surge_cpu::bin::CellBins::indices (ascending original index),
// whatever order the atomic scatter produced and however the particles are stored, so the float
// sums of P2G (which gathers in bin order) are reproducible and the same with reordering on or
// off. Segments hold ~particles_per_cell entries, where insertion sort is the cheapest sort.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_offset: array<u32>;
@group(0) @binding(2) var<storage, read_write> sorted: array<u32>;
@group(0) @binding(3) var<storage, read> ids: array<u32>;  // slot -> original index (distinct)

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    let start = cell_offset[c];
    let end = cell_offset[c + 1u];
    for (var i = start + 1u; i < end; i++) {
        let key = sorted[i];
        let id = ids[key];
        var j = i;
        while j > start {
            let prev = sorted[j - 1u];
            if ids[prev] < id {
                break;
            }
            sorted[j] = prev;
            j -= 1u;
        }
        sorted[j] = key;
    }
}
