// Surface tension, part 1: the jump σκ at the fluid cells of the surface band (Pa).
//
// Twin: surge_cpu::tension::surface_jump (the method, its constants and why). Three kernels:
// - `indicator` (once per particle chunk, in chunk order; the first chunk starts from 0): at the cells within one
//   cell (of 27) of a band cell (a fluid cell with an air face-neighbour) and not solid, c = Σ_p (1 − d²/h²)³ over
//   the particles within h of the centre, gathered from the 5×5×5 cells around it in the CPU's order (z, then y,
//   then x offsets −2..=2, then bin order), a neighbour beyond a domain wall the mirror image of the cell inside
//   it; 0 elsewhere.
// - `curvature`: at band cells σ·clamp(−∇·n, ±κ_max), n = ∇c/|∇c| at the cell's eight corners (per axis the mean
//   of the differences of the pairs of open cells across the corner); 0 elsewhere. Into `jump_dst`.
// - `smooth_jump`: at band cells the mean of `jump_src` over the band cells among the 27 neighbours; 0 elsewhere. Into
//   `jump_dst` (the passes ping-pong between two bind groups).

struct Tension {
    kernel_radius: f32, // h, m
    sigma: f32,         // σ, N/m
    max_curvature: f32, // κ_max, 1/m
    pad: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> tension: Tension;
@group(0) @binding(2) var<storage, read> cell_type: array<u32>;
@group(0) @binding(3) var<storage, read> positions: array<vec4<f32>>; // the chunk's, world metres
@group(0) @binding(4) var<storage, read> cell_offset: array<u32>;     // bin starts, cells + 1
@group(0) @binding(5) var<storage, read> sorted: array<u32>;          // global particle ids by cell
@group(0) @binding(6) var<uniform> chunk: Chunk;
@group(0) @binding(7) var<storage, read_write> indicator: array<f32>;
@group(0) @binding(8) var<storage, read> jump_src: array<f32>;
@group(0) @binding(9) var<storage, read_write> jump_dst: array<f32>;

// Whether cell c (coordinates q) is a fluid cell with an air face-neighbour.
fn holds_jump(c: u32, q: vec3<u32>) -> bool {
    if cell_type[c] != CELL_FLUID {
        return false;
    }
    var n = cell_neighbours(params.dims, c, q);
    for (var i = 0u; i < 6u; i++) {
        if n[i] != NO_CELL && cell_type[n[i]] == CELL_AIR {
            return true;
        }
    }
    return false;
}

// Whether a band cell lies among the 27 cells around q (inside the grid).
fn near_band(q: vec3<u32>) -> bool {
    let d = vec3<i32>(params.dims.xyz);
    for (var oz = -1; oz <= 1; oz++) {
        for (var oy = -1; oy <= 1; oy++) {
            for (var ox = -1; ox <= 1; ox++) {
                let n = vec3<i32>(q) + vec3<i32>(ox, oy, oz);
                if any(n < vec3<i32>(0)) || any(n >= d) {
                    continue;
                }
                let m = vec3<u32>(n);
                if holds_jump(cell_index(params.dims, m), m) {
                    return true;
                }
            }
        }
    }
    return false;
}

@compute @workgroup_size(WG)
fn indicator_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    let q = cell_coords(params.dims, c);
    if cell_type[c] == CELL_SOLID || !near_band(q) {
        indicator[c] = 0.0;
        return;
    }
    let d = vec3<i32>(params.dims.xyz);
    let x = (vec3<f32>(q) + vec3<f32>(0.5)) * params.dx;
    let extent = vec3<f32>(params.dims.xyz) * params.dx;
    let inv_h2 = 1.0 / (tension.kernel_radius * tension.kernel_radius);
    let first = chunk.first;
    let end_p = chunk.first + chunk.count;
    var sum = 0.0;
    if chunk.index > 0u {
        sum = indicator[c];
    }
    for (var oz = -2; oz <= 2; oz++) {
        for (var oy = -2; oy <= 2; oy++) {
            for (var ox = -2; ox <= 2; ox++) {
                var n = vec3<i32>(q) + vec3<i32>(ox, oy, oz);
                var mirror = vec3<i32>(0);
                var inside = true;
                for (var a = 0u; a < 3u; a++) {
                    if n[a] < 0 {
                        n[a] = -1 - n[a];
                        mirror[a] = -1;
                    } else if n[a] >= d[a] {
                        n[a] = 2 * d[a] - 1 - n[a];
                        mirror[a] = 1;
                    }
                    if n[a] < 0 || n[a] >= d[a] {
                        inside = false;
                    }
                }
                if !inside {
                    continue;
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
                    let r2 = (e.x * e.x + e.y * e.y + e.z * e.z) * inv_h2;
                    if r2 < 1.0 {
                        let s1 = 1.0 - r2;
                        sum += s1 * s1 * s1;
                    }
                }
            }
        }
    }
    indicator[c] = sum;
}

