// Surface pass 2, particle level set: Zhu & Bridson's (2005) φ(x) = |x − x̄(x)| − r on every sample node.
//
// Twin: surge_io::surface::particle_level_set (its `zhu_bridson` and `box_distance`). x̄ is the
// kernel-weighted mean of the particles within the kernel radius R, k(s) = (1 − s²)³ for
// s = |x_p − x| / R < 1, accumulated relative to x; φ = R where no particle lies within R. surface_smooth.wgsl
// then filters φ and caps it by the domain box. A gather: each node
// visits the bins its R-ball touches in z, y, x order and each bin's particles in their sorted
// order (surface_bin.wgsl), the CPU's order, so no float is summed in scheduling order.
//
// `Surface` (binding 0), bin_coord and the node helpers: shared/surface.wgsl, prepended by the host.

@group(0) @binding(1) var<storage, read> positions: array<vec4<f32>>;  // world metres, by slot
@group(0) @binding(2) var<storage, read> sorted: array<u32>;           // slots, bin by bin
@group(0) @binding(3) var<storage, read> bin_offset: array<u32>;       // bins + 1
@group(0) @binding(4) var<storage, read_write> phi: array<f32>;        // m, < 0 inside

fn zhu_bridson(x: vec3<f32>) -> f32 {
    let r = surface.bin_size_kernel.w;
    let inv_r2 = 1.0 / (r * r);
    let lo = vec3<u32>(bin_coord(x.x - r, 0u), bin_coord(x.y - r, 1u), bin_coord(x.z - r, 2u));
    let hi = vec3<u32>(bin_coord(x.x + r, 0u), bin_coord(x.y + r, 1u), bin_coord(x.z + r, 2u));
    var wsum = 0.0;
    var xsum = vec3<f32>(0.0);
    for (var k = lo.z; k <= hi.z; k++) {
        for (var j = lo.y; j <= hi.y; j++) {
            for (var i = lo.x; i <= hi.x; i++) {
                let b = i + surface.bins.x * (j + surface.bins.y * k);
                for (var s = bin_offset[b]; s < bin_offset[b + 1u]; s++) {
                    let d = positions[sorted[s]].xyz - x;
                    let s2 = dot(d, d) * inv_r2;
                    if s2 < 1.0 {
                        let t = 1.0 - s2;
                        let w = t * t * t;
                        wsum += w;
                        xsum += w * d;
                    }
                }
            }
        }
    }
    if wsum > 0.0 {
        return length(xsum / wsum) - surface.domain_radius.w;
    }
    return r;
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = thread_index(gid);
    if n >= surface.nodes.w {
        return;
    }
    phi[n] = zhu_bridson(node_position(node_coords(n)));
}
