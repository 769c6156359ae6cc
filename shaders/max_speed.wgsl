// Largest particle speed (m/s) for the CFL step: a workgroup max, then one atomicMax of the f32 bits
// into status[STATUS_MAX_SPEED] (max is order-independent, so the result is deterministic).
// One dispatch per particle chunk: `velocities` is the chunk's; the status names a bad particle by
// its original index (`ids`, the user's order).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> velocities: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(3) var<uniform> chunk: Chunk;
@group(0) @binding(4) var<storage, read> ids: array<u32>;  // global slot -> original index

var<workgroup> partial: array<f32, WG>;

@compute @workgroup_size(WG)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let p = thread_index(gid);
    var s = 0.0;
    if p < chunk.count && chunk.first + p < params.particle_count {
        s = length(velocities[p].xyz);
        // NaN compares false everywhere: flag it instead of letting it vanish from the max.
        if !(s <= 3.0e38) {
            atomicOr(&status[STATUS_NAN_VELOCITY], FLAG_NAN);
            atomicMin(&status[STATUS_FIRST_BAD_PARTICLE], ids[chunk.first + p]);
            note_pass(PASS_MAX_SPEED);
            s = 0.0;
        }
    }
    partial[lid] = s;
    workgroupBarrier();
    for (var stride = WG / 2u; stride > 0u; stride = stride / 2u) {
        if lid < stride {
            partial[lid] = max(partial[lid], partial[lid + stride]);
        }
        workgroupBarrier();
    }
    if lid == 0u {
        atomicMax(&status[STATUS_MAX_SPEED], bitcast<u32>(partial[0]));
    }
}

// The first failed check of the frame names its pass: only the first writer's code sticks.
fn note_pass(code: u32) {
    loop {
        let r = atomicCompareExchangeWeak(&status[STATUS_FIRST_PASS], 0u, code);
        if r.exchanged || r.old_value != 0u {
            break;
        }
    }
}
