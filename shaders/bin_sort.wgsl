// Pass 2d, bin sort: sorts each cell's bin segment by particle index (insertion sort, one thread per cell), making the binning stable.
//
// After this the segments equal surge_cpu::bin::CellBins::indices exactly, whatever order the atomic
// scatter produced, so the float sums of P2G (which gathers in bin order) are reproducible. Segments
// hold ~particles_per_cell entries, where insertion sort is the cheapest sort.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_offset: array<u32>;
@group(0) @binding(2) var<storage, read_write> sorted: array<u32>;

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
        var j = i;
        while j > start && sorted[j - 1u] > key {
            sorted[j] = sorted[j - 1u];
            j -= 1u;
        }
        sorted[j] = key;
    }
}
