// Surface pass 3, marching tetrahedra: counts the crossed edges and the triangles of every cube, then writes each vertex and triangle at its scanned index.
//
// Twin: surge_io::surface::march (the Kuhn triangulation: six tetrahedra around each cube's main
// diagonal). The CPU lists vertices in edge-slot order (slot = 7·node + d − 1, d ∈ 1..=7 the
// edge's node offset as bits x = 1, y = 2, z = 4) and triangles in cube order, then tetrahedron
// order. Here `count` writes each node's crossed-edge mask (bit d − 1), its vertex count and the
// triangle count of the cube it is the lower corner of; the host scans both counts (bin_scan.wgsl)
// into vertex_offset and tri_offset, so the vertex of edge (node, d) is vertex_offset[node] plus
// the crossed edges of the node below d, and the whole mesh comes out in the CPU's order, written
// with no atomics. `vertices` and `triangles` then fill the outputs. One layout for the three entries.
//
// `Surface` (binding 0), bin_coord and the node helpers: shared/surface.wgsl, prepended by the host.

@group(0) @binding(1) var<storage, read> phi: array<f32>;                 // m, < 0 inside
@group(0) @binding(2) var<storage, read_write> edge_mask: array<u32>;     // crossed edges, bit d − 1
@group(0) @binding(3) var<storage, read_write> vertex_count: array<u32>;
@group(0) @binding(4) var<storage, read_write> tri_count: array<u32>;
@group(0) @binding(5) var<storage, read> vertex_offset: array<u32>;       // nodes + 1
@group(0) @binding(6) var<storage, read> tri_offset: array<u32>;          // nodes + 1
@group(0) @binding(7) var<storage, read_write> vertices: array<f32>;      // x y z nx ny nz, m
@group(0) @binding(8) var<storage, read_write> triangles: array<u32>;     // 3 vertex indices each

fn bits(d: u32) -> vec3<u32> {
    return vec3<u32>(d & 1u, (d >> 1u) & 1u, (d >> 2u) & 1u);
}

fn inside(n: u32) -> bool {
    return phi[n] < 0.0;
}

// Corners of tetrahedron t, as march.rs's TETS (each positively oriented, corners ordered
// componentwise, so the lower end of an edge is the corner with fewer bits).
fn tet_corners(t: u32) -> vec4<u32> {
    var tets = array<vec4<u32>, 6>(
        vec4<u32>(0u, 1u, 3u, 7u),
        vec4<u32>(0u, 2u, 6u, 7u),
        vec4<u32>(0u, 4u, 5u, 7u),
        vec4<u32>(0u, 1u, 7u, 5u),
        vec4<u32>(0u, 4u, 7u, 6u),
        vec4<u32>(0u, 2u, 7u, 3u),
    );
    return tets[t];
}

// Inside bits of the cube whose lower corner is node c (bit = corner bits x = 1, y = 2, z = 4).
fn cube_mask(c: vec3<u32>) -> u32 {
    var m = 0u;
    for (var k = 0u; k < 8u; k++) {
        m |= select(0u, 1u, inside(node_index(c + bits(k)))) << k;
    }
    return m;
}

// Inside bits of tetrahedron `tet`'s four corners in the cube of mask m.
fn tet_inside(tet: vec4<u32>, m: u32) -> u32 {
    var ins = 0u;
    for (var p = 0u; p < 4u; p++) {
        ins |= ((m >> tet[p]) & 1u) << p;
    }
    return ins;
}

fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// glam's try_normalize: v / |v| when 1 / |v| is finite and positive.
fn normalized(v: vec3<f32>) -> vec4<f32> {
    let rcp = 1.0 / length(v);
    if is_finite(rcp) && rcp > 0.0 {
        return vec4<f32>(v * rcp, 1.0);
    }
    return vec4<f32>(0.0);
}

// Central-difference ∇φ at node c (one-sided on the grid's faces), 1.
fn gradient(c: vec3<u32>) -> vec3<f32> {
    var g = vec3<f32>(0.0);
    for (var a = 0u; a < 3u; a++) {
        let n = surface.nodes[a];
        let lo = select(c[a] - 1u, 0u, c[a] == 0u);
        let hi = min(c[a] + 1u, n - 1u);
        if hi != lo {
            var cl = c;
            var ch = c;
            cl[a] = lo;
            ch[a] = hi;
            g[a] = (phi[node_index(ch)] - phi[node_index(cl)]) / (f32(hi - lo) * surface.origin_spacing.w);
        }
    }
    return g;
}

@compute @workgroup_size(WG)
fn count(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = thread_index(gid);
    if n >= surface.nodes.w {
        return;
    }
    let c = node_coords(n);
    let dims = surface.nodes.xyz;
    var mask = 0u;
    for (var d = 1u; d <= 7u; d++) {
        let e = c + bits(d);
        if all(e < dims) && inside(n) != inside(node_index(e)) {
            mask |= 1u << (d - 1u);
        }
    }
    edge_mask[n] = mask;
    vertex_count[n] = countOneBits(mask);
    var tris = 0u;
    if all(c + vec3<u32>(1u) < dims) {
        let m = cube_mask(c);
        if m != 0u && m != 0xffu {
            for (var t = 0u; t < 6u; t++) {
                let k = countOneBits(tet_inside(tet_corners(t), m));
                if k == 2u {
                    tris += 2u;
                } else if k == 1u || k == 3u {
                    tris += 1u;
                }
            }
        }
    }
    tri_count[n] = tris;
}

