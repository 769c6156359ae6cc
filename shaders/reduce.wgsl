// Tree reductions of the pressure solvers: one level of workgroup partials (f32 sums or u32 maxima) into the next.
//
// A producing kernel (a dot product, a residual norm) reduces each workgroup of WG cells in workgroup memory and
// writes one partial per workgroup: level 1. While a level holds more than WG words, a dispatch of this file
// reduces it into the next level, WG words at a time; the last level (at most WG words) is reduced inside the
// single-workgroup kernel that uses the result (pressure_control.wgsl, pressure_pcg.wgsl). Every pairing is fixed,
// so the result is bit-identical run to run. Maxima are taken over the u32 bits of |x|, which order like the
// values for non-negative floats and put NaN (0x7fc00000) above +inf: a NaN cannot hide, whatever the compiler
// assumes about NaN in float comparisons.

// Which level this dispatch reads (1 = the per-workgroup partials of the producing kernel).
struct Level {
    index: u32,
    reserved0: u32,
    reserved1: u32,
    reserved2: u32,
}

@group(0) @binding(0) var<uniform> level: Level;
@group(0) @binding(1) var<uniform> params: Params;
@group(0) @binding(2) var<storage, read_write> partials: array<u32>;

var<workgroup> tree: array<u32, WG>;

// (offset, size) of level `l` >= 1 in `partials` for a reduction over `cells` values: level 1 has
// ceil(cells / WG) words at offset 0, each next level ceil(previous / WG) words right after it.
fn level_span(cells: u32, l: u32) -> vec2<u32> {
    var size = (cells + WG - 1u) / WG;
    var offset = 0u;
    for (var i = 1u; i < l; i++) {
        offset += size;
        size = (size + WG - 1u) / WG;
    }
    return vec2<u32>(offset, size);
}

@compute @workgroup_size(WG)
fn reduce_sum(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let src = level_span(params.dims.w, level.index);
    let dst = level_span(params.dims.w, level.index + 1u);
    let t = thread_index(gid);
    var v = 0.0;
    if t < src.y {
        v = bitcast<f32>(partials[src.x + t]);
    }
    tree[lid] = bitcast<u32>(v);
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s / 2u) {
        if lid < s {
            tree[lid] = bitcast<u32>(bitcast<f32>(tree[lid]) + bitcast<f32>(tree[lid + s]));
        }
        workgroupBarrier();
    }
    let g = wid.x + wid.y * ROW_GROUPS;
    if lid == 0u && g < dst.y {
        partials[dst.x + g] = tree[0];
    }
}

@compute @workgroup_size(WG)
fn reduce_max(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let src = level_span(params.dims.w, level.index);
    let dst = level_span(params.dims.w, level.index + 1u);
    let t = thread_index(gid);
    var v = 0u;
    if t < src.y {
        v = partials[src.x + t];
    }
    tree[lid] = v;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s / 2u) {
        if lid < s {
            tree[lid] = max(tree[lid], tree[lid + s]);
        }
        workgroupBarrier();
    }
    let g = wid.x + wid.y * ROW_GROUPS;
    if lid == 0u && g < dst.y {
        partials[dst.x + g] = tree[0];
    }
}
