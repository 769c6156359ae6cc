// Tree reductions of the Krylov solvers: one level of workgroup partials (f32 sums or u32 maxima) into the next.
//
// While a level of a reduction over the cells holds more than WG partials, a dispatch of this file reduces it into
// the next, WG at a time; the last level is reduced inside the single-workgroup kernel that uses the result
// (pressure_control.wgsl, pressure_pcg.wgsl). The level layout, the trees and their fixed pairing are
// shared/krylov.wgsl's.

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
    let total = tree_sum(lid, v);
    let g = wid.x + wid.y * ROW_GROUPS;
    if lid == 0u && g < dst.y {
        partials[dst.x + g] = bitcast<u32>(total);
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
    let total = tree_max(lid, v);
    let g = wid.x + wid.y * ROW_GROUPS;
    if lid == 0u && g < dst.y {
        partials[dst.x + g] = total;
    }
}
