// Pass 2f, reorder (second half): gathers the APIC affine vectors into cell order in the spare buffer, then makes the bins name the new slots (sorted[i] = i).
//
// Twin: dst[a·n + i] = src[a·n + sorted[i]] for the blocks a = u, v, w (block stride n, the
// particle count), then sorted = 0, 1, … n − 1. Runs after reorder.wgsl (which still needs the old
// `sorted`); a separate kernel because the whole gather in one would bind nine storage buffers,
// one more than wgpu's default `max_storage_buffers_per_shader_stage`. Each thread reads and
// writes only its own slot of `sorted`. Without APIC the affine buffers are 16-byte stand-ins and
// are not touched.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> sorted: array<u32>;          // slot -> old index; left as slot -> slot
@group(0) @binding(2) var<storage, read> affine: array<vec4<f32>>;          // old order, 1/s, 3 blocks
@group(0) @binding(3) var<storage, read_write> out_affine: array<vec4<f32>>; // cell order, 1/s, 3 blocks

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = thread_index(gid);
    let n = params.particle_count;
    if i >= n {
        return;
    }
    let p = sorted[i];
    if params.transfer == TRANSFER_APIC {
        for (var a = 0u; a < 3u; a++) {
            out_affine[a * n + i] = affine[a * n + p];
        }
    }
    // After the gather the particles of cell c occupy slots cell_offset[c] .. cell_offset[c + 1]
    // in the same order as before, so the bins become the identity.
    sorted[i] = i;
}
