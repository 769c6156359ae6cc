// End of substep, emitters and sinks: sinks compact the particles stably, emitters append their batch, nozzles set the velocity inside active emitters.
//
// Twin: surge_cpu::emit::end_of_substep (sinks, then emitters, then nozzles). One chunk (the host
// refuses several): `positions`, `velocities` and `affine` are its buffers, capacity
// `step.capacity`, the affine blocks `step.capacity` apart (chunk.count). The live count is
// `params.particle_count`; after each change the host copies `state[STATE_LIVE]` into it.
//
// Sinks (entries flag_scan, scan_top, scatter): keep flags, scanned per workgroup into `offsets`
// with the block totals in `block_sums`; scan_top scans the block totals in one workgroup and
// writes the survivors' count; scatter writes each survivor to its rank in the spare buffers,
// which the host copies back. Integer scans only, survivors keep their order: the CPU's.
// Emitters (append, append_count): the host computed the batch (positions at t1, velocity) with
// the CPU's own function and uploaded it; append writes it after the live particles.
//
// Region tests run in f32 on positions that are f32 anyway. A box's bounds are the smallest f32
// not below the f64 bound, so `x >= lo && x < hi` is exactly the CPU's f64 test; a sphere's
// |x − c|² < r² is evaluated in f32 and may differ from the CPU's f64 test for particles within
// a few ulps of its surface.

struct Step {
    batch_offset: u32,  // first batch entry of this substep (entries are position, velocity pairs)
    batch_len: u32,     // particles emitted in this substep
    sink_mask: u32,     // bit s: sink s active in this substep
    emitter_mask: u32,  // bit e: emitter e active in this substep
    substep: u32,       // substep index within the frame (reported on overflow)
    capacity: u32,      // particle capacity (buffers' length, affine block stride)
    sinks: u32,         // sink regions, at regions[0 .. sinks]; emitters follow
    emitters: u32,
}

// A region: kind 0 box [lo, hi), kind 1 sphere (centre lo.xyz, squared radius hi.x).
struct Region {
    lo: vec4<f32>,       // w: kind
    hi: vec4<f32>,
    velocity: vec4<f32>, // emitters: m/s
}

const STATE_LIVE: u32 = 0u;      // live particles
const STATE_OVERFLOW: u32 = 1u;  // 1 once an emission did not fit
const STATE_NEEDED: u32 = 2u;    // particles the first overflowing emission would have made
const STATE_SUBSTEP: u32 = 3u;   // its substep

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> step: Step;
@group(0) @binding(2) var<storage, read> regions: array<Region>;
@group(0) @binding(3) var<storage, read_write> positions: array<vec4<f32>>;   // world metres
@group(0) @binding(4) var<storage, read_write> velocities: array<vec4<f32>>;  // m/s
@group(0) @binding(5) var<storage, read_write> affine: array<vec4<f32>>;      // 1/s, 3 blocks
@group(0) @binding(6) var<storage, read_write> spare_positions: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> spare_velocities: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> spare_affine: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> offsets: array<u32>;
@group(0) @binding(10) var<storage, read_write> block_sums: array<u32>;
@group(0) @binding(11) var<storage, read_write> state: array<u32>;
@group(0) @binding(12) var<storage, read> batch: array<vec4<f32>>;

var<workgroup> block: array<u32, WG>;

fn inside(r: Region, x: vec3<f32>) -> bool {
    if r.lo.w == 0.0 {
        return all(x >= r.lo.xyz) && all(x < r.hi.xyz);
    }
    let d = x - r.lo.xyz;
    return dot(d, d) < r.hi.x;
}

// Whether live particle p survives the active sinks.
fn keeps(p: u32) -> bool {
    let x = positions[p].xyz;
    for (var s = 0u; s < step.sinks; s++) {
        if (step.sink_mask & (1u << s)) != 0u && inside(regions[s], x) {
            return false;
        }
    }
    return true;
}

// Inclusive Hillis–Steele scan of `block` (integer sums: exact in any order).
fn scan_block(lid: u32) {
    for (var d = 1u; d < WG; d = d << 1u) {
        var add = 0u;
        if lid >= d {
            add = block[lid - d];
        }
        workgroupBarrier();
        block[lid] += add;
        workgroupBarrier();
    }
}

