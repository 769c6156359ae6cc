// Ghost-fluid free surface, part 1: the particle level set φ at the cell centres (m, negative in the liquid).
//
// Twin: surge_cpu::ghost::cell_phi (the definition, its constants and why). φ(x) = |x − x̄| − r, x̄ the mean of the
// particles within R of the cell centre x weighted by (1 − d²/R²)³, gathered from the cell's 3×3×3 neighbourhood
// of stable bins (cell_offset, sorted) in the CPU's order (z, then y, then x offsets −1, 0, 1, then bin order); a
// neighbour beyond a domain wall is the mirror image of the cell inside it. Only the surface band (fluid cells
// with an air face-neighbour, air cells with a fluid one) is searched; other cells get −r (fluid, solid) or R − r
// (air), as does a band cell with no particle within R.
//
// Particle chunks: `accumulate` runs once per chunk, in chunk order, adding the chunk's own particles to the
// running sums (Σw·(x_p − x), Σw) in `acc` (offsets from the cell centre x, as on the CPU: they round finer) (the first chunk starts from 0); `finish` then turns the sums into φ.

struct Ghost {
    radius: f32,        // r, m
    kernel_radius: f32, // R, m
    theta_min: f32,     // surge_cpu::ghost::THETA_MIN
    pad: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> ghost: Ghost;
@group(0) @binding(2) var<storage, read> cell_type: array<u32>;
@group(0) @binding(3) var<storage, read> positions: array<vec4<f32>>; // the chunk's, world metres
@group(0) @binding(4) var<storage, read> cell_offset: array<u32>;     // bin starts, cells + 1
@group(0) @binding(5) var<storage, read> sorted: array<u32>;          // global particle ids by cell
@group(0) @binding(6) var<storage, read_write> acc: array<vec4<f32>>; // (Σw·(x_p − x), Σw) per cell
@group(0) @binding(7) var<uniform> chunk: Chunk;
@group(0) @binding(8) var<storage, read_write> phi: array<f32>;

// Whether cell c (coordinates q) lies in the surface band.
fn in_band(c: u32, q: vec3<u32>) -> bool {
    let t = cell_type[c];
    var other = CELL_AIR;
    if t == CELL_AIR {
        other = CELL_FLUID;
    } else if t != CELL_FLUID {
        return false;
    }
    var n = cell_neighbours(params.dims, c, q);
    for (var i = 0u; i < 6u; i++) {
        if n[i] != NO_CELL && cell_type[n[i]] == other {
            return true;
        }
    }
    return false;
}

fn centre(q: vec3<u32>) -> vec3<f32> {
    return (vec3<f32>(q) + vec3<f32>(0.5)) * params.dx;
}

@compute @workgroup_size(WG)
fn accumulate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    let q = cell_coords(params.dims, c);
    if !in_band(c, q) {
        return;
    }
    let d = vec3<i32>(params.dims.xyz);
    let x = centre(q);
    let extent = vec3<f32>(params.dims.xyz) * params.dx;
    let inv_r2 = 1.0 / (ghost.kernel_radius * ghost.kernel_radius);
    let first = chunk.first;
    let end_p = chunk.first + chunk.count;
    var sum = vec4<f32>(0.0);
    if chunk.index > 0u {
        sum = acc[c];
    }
    for (var oz = -1; oz <= 1; oz++) {
        for (var oy = -1; oy <= 1; oy++) {
            for (var ox = -1; ox <= 1; ox++) {
                var n = vec3<i32>(q) + vec3<i32>(ox, oy, oz);
                var mirror = vec3<i32>(0);
                for (var a = 0u; a < 3u; a++) {
                    if n[a] < 0 {
                        n[a] = 0;
                        mirror[a] = -1;
                    } else if n[a] >= d[a] {
                        n[a] = d[a] - 1;
                        mirror[a] = 1;
                    }
                }
                let cell = cell_index(params.dims, vec3<u32>(n));
                let end = cell_offset[cell + 1u];
                for (var s = cell_offset[cell]; s < end; s++) {
                    let global = sorted[s];
                    if global < first {
                        continue;
                    }
                    if global >= end_p {
                        break;
                    }
                    var xp = positions[global - first].xyz;
                    for (var a = 0u; a < 3u; a++) {
                        if mirror[a] == -1 {
                            xp[a] = -xp[a];
                        } else if mirror[a] == 1 {
                            xp[a] = 2.0 * extent[a] - xp[a];
                        }
                    }
                    let e = xp - x;
                    let r2 = (e.x * e.x + e.y * e.y + e.z * e.z) * inv_r2;
                    if r2 < 1.0 {
                        let s1 = 1.0 - r2;
                        let w = s1 * s1 * s1;
                        sum += vec4<f32>(w * e, w);
                    }
                }
            }
        }
    }
    acc[c] = sum;
}

@compute @workgroup_size(WG)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    let q = cell_coords(params.dims, c);
    let far = ghost.kernel_radius - ghost.radius;
    if !in_band(c, q) {
        phi[c] = select(-ghost.radius, far, cell_type[c] == CELL_AIR);
        return;
    }
    let s = acc[c];
    if s.w > 0.0 {
        phi[c] = length(s.xyz / s.w) - ghost.radius;
    } else {
        phi[c] = far;
    }
}
