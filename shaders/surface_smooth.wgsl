// Surface pass 2b, level-set smoothing: one axis of the separable filter (w, 1 − 2w, w), and the domain box cap.
//
// Twin: surge_io::surface::particle_level_set (its `smooth_pass` and the box cap after it). φ is sampled without
// the box by surface_phi.wgsl, filtered `SurfaceParams::smoothing` times along x, then y, then z (each axis reads
// `src` and writes `dst`; the host copies dst back into src between axes), edges replicated, and then `walls`
// caps it: φ ← max(min(φ, φ_raw + keep), box(x)), box(x) the max-norm signed distance to [0, domain]. The filter keeps a linear
// field as it is, so a flat surface stays where it was; it removes the bumps of the particles' jitter.
//
// `Surface` (binding 0) and the node helpers: shared/surface.wgsl, prepended by the host.

@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> raw: array<f32>; // φ as surface_phi.wgsl sampled it
@group(0) @binding(3) var<storage, read_write> dst: array<f32>;

// w·(src[n − e] + src[n + e]) + (1 − 2w)·src[n] along `axis` (w = surface.smoothing_weight), the neighbour
// beyond an edge replaced by src[n].
fn filtered(n: u32, axis: u32) -> f32 {
    let c = node_coords(n);
    var stride = 1u;
    if axis >= 1u {
        stride = surface.nodes.x;
    }
    if axis == 2u {
        stride = surface.nodes.x * surface.nodes.y;
    }
    let mid = src[n];
    var lo = mid;
    var hi = mid;
    if c[axis] > 0u {
        lo = src[n - stride];
    }
    if c[axis] + 1u < surface.nodes[axis] {
        hi = src[n + stride];
    }
    let w = surface.smoothing_weight;
    return w * (lo + hi) + (1.0 - 2.0 * w) * mid;
}

@compute @workgroup_size(WG)
fn smooth_x(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = thread_index(gid);
    if n < surface.nodes.w {
        dst[n] = filtered(n, 0u);
    }
}

@compute @workgroup_size(WG)
fn smooth_y(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = thread_index(gid);
    if n < surface.nodes.w {
        dst[n] = filtered(n, 1u);
    }
}

@compute @workgroup_size(WG)
fn smooth_z(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = thread_index(gid);
    if n < surface.nodes.w {
        dst[n] = filtered(n, 2u);
    }
}

// dst = max(min(src, raw + keep), box(x)): the filtered level set, kept from erasing thin features (droplets,
// jets: see SurfaceParams::keep) and capped by the domain box, so every mesh is closed.
@compute @workgroup_size(WG)
fn walls(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = thread_index(gid);
    if n >= surface.nodes.w {
        return;
    }
    let x = node_position(node_coords(n));
    let domain = surface.domain_radius.xyz;
    let w = max(-x, x - domain);
    dst[n] = max(min(src[n], raw[n] + surface.keep), max(w.x, max(w.y, w.z)));
}
