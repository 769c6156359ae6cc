// The Krylov solvers' reductions: composed after the prelude (common.wgsl) for pressure_control.wgsl,
// pressure_pcg.wgsl, viscosity.wgsl and reduce.wgsl (crates/surge-gpu/src/shader.rs, `headers`). It names no
// binding, so every pass that reduces over cells or faces shares one tree and one level layout.
//
// A producing kernel (a dot product, a residual norm) reduces each workgroup of WG values in workgroup memory and
// writes one partial per workgroup: level 1. While a level holds more than WG partials, reduce.wgsl (or the
// viscosity solve's own `reduce`, whose partials are pairs) reduces it into the next, WG at a time; the last level
// (at most WG partials) is reduced inside the single-workgroup kernel that uses the result. Every pairing is fixed,
// so a result is bit-identical run to run. Maxima are taken over the u32 bits of |x|, which order like the values
// for non-negative floats and put NaN (0x7fc00000) above +inf: a NaN cannot hide, whatever the compiler assumes
// about NaN in float comparisons.

const NON_FINITE: u32 = 0x7f800000u; // bits of +inf; |x| bits at or above it are inf or NaN

// One pair per thread: (bits of an f32 sum, u32 max). A plain sum or max uses one half of it.
var<workgroup> tree: array<vec2<u32>, WG>;
// A word thread 0 read for the whole workgroup (see `stopped` in cg.wgsl, `flag_set` in pressure_control.wgsl).
var<workgroup> wg_flag: u32;

// Bits of |v|: non-negative floats order like their bits, NaN above +inf.
fn abs_bits(v: f32) -> u32 {
    return bitcast<u32>(v) & 0x7fffffffu;
}

fn non_finite(v: f32) -> bool {
    return abs_bits(v) >= NON_FINITE;
}

// Workgroup (sum of the f32 bits in x, max of y) with a fixed pairing; every thread gets the result.
fn tree_pair(lid: u32, v: vec2<u32>) -> vec2<u32> {
    tree[lid] = v;
    workgroupBarrier();
    for (var h = WG / 2u; h > 0u; h = h / 2u) {
        if lid < h {
            let a = tree[lid];
            let o = tree[lid + h];
            tree[lid] = vec2<u32>(bitcast<u32>(bitcast<f32>(a.x) + bitcast<f32>(o.x)), max(a.y, o.y));
        }
        workgroupBarrier();
    }
    return tree[0];
}

// Workgroup sum (the pairing of `tree_pair`); every thread gets the total.
fn tree_sum(lid: u32, v: f32) -> f32 {
    return bitcast<f32>(tree_pair(lid, vec2<u32>(bitcast<u32>(v), 0u)).x);
}

// Workgroup max of u32 bits; every thread gets it.
fn tree_max(lid: u32, v: u32) -> u32 {
    return tree_pair(lid, vec2<u32>(0u, v)).y;
}

// (offset, size) of level `l` ≥ 1 of a reduction over `count` values: level 1 has ceil(count / WG) partials at
// offset 0, each next level ceil(previous / WG) right after it.
fn level_span(count: u32, l: u32) -> vec2<u32> {
    var size = (count + WG - 1u) / WG;
    var offset = 0u;
    for (var i = 1u; i < l; i++) {
        offset += size;
        size = (size + WG - 1u) / WG;
    }
    return vec2<u32>(offset, size);
}

// (offset, size) of the last level of a reduction over `count` values: the first level of at most WG partials.
fn top_span(count: u32) -> vec2<u32> {
    var size = (count + WG - 1u) / WG;
    var offset = 0u;
    while size > WG {
        offset += size;
        size = (size + WG - 1u) / WG;
    }
    return vec2<u32>(offset, size);
}

// The level-1 slot of workgroup `wid` in a reduction over `count` values, or `NO_PARTIAL` where this thread writes
// none: only thread 0 writes, and the padded last row of a 2D dispatch has groups beyond the level.
const NO_PARTIAL: u32 = 0xffffffffu;
fn partial_slot(lid: u32, wid: vec3<u32>, count: u32) -> u32 {
    let g = wid.x + wid.y * ROW_GROUPS;
    if lid == 0u && g < (count + WG - 1u) / WG {
        return g;
    }
    return NO_PARTIAL;
}
