// Pass 3, P2G: each face gathers Σw and Σw·(v_p + c_p·(x_f − x_p)) over the binned particles near it, then stores velocity Σwv/Σw (0 if Σw = 0) and weight Σw.
//
// Twin: surge_cpu::p2g::particles_to_grid (a scatter on the CPU; the contract is the same sums). A
// gather needs no float atomics and sums in a fixed order, so the result is bit-identical run to
// run. One thread per face: u faces, then v, then w, as in the face buffers. Positions are world
// metres; kernel arguments are in cells (grid space, x·inv_dx). Needs the stable bins of bin_*.wgsl
// (cell_offset, sorted). Weight of particle p at face node n: Π_d N((x_p,d·inv_dx − o_d) − n_d), the
// same expression as surge_cpu::kernel::Stencil, factor order wx·(wy·wz) as on the CPU.
//
// Particle chunks: one dispatch per chunk, in chunk order. Chunk c adds only its own particles
// (chunk.first ≤ p < chunk.first + chunk.count; bins are ascending, so the others are skipped at
// the ends of each bin) to running sums: a chunk after the first starts from the Σw·v and Σw the
// previous one left in `velocity` and `weight`, and only the last chunk divides. With one chunk the
// sums start from 0 and run in the CPU's order, as without chunks; with several the additions run
// chunk by chunk (same terms, different rounding).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> positions: array<vec4<f32>>;  // the chunk's, world metres
@group(0) @binding(2) var<storage, read> velocities: array<vec4<f32>>; // the chunk's, m/s
// APIC vectors (1/s): c_u of the chunk's particles, then c_v, then c_w, each block chunk.count long.
@group(0) @binding(3) var<storage, read> affine: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> cell_offset: array<u32>;      // bin starts, cells + 1
@group(0) @binding(5) var<storage, read> sorted: array<u32>;           // global particle ids by cell
@group(0) @binding(6) var<storage, read_write> velocity: array<f32>;   // u, v, w faces (m/s; Σw·v between chunks)
@group(0) @binding(7) var<storage, read_write> weight: array<f32>;     // Σw per face
@group(0) @binding(8) var<uniform> chunk: Chunk;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    var axis = 2u;
    if f < params.face_counts.x {
        axis = 0u;
    } else if f < params.face_counts.x + params.face_counts.y {
        axis = 1u;
    }
    let fd = face_dims(params.dims, axis);
    let local = f - face_base(params.face_counts, axis);
    let node = vec3<u32>(local % fd.x, (local / fd.x) % fd.y, local / (fd.x * fd.y));
    let o = face_offset(axis);
    let nodef = vec3<f32>(node);
    let g = nodef + o;                    // face position, cells
    let xf = g * params.dx;               // face position, m
    let kernel = params.kernel;
    let apic = params.transfer == TRANSFER_APIC;
    let first = chunk.first;
    let end_p = chunk.first + chunk.count;

    // Cells whose particles the kernel can reach from this face: per axis floor(g − r) ..= ceil(g + r) − 1,
    // r the kernel's support (1 linear, 1.5 quadratic), clamped into the grid (particles outside the
    // domain sit in the boundary cells, so clamping loses none).
    let r = select(1.5, 1.0, kernel == KERNEL_LINEAR);
    let top = vec3<i32>(params.dims.xyz) - vec3<i32>(1);
    let lo = clamp(vec3<i32>(floor(g - vec3<f32>(r))), vec3<i32>(0), top);
    let hi = clamp(vec3<i32>(ceil(g + vec3<f32>(r))) - vec3<i32>(1), vec3<i32>(0), top);

    // Visit the cell layers in the CPU scatter's order (phase = k mod colours, then k, then j, i,
    // then bin order), so that both backends add the same terms in the same order.
    let colors = select(4, 3, kernel == KERNEL_LINEAR);
    var sum_w = 0.0;
    var sum_wv = 0.0;
    if chunk.index > 0u {
        sum_wv = velocity[f];
        sum_w = weight[f];
    }
    for (var phase = 0; phase < colors; phase++) {
        for (var k = lo.z; k <= hi.z; k++) {
            if k % colors != phase {
                continue;
            }
            for (var j = lo.y; j <= hi.y; j++) {
                for (var i = lo.x; i <= hi.x; i++) {
                    let cell = cell_index(params.dims, vec3<u32>(vec3<i32>(i, j, k)));
                    let end = cell_offset[cell + 1u];
                    for (var s = cell_offset[cell]; s < end; s++) {
                        let global = sorted[s];
                        if global < first {
                            continue;
                        }
                        if global >= end_p {
                            break;
                        }
                        let p = global - first;
                        let xp = positions[p].xyz;
                        let q = xp * params.inv_dx - o - nodef;
                        let wx = kernel_weight(kernel, q.x);
                        let wy = kernel_weight(kernel, q.y);
                        let wz = kernel_weight(kernel, q.z);
                        let w = wx * (wy * wz);
                        if w <= 0.0 {
                            continue;
                        }
                        var value = velocities[p][axis];
                        if apic {
                            let c = affine[axis * chunk.count + p].xyz;
                            let d = xf - xp;
                            value += c.x * d.x + c.y * d.y + c.z * d.z;
                        }
                        sum_wv += w * value;
                        sum_w += w;
                    }
                }
            }
        }
    }
    if chunk.index + 1u == chunk.chunks {
        velocity[f] = select(0.0, sum_wv / sum_w, sum_w > 0.0);
    } else {
        velocity[f] = sum_wv;
    }
    weight[f] = sum_w;
}
