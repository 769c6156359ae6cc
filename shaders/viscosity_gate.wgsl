// Pass 6b, implicit viscosity: the gate that turns the CG's indirect dispatches off once the solve has stopped.
//
// Every kernel of a viscosity solve after its setup is dispatched indirectly (dispatch_workgroups_indirect), from
// an entry of `args`, one entry per thread count the iteration uses (the faces, one workgroup, each reduction
// level). After the setup and after every few iterations (passes/viscosity.rs, `GATE_EVERY`) one workgroup of
// this kernel, dispatched directly because it writes the buffer the others are dispatched from, rewrites each
// entry: its full workgroup count while the solve runs, zero once scalars[V_DONE] is set. The recorded iterations
// after convergence are then zero-workgroup dispatches. The kernels still test V_DONE, so what they compute is
// what the direct dispatches computed.
//
// `table` (written by the host when the pass is built): word 0 the number of entries E (at most WG), words 1..3
// unused, then E entries of 4 words (x, y, z workgroups, unused). `args`: E entries of 4 words (x, y, z, unused).

const V_DONE: u32 = 3u; // u32: 1 once the iteration stopped (viscosity.wgsl's word)
const HEADER: u32 = 4u;

@group(0) @binding(0) var<storage, read> scalars: array<u32>;
@group(0) @binding(1) var<storage, read> table: array<u32>;
@group(0) @binding(2) var<storage, read_write> args: array<u32>;

@compute @workgroup_size(WG)
fn gate(@builtin(local_invocation_index) lid: u32) {
    let open = scalars[V_DONE] == 0u;
    if lid < table[0] {
        let e = HEADER + 4u * lid;
        let a = 4u * lid;
        args[a] = select(0u, table[e], open);
        args[a + 1u] = select(0u, table[e + 1u], open);
        args[a + 2u] = select(0u, table[e + 2u], open);
    }
}
