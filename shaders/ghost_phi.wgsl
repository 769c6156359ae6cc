// Ghost-fluid free surface, part 1: the particle level set φ at the cell centres (m, negative in the liquid).
//
// Twin: surge_cpu::ghost::cell_phi (the definition, its constants and why). φ(x) = |x − x̄| − r, x̄ the mean of the
// particles within R of the cell centre x weighted by (1 − d²/R²)³, gathered from the cell's 3×3×3 neighbourhood
// of stable bins (cell_offset, sorted) in the CPU's order (z, then y, then x offsets −1, 0, 1, then bin order); a
// neighbour beyond a domain wall is the mirror image of the cell inside it. Only the surface band (fluid cells
// with an air face-neighbour, air cells with a fluid one) is searched; other cells get −r (fluid, solid) or R − r
// (air), as does a band cell with no particle within R.
//
// With obstacles (ghost.has_solids = 1) a band cell whose eight node distances average below R + Δx also counts
// each gathered particle's image across the solids (surge_cpu::ghost::cell_phi_with_solids, where the image and
// why): p − mirror_step(n, ĝ, φ_s(p)) for a particle with φ_s(p) < R whose image lies inside a solid, φ_s and its
// gradient trilinear in `node_phi`, its offset the wall-mirrored particle's offset minus the wall-mirrored shift,
// summed right after the particle itself.
//
// A band cell within a solid's reach then takes φ of the nearest band cell of its own type out of every solid's reach
// along a level face direction (surge_cpu::ghost::extend_beside_solids): in `finish`, from that cell's sums.
//
// Particle chunks: `accumulate` runs once per chunk, in chunk order, adding the chunk's own particles to the
// running sums (Σw·(x_p − x), Σw) in `acc` (offsets from the cell centre x, as on the CPU: they round finer) (the first chunk starts from 0); `finish` then turns the sums into φ.

const GHOST_EXTEND_STEPS: u32 = 12u; // surge_core::surface::GHOST_EXTEND_STEPS

struct Ghost {
    radius: f32,        // r, m
    kernel_radius: f32, // R, m
    theta_min: f32,     // surge_cpu::ghost::THETA_MIN
    has_solids: u32,    // 1: `node_phi` holds the obstacles' node distances
    down: vec4<f32>,    // gravity's unit direction (0 without gravity); w: surge_core::surface::GHOST_LEVEL_PART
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
@group(0) @binding(9) var<storage, read> node_phi: array<f32>;       // (nx+1)(ny+1)(nz+1), m

fn node(i: u32, j: u32, k: u32) -> f32 {
    let mx = params.dims.x + 1u;
    let my = params.dims.y + 1u;
    return node_phi[i + mx * (j + my * k)];
}

// Base node and fraction along one axis of n cells (surge_cpu::ghost::solid_distance).
fn node_axis(v: f32, inv_dx: f32, n: u32) -> vec2<f32> {
    let f = v * inv_dx;
    let b = min(u32(max(floor(f), 0.0)), n - 1u);
    return vec2<f32>(f32(b), clamp(f - f32(b), 0.0, 1.0));
}

// The obstacles' signed distance at x (w) and its gradient (xyz), trilinear in node_phi; twin of
// surge_cpu::ghost::solid_distance, the same expressions in the same order.
fn solid_distance(x: vec3<f32>) -> vec4<f32> {
    let inv_dx = 1.0 / params.dx;
    let ax = node_axis(x.x, inv_dx, params.dims.x);
    let ay = node_axis(x.y, inv_dx, params.dims.y);
    let az = node_axis(x.z, inv_dx, params.dims.z);
    let i = u32(ax.x);
    let j = u32(ay.x);
    let k = u32(az.x);
    let tx = ax.y;
    let ty = ay.y;
    let tz = az.y;
    let sx = 1.0 - tx;
    let sy = 1.0 - ty;
    let sz = 1.0 - tz;
    let n000 = node(i, j, k);
    let n100 = node(i + 1u, j, k);
    let n010 = node(i, j + 1u, k);
    let n110 = node(i + 1u, j + 1u, k);
    let n001 = node(i, j, k + 1u);
    let n101 = node(i + 1u, j, k + 1u);
    let n011 = node(i, j + 1u, k + 1u);
    let n111 = node(i + 1u, j + 1u, k + 1u);
    let e00 = sx * n000 + tx * n100;
    let e10 = sx * n010 + tx * n110;
    let e01 = sx * n001 + tx * n101;
    let e11 = sx * n011 + tx * n111;
    let d00 = n100 - n000;
    let d10 = n110 - n010;
    let d01 = n101 - n001;
    let d11 = n111 - n011;
    let f0 = sy * e00 + ty * e10;
    let f1 = sy * e01 + ty * e11;
    let value = sz * f0 + tz * f1;
    let gx = sz * (sy * d00 + ty * d10) + tz * (sy * d01 + ty * d11);
    let gy = sz * (e10 - e00) + tz * (e11 - e01);
    let gz = f1 - f0;
    return vec4<f32>(vec3<f32>(gx, gy, gz) * inv_dx, value);
}

// Whether a solid lies within reach of cell q's kernel: the mean of its eight node distances below R + Δx.
fn reaches_solid(q: vec3<u32>) -> bool {
    var sum = 0.0;
    for (var n = 0u; n < 8u; n++) {
        sum += node(q.x + (n & 1u), q.y + ((n >> 1u) & 1u), q.z + (n >> 2u));
    }
    return sum * 0.125 < ghost.kernel_radius + params.dx;
}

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

// The shift p − p' from a particle at distance phi_s outside a solid (unit normal n there) to its image across the
// plane through its nearest solid point with normal m = n − s(n·ĝ)ĝ, s = min(1, |n − (n·ĝ)ĝ| / level part): the
// vertical plane where the solid is steep, its tangent plane where it is level. Twin of
// surge_cpu::ghost::mirror_step, the same operations in the same order.
fn mirror_step(n: vec3<f32>, down: vec3<f32>, phi_s: f32) -> vec3<f32> {
    let nd = n.x * down.x + n.y * down.y + n.z * down.z;
    let level = n - nd * down;
    let part = sqrt(level.x * level.x + level.y * level.y + level.z * level.z);
    let s = min(part / ghost.down.w, 1.0);
    let m = n - (s * nd) * down;
    let mm = m.x * m.x + m.y * m.y + m.z * m.z;
    let nm = n.x * m.x + n.y * m.y + n.z * m.z;
    return m * (2.0 * phi_s * nm / mm);
}

// One particle (or its image across a solid) at offset e from the cell centre into the running sums (Σw·e, Σw):
// weight (1 − |e|²/R²)³ within R, nothing beyond (twin: the `add` closure of surge_cpu::ghost::cell_phi_with_solids,
// the same operations in the same order).
fn add_term(sum: ptr<function, vec4<f32>>, e: vec3<f32>, inv_r2: f32) {
    let r2 = (e.x * e.x + e.y * e.y + e.z * e.z) * inv_r2;
    if r2 < 1.0 {
        let s1 = 1.0 - r2;
        let w = s1 * s1 * s1;
        *sum += vec4<f32>(w * e, w);
    }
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
    let solids = ghost.has_solids == 1u && reaches_solid(q);
    let down = ghost.down.xyz;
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
                    let raw = positions[global - first].xyz;
                    var xp = raw;
                    for (var a = 0u; a < 3u; a++) {
                        if mirror[a] == -1 {
                            xp[a] = -xp[a];
                        } else if mirror[a] == 1 {
                            xp[a] = 2.0 * extent[a] - xp[a];
                        }
                    }
                    let e = xp - x;
                    add_term(&sum, e, inv_r2);
                    if !solids {
                        continue;
                    }
                    let sd = solid_distance(raw);
                    let g = sd.xyz;
                    let len = sqrt(g.x * g.x + g.y * g.y + g.z * g.z);
                    if !(sd.w < ghost.kernel_radius && len > 0.0) {
                        continue;
                    }
                    var step = mirror_step(g / len, down, sd.w);
                    if !(solid_distance(raw - step).w < 0.0) {
                        continue;
                    }
                    for (var a = 0u; a < 3u; a++) {
                        if mirror[a] != 0 {
                            step[a] = -step[a];
                        }
                    }
                    add_term(&sum, e - step, inv_r2);
                }
            }
        }
    }
    acc[c] = sum;
}

