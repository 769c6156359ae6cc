// Pass 9, pressure solve: the gate that turns the solve's indirect dispatches on and off.
//
// Every kernel of the solve after its setup is dispatched indirectly (dispatch_workgroups_indirect), from an entry of
// `args`. Each entry has a condition on the solver's scalar words; after the setup and after every convergence check
// one workgroup of this kernel (dispatched directly: it writes the buffer the others are dispatched from) rewrites
// every entry to its full workgroup count where the condition holds and to zero where it does not. Once the solve is
// done, the rest of the recorded iterations are zero-workgroup dispatches: the GPU schedules no work for them.
//
// `table` (written by the host, see passes/pressure.rs, `GatePlan`): word 0 the number of entries E, word 1 the
// number of gates G the recording has; then E entries of 4 words (x, y, z workgroups, condition); then G rows of
// CONDITIONS words: how many indirect dispatches of each condition the segment after gate g holds. `args`: E entries
// of 4 words (x, y, z, unused), then two counters that add up over a frame: the indirect dispatches the gates enabled
// and the gates that changed any entry (the host reads them with the frame block to count the dispatches that ran).

const SCALAR_DONE: u32 = 4u;
const SCALAR_BNORM: u32 = 5u;
const SCALAR_SINGULAR: u32 = 12u;
const SCALAR_GATE: u32 = 18u;      // u32: gates of this solve run so far (the next gate's index)
const CONDITIONS: u32 = 5u;
const COND_ITERATING: u32 = 0u;    // the solve has not stopped
const COND_SINGULAR_ITERATING: u32 = 1u; // a singular system, not stopped (MGPCG's mean of z)
const COND_SINGULAR: u32 = 2u;     // a singular system (the mean of the solution)
const COND_FINALIZE: u32 = 3u;     // b = 0 or a singular system (the clean-up of p has work)
const COND_UNCONVERGED: u32 = 4u;  // no check accepted the solve (the final report has work)
const HEADER: u32 = 4u;

@group(0) @binding(0) var<storage, read_write> scalars: array<atomic<u32>>;
@group(0) @binding(1) var<storage, read> table: array<u32>;
@group(0) @binding(2) var<storage, read_write> args: array<u32>;

var<workgroup> wg_changed: atomic<u32>;

fn holds(cond: u32) -> bool {
    let done = atomicLoad(&scalars[SCALAR_DONE]) != 0u;
    let singular = atomicLoad(&scalars[SCALAR_SINGULAR]) != 0u;
    switch cond {
        case COND_ITERATING: {
            return !done;
        }
        case COND_SINGULAR_ITERATING: {
            return singular && !done;
        }
        case COND_SINGULAR: {
            return singular;
        }
        case COND_FINALIZE: {
            return singular || atomicLoad(&scalars[SCALAR_BNORM]) == 0u;
        }
        default: {
            return atomicLoad(&scalars[SCALAR_CONVERGED]) == 0u;
        }
    }
}

@compute @workgroup_size(WG)
fn gate(@builtin(local_invocation_index) lid: u32) {
    let entries = table[0];
    let gates = table[1];
    // One entry per thread (the host keeps E ≤ WG).
    if lid < entries {
        let e = HEADER + 4u * lid;
        var open = vec3<u32>(0u, 0u, 0u);
        if holds(table[e + 3u]) {
            open = vec3<u32>(table[e], table[e + 1u], table[e + 2u]);
        }
        let a = 4u * lid;
        if args[a] != open.x || args[a + 1u] != open.y || args[a + 2u] != open.z {
            atomicOr(&wg_changed, 1u);
        }
        args[a] = open.x;
        args[a + 1u] = open.y;
        args[a + 2u] = open.z;
    }
    workgroupBarrier();
    if lid == 0u {
        let g = atomicAdd(&scalars[SCALAR_GATE], 1u);
        var enabled = 0u;
        if g < gates {
            let row = HEADER + 4u * entries + CONDITIONS * g;
            for (var c = 0u; c < CONDITIONS; c = c + 1u) {
                if holds(c) {
                    enabled = enabled + table[row + c];
                }
            }
        }
        let counters = 4u * entries;
        args[counters] = args[counters] + enabled;
        args[counters + 1u] = args[counters + 1u] + atomicLoad(&wg_changed);
    }
}