// Keep flags, scanned per workgroup: offsets[p] = survivors before p in its block.
@compute @workgroup_size(WG)
fn flag_scan(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let p = thread_index(gid);
    let n = params.particle_count;
    var keep = 0u;
    if p < n && keeps(p) {
        keep = 1u;
    }
    block[lid] = keep;
    workgroupBarrier();
    scan_block(lid);
    if p < n {
        offsets[p] = block[lid] - keep;
    }
    if lid == WG - 1u && p - lid < n {
        block_sums[p / WG] = block[WG - 1u];
    }
}

// Exclusive scan of the block totals in one workgroup (each thread a contiguous run of blocks);
// the total is the survivors' count.
@compute @workgroup_size(WG)
fn scan_top(@builtin(local_invocation_index) lid: u32) {
    let blocks = (params.particle_count + WG - 1u) / WG;
    let per = (blocks + WG - 1u) / WG;
    let begin = min(lid * per, blocks);
    let end = min(begin + per, blocks);
    var sum = 0u;
    for (var b = begin; b < end; b++) {
        sum += block_sums[b];
    }
    block[lid] = sum;
    workgroupBarrier();
    scan_block(lid);
    var run = block[lid] - sum;
    for (var b = begin; b < end; b++) {
        let t = block_sums[b];
        block_sums[b] = run;
        run += t;
    }
    if lid == WG - 1u {
        state[STATE_LIVE] = block[WG - 1u];
    }
}

// Each survivor to its rank in the spare buffers.
@compute @workgroup_size(WG)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = thread_index(gid);
    if p >= params.particle_count || !keeps(p) {
        return;
    }
    let dst = block_sums[p / WG] + offsets[p];
    spare_positions[dst] = positions[p];
    spare_velocities[dst] = velocities[p];
    if params.transfer == TRANSFER_APIC {
        for (var a = 0u; a < 3u; a++) {
            spare_affine[a * step.capacity + dst] = affine[a * step.capacity + p];
        }
    }
}

// The substep's batch after the live particles (only what fits; append_count flags the rest).
@compute @workgroup_size(WG)
fn append(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = thread_index(gid);
    let dst = params.particle_count + i;
    if i >= step.batch_len || dst >= step.capacity {
        return;
    }
    let at = 2u * (step.batch_offset + i);
    positions[dst] = vec4<f32>(batch[at].xyz, 1.0);
    velocities[dst] = vec4<f32>(batch[at + 1u].xyz, 0.0);
    if params.transfer == TRANSFER_APIC {
        for (var a = 0u; a < 3u; a++) {
            affine[a * step.capacity + dst] = vec4<f32>(0.0);
        }
    }
}

// The live count after the batch, or (the count unchanged) the overflow flag with the count needed.
@compute @workgroup_size(1)
fn append_count() {
    let needed = state[STATE_LIVE] + step.batch_len;
    if needed > step.capacity || needed < step.batch_len {
        if state[STATE_OVERFLOW] == 0u {
            state[STATE_OVERFLOW] = 1u;
            state[STATE_NEEDED] = needed;
            state[STATE_SUBSTEP] = step.substep;
        }
    } else {
        state[STATE_LIVE] = needed;
    }
}

// Nozzles: live particles inside an active emitter take its velocity (the last emitter wins) and
// a zero affine part.
@compute @workgroup_size(WG)
fn nozzle(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = thread_index(gid);
    if p >= params.particle_count {
        return;
    }
    let x = positions[p].xyz;
    for (var k = step.emitters; k > 0u; k--) {
        let e = k - 1u;
        if (step.emitter_mask & (1u << e)) != 0u && inside(regions[step.sinks + e], x) {
            velocities[p] = vec4<f32>(regions[step.sinks + e].velocity.xyz, 0.0);
            if params.transfer == TRANSFER_APIC {
                for (var a = 0u; a < 3u; a++) {
                    affine[a * step.capacity + p] = vec4<f32>(0.0);
                }
            }
            return;
        }
    }
}