// The indicator of the cell at node-relative offset o ∈ {0, 1}³ from corner node `node` (the cell node − 1 + o),
// and whether that cell is open (inside the grid, not solid).
fn open_cell(node: vec3<u32>, o: vec3<u32>) -> vec2<f32> {
    let i = node + o;
    if any(i == vec3<u32>(0u)) || any(i > params.dims.xyz) {
        return vec2<f32>(0.0, 0.0);
    }
    let c = cell_index(params.dims, i - vec3<u32>(1u));
    if cell_type[c] == CELL_SOLID {
        return vec2<f32>(0.0, 0.0);
    }
    return vec2<f32>(indicator[c], 1.0);
}

// The unit inward normal ∇c/|∇c| at corner node `node`, 0 where the gradient vanishes.
fn corner_normal(node: vec3<u32>) -> vec3<f32> {
    var g = vec3<f32>(0.0);
    for (var axis = 0u; axis < 3u; axis++) {
        var sum = 0.0;
        var pairs = 0u;
        let u = (axis + 1u) % 3u;
        let v = (axis + 2u) % 3u;
        for (var t = 0u; t < 4u; t++) {
            var lo = vec3<u32>(0u);
            lo[u] = t & 1u;
            lo[v] = t >> 1u;
            var hi = lo;
            hi[axis] = 1u;
            let l = open_cell(node, lo);
            let h = open_cell(node, hi);
            if l.y > 0.0 && h.y > 0.0 {
                sum += h.x - l.x;
                pairs += 1u;
            }
        }
        if pairs > 0u {
            g[axis] = sum / f32(pairs);
        }
    }
    let len = length(g);
    if len > 0.0 {
        return g / len;
    }
    return vec3<f32>(0.0);
}

@compute @workgroup_size(WG)
fn curvature(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    let q = cell_coords(params.dims, c);
    if !holds_jump(c, q) {
        jump_dst[c] = 0.0;
        return;
    }
    var div = 0.0;
    for (var corner = 0u; corner < 8u; corner++) {
        let o = vec3<u32>(corner & 1u, (corner >> 1u) & 1u, corner >> 2u);
        let n = corner_normal(q + o);
        for (var axis = 0u; axis < 3u; axis++) {
            if o[axis] == 1u {
                div += n[axis];
            } else {
                div += -n[axis];
            }
        }
    }
    let kappa = clamp(-div / (4.0 * params.dx), -tension.max_curvature, tension.max_curvature);
    jump_dst[c] = tension.sigma * kappa;
}

@compute @workgroup_size(WG)
fn smooth_jump(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    let q = cell_coords(params.dims, c);
    if !holds_jump(c, q) {
        jump_dst[c] = 0.0;
        return;
    }
    let d = vec3<i32>(params.dims.xyz);
    var sum = 0.0;
    var count = 0u;
    for (var oz = -1; oz <= 1; oz++) {
        for (var oy = -1; oy <= 1; oy++) {
            for (var ox = -1; ox <= 1; ox++) {
                let n = vec3<i32>(q) + vec3<i32>(ox, oy, oz);
                if any(n < vec3<i32>(0)) || any(n >= d) {
                    continue;
                }
                let m = vec3<u32>(n);
                let cm = cell_index(params.dims, m);
                if holds_jump(cm, m) {
                    sum += jump_src[cm];
                    count += 1u;
                }
            }
        }
    }
    jump_dst[c] = sum / f32(count);
}