@compute @workgroup_size(WG)
fn emit_vertices(@builtin(global_invocation_id) gid: vec3<u32>) {
    let a = thread_index(gid);
    if a >= surface.nodes.w {
        return;
    }
    let mask = edge_mask[a];
    if mask == 0u {
        return;
    }
    let ca = node_coords(a);
    let pa = node_position(ca);
    let ga = gradient(ca);
    let fa = phi[a];
    var v = vertex_offset[a];
    for (var d = 1u; d <= 7u; d++) {
        if (mask & (1u << (d - 1u))) == 0u {
            continue;
        }
        let cb = ca + bits(d);
        let fb = phi[node_index(cb)];
        let t = clamp(fa / (fa - fb), 0.0, 1.0);
        let pb = node_position(cb);
        let p = pa + t * (pb - pa);
        let g = ga * (1.0 - t) + gradient(cb) * t;
        // Outward is where φ grows; a flat φ falls back to the edge direction.
        let toward_out = select(pa - pb, pb - pa, fa < 0.0);
        var normal = normalized(g);
        if normal.w == 0.0 || dot(normal.xyz, toward_out) <= 0.0 {
            normal = normalized(toward_out);
        }
        let o = 6u * v;
        vertices[o] = p.x;
        vertices[o + 1u] = p.y;
        vertices[o + 2u] = p.z;
        vertices[o + 3u] = normal.x;
        vertices[o + 4u] = normal.y;
        vertices[o + 5u] = normal.z;
        v += 1u;
    }
}

// The vertex on the edge between cube corners p and q (corner bits) of the cube at node `base`.
fn edge_vertex(base: u32, p: u32, q: u32) -> u32 {
    var lo = q;
    var hi = p;
    if countOneBits(p) < countOneBits(q) {
        lo = p;
        hi = q;
    }
    let node = base + node_index(bits(lo));
    let d = hi ^ lo;
    return vertex_offset[node] + countOneBits(edge_mask[node] & ((1u << (d - 1u)) - 1u));
}

fn put(at: u32, tri: vec3<u32>) {
    triangles[3u * at] = tri.x;
    triangles[3u * at + 1u] = tri.y;
    triangles[3u * at + 2u] = tri.z;
}

@compute @workgroup_size(WG)
fn emit_triangles(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = thread_index(gid);
    if n >= surface.nodes.w || tri_count[n] == 0u {
        return;
    }
    let m = cube_mask(node_coords(n));
    var at = tri_offset[n];
    for (var t = 0u; t < 6u; t++) {
        let tet = tet_corners(t);
        let ins = tet_inside(tet, m);
        let count = countOneBits(ins);
        if count == 0u || count == 4u {
            continue;
        }
        // An even permutation of the corners that starts with the lone corner (1 or 3 inside) or
        // with the two inside corners: it keeps the tetrahedron's positive orientation
        // (march.rs's tet_triangles).
        var first = ins;
        if count == 3u {
            first = ~ins & 0xfu;
        }
        var order = array<u32, 4>(0u, 0u, 0u, 0u);
        var k = 0u;
        for (var c = 0u; c < 4u; c++) {
            if (first & (1u << c)) != 0u {
                order[k] = c;
                k += 1u;
            }
        }
        for (var c = 0u; c < 4u; c++) {
            if (first & (1u << c)) == 0u {
                order[k] = c;
                k += 1u;
            }
        }
        var inversions = 0u;
        for (var i = 0u; i < 4u; i++) {
            for (var j = i + 1u; j < 4u; j++) {
                inversions += select(0u, 1u, order[i] > order[j]);
            }
        }
        if (inversions & 1u) == 1u {
            let s = order[2];
            order[2] = order[3];
            order[3] = s;
        }
        let a = tet[order[0]];
        let b = tet[order[1]];
        let c = tet[order[2]];
        let d = tet[order[3]];
        if count == 1u {
            put(at, vec3<u32>(edge_vertex(n, a, b), edge_vertex(n, a, c), edge_vertex(n, a, d)));
            at += 1u;
        } else if count == 3u {
            put(at, vec3<u32>(edge_vertex(n, a, b), edge_vertex(n, a, d), edge_vertex(n, a, c)));
            at += 1u;
        } else {
            put(at, vec3<u32>(edge_vertex(n, a, c), edge_vertex(n, a, d), edge_vertex(n, b, d)));
            put(at + 1u, vec3<u32>(edge_vertex(n, a, c), edge_vertex(n, b, d), edge_vertex(n, b, c)));
            at += 2u;
        }
    }
}