// φ of band cell c from its sums: |x̄ − x| − r, or R − r with no particle within R.
fn phi_of(c: u32) -> f32 {
    let s = acc[c];
    if s.w > 0.0 {
        return length(s.xyz / s.w) - ghost.radius;
    }
    return ghost.kernel_radius - ghost.radius;
}

// The band cell out of every solid's reach whose level set band cell c (coordinates q, within reach) takes, or
// NO_CELL: twin of the `source` closure of surge_cpu::ghost::extend_beside_solids. The nearest band cell of c's
// type out of reach within GHOST_EXTEND_STEPS cells along ±x, ±y, ±z but the vertical axis, every cell on the way of
// c's type and in the band; at equal distance the direction with the larger e·(n − (n·ĝ)ĝ), then the first.
fn extend_source(c: u32, q: vec3<u32>) -> u32 {
    let n = solid_distance(centre(q)).xyz;
    let down = ghost.down.xyz;
    let level = n - dot(n, down) * down;
    let vertical = gravity_axis(down);
    let d = vec3<i32>(params.dims.xyz);
    let t = cell_type[c];
    var best = NO_CELL;
    var best_steps = GHOST_EXTEND_STEPS + 1u;
    var best_score = 0.0;
    for (var dir = 0u; dir < 6u; dir++) {
        let axis = dir / 2u;
        if axis == vertical {
            continue;
        }
        let sign = select(-1, 1, dir % 2u == 0u);
        let score = f32(sign) * level[axis];
        var m = vec3<i32>(q);
        for (var steps = 1u; steps <= GHOST_EXTEND_STEPS; steps++) {
            m[axis] += sign;
            if m[axis] < 0 || m[axis] >= d[axis] {
                break;
            }
            let mq = vec3<u32>(m);
            let mc = cell_index(params.dims, mq);
            if cell_type[mc] != t || !in_band(mc, mq) {
                break;
            }
            if !reaches_solid(mq) {
                if steps < best_steps || (steps == best_steps && score > best_score) {
                    best = mc;
                    best_steps = steps;
                    best_score = score;
                }
                break;
            }
        }
    }
    return best;
}

@compute @workgroup_size(WG)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    let q = cell_coords(params.dims, c);
    if !in_band(c, q) {
        phi[c] = select(-ghost.radius, ghost.kernel_radius - ghost.radius, cell_type[c] == CELL_AIR);
        return;
    }
    // Within a solid's reach, the level set of the band cell it extends from, when there is one (computed from
    // that cell's sums, so bit for bit that cell's φ).
    var source = c;
    if ghost.has_solids == 1u && reaches_solid(q) {
        let m = extend_source(c, q);
        if m != NO_CELL {
            source = m;
        }
    }
    phi[c] = phi_of(source);
}
