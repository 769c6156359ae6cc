// Pass 2b, bin scan: exclusive prefix sum of the per-cell counts into the bin offsets (cells + 1 entries), multi-level.
//
// Twin: the prefix-sum loop of surge_cpu::bin::bin_particles. Level 0 scans `cell_count` in blocks
// of WG cells into `cell_offset` and writes each block's total to level 1 of `scan_partials`; level
// l ≥ 1 scans its own partials in place and writes its block totals to level l + 1, until a level fits
// one workgroup (its total is the particle count, written to cell_offset[cells]). `add` then walks
// back down, adding each scanned block total to its block. LEVEL is a pipeline override constant, so
// one pipeline per level; level sizes follow from the cell count alone:
// n_0 = cells, n_(l+1) = ceil(n_l / WG), level l ≥ 1 stored at sum_(m=1)^(l−1) n_m in scan_partials
// (the layout buffers::Sizes::partial_words sizes).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_count: array<u32>;
@group(0) @binding(2) var<storage, read_write> cell_offset: array<u32>;
@group(0) @binding(3) var<storage, read_write> scan_partials: array<u32>;

override LEVEL: u32 = 0u;

var<workgroup> block: array<u32, WG>;

// Elements of level l.
fn level_len(l: u32) -> u32 {
    var n = params.dims.w;
    for (var m = 0u; m < l; m++) {
        n = (n + WG - 1u) / WG;
    }
    return n;
}

// Start of level l (l ≥ 1) in scan_partials.
fn level_start(l: u32) -> u32 {
    var n = params.dims.w;
    var start = 0u;
    for (var m = 1u; m < l; m++) {
        n = (n + WG - 1u) / WG;
        start += n;
    }
    return start;
}

fn load(l: u32, i: u32) -> u32 {
    if l == 0u {
        return cell_count[i];
    }
    return scan_partials[level_start(l) + i];
}

fn store(l: u32, i: u32, value: u32) {
    if l == 0u {
        cell_offset[i] = value;
    } else {
        scan_partials[level_start(l) + i] = value;
    }
}

@compute @workgroup_size(WG)
fn scan(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = thread_index(gid);
    let group = i / WG;
    let n = level_len(LEVEL);
    var value = 0u;
    if i < n {
        value = load(LEVEL, i);
    }
    block[lid] = value;
    workgroupBarrier();
    // Inclusive Hillis–Steele scan of the block (integer sums: exact in any order).
    for (var d = 1u; d < WG; d = d << 1u) {
        var add = 0u;
        if lid >= d {
            add = block[lid - d];
        }
        workgroupBarrier();
        block[lid] += add;
        workgroupBarrier();
    }
    if i < n {
        store(LEVEL, i, block[lid] - value);
    }
    if lid == WG - 1u {
        let total = block[WG - 1u];
        if group < (n + WG - 1u) / WG {
            scan_partials[level_start(LEVEL + 1u) + group] = total;
        }
        if n <= WG && group == 0u {
            // The top level: one block whose total is the number of binned particles.
            cell_offset[params.dims.w] = total;
        }
    }
}

// Adds the scanned block totals of level LEVEL (≥ 1) to the elements of level LEVEL − 1.
@compute @workgroup_size(WG)
fn add(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = thread_index(gid);
    let below = LEVEL - 1u;
    if i >= level_len(below) {
        return;
    }
    let offset = scan_partials[level_start(LEVEL) + i / WG];
    if below == 0u {
        cell_offset[i] += offset;
    } else {
        let at = level_start(below) + i;
        scan_partials[at] += offset;
    }
}
