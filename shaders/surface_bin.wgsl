// Surface pass 1, particle bins: a stable counting sort of the particles into bins of at least half the kernel radius (SurfaceParams::bin_size; count, then scatter, then sort).
//
// Twin: surge_io::surface::level_set's `Bins` (bins of floor(L / (R/2)) per axis, edge L / n, clamped
// coordinates). `count` writes each particle's bin and counts them (integer atomics: exact in any
// order); the host scans the counts into bin_offset (bins + 1 entries, with bin_scan.wgsl);
// `scatter` drops each particle's slot into its bin at an atomic cursor (scheduling order);
// `sort` then orders each bin by the key ids[slot] (the particle's original index), so every bin
// lists its particles as the CPU's `Bins` does for the particles in their original order, and the
// float sums of surface_phi.wgsl run in the CPU's order whatever the slot order. bin_count and
// bin_cursor must be zero on entry (the host clears them). One layout for the three entries.
//
// `Surface` (binding 0), bin_coord and the node helpers: shared/surface.wgsl, prepended by the host.

@group(0) @binding(1) var<storage, read> positions: array<vec4<f32>>;  // world metres, by slot
@group(0) @binding(2) var<storage, read> ids: array<u32>;              // slot -> sort key
@group(0) @binding(3) var<storage, read_write> bin_of: array<u32>;
@group(0) @binding(4) var<storage, read_write> bin_count: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read> bin_offset: array<u32>;
@group(0) @binding(6) var<storage, read_write> bin_cursor: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read_write> sorted: array<u32>;     // slots, bin by bin

@compute @workgroup_size(WG)
fn count(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = thread_index(gid);
    if p >= surface.particle_count {
        return;
    }
    let x = positions[p].xyz;
    let b = bin_coord(x.x, 0u) + surface.bins.x * (bin_coord(x.y, 1u) + surface.bins.y * bin_coord(x.z, 2u));
    bin_of[p] = b;
    atomicAdd(&bin_count[b], 1u);
}

@compute @workgroup_size(WG)
fn scatter(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = thread_index(gid);
    if p >= surface.particle_count {
        return;
    }
    let b = bin_of[p];
    sorted[bin_offset[b] + atomicAdd(&bin_cursor[b], 1u)] = p;
}

// Insertion sort of each bin by ids[slot] (bins hold a few particles each).
@compute @workgroup_size(WG)
fn sort(@builtin(global_invocation_id) gid: vec3<u32>) {
    let b = thread_index(gid);
    if b >= surface.bins.w {
        return;
    }
    let start = bin_offset[b];
    let end = bin_offset[b + 1u];
    for (var i = start + 1u; i < end; i++) {
        let slot = sorted[i];
        let key = ids[slot];
        var j = i;
        while j > start {
            let prev = sorted[j - 1u];
            if ids[prev] < key {
                break;
            }
            sorted[j] = prev;
            j -= 1u;
        }
        sorted[j] = slot;
    }
}
