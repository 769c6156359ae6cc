// Ghost-fluid free surface, part 2: per face, θ and the pressure solve's face weight.
//
// Twin: surge_cpu::ghost (theta, face_theta, add_ghost_diagonal). On an interior face between a fluid cell i and an
// air cell j the surface lies at θ = clamp(φ_i/(φ_i − φ_j), θ_min, 1) of the way from i to j (1 where φ_j ≤ 0,
// θ_min where φ_i ≥ 0); every other face has θ = 1. `theta` feeds project.wgsl (the difference 0 − p_i is divided
// by θ), `weight` = face_open/θ the pressure solvers (shared/pressure.wgsl's side_open): an air neighbour then
// adds w/θ to the diagonal instead of w, and every other face keeps its weight bit for bit.

struct Ghost {
    radius: f32,
    kernel_radius: f32,
    theta_min: f32,
    pad: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> ghost: Ghost;
@group(0) @binding(2) var<storage, read> cell_type: array<u32>;
@group(0) @binding(3) var<storage, read> phi: array<f32>;
@group(0) @binding(4) var<storage, read> face_open: array<f32>;
@group(0) @binding(5) var<storage, read_write> weight: array<f32>;
@group(0) @binding(6) var<storage, read_write> theta: array<f32>;
// MGPCG's packed fine matrix (pressure_mg.wgsl, `row`): `mg_diag` adds the ghost-fluid diagonal into its bits 7..=31.
@group(0) @binding(7) var<storage, read_write> mg: array<u32>;

fn theta_of(phi_fluid: f32, phi_air: f32) -> f32 {
    if !(phi_air > 0.0) {
        return 1.0;
    }
    if !(phi_fluid < 0.0) {
        return ghost.theta_min;
    }
    return clamp(phi_fluid / (phi_fluid - phi_air), ghost.theta_min, 1.0);
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    let axis = face_axis_of(params.face_counts, f);
    let fc = face_coords_of(params.dims, params.face_counts, f, axis);
    let n = fc[axis];
    var t = 1.0;
    if n > 0u && n < params.dims[axis] {
        var lo = fc;
        lo[axis] = n - 1u;
        let c_lo = cell_index(params.dims, lo);
        let c_hi = cell_index(params.dims, fc);
        let t_lo = cell_type[c_lo];
        let t_hi = cell_type[c_hi];
        if t_lo == CELL_FLUID && t_hi == CELL_AIR {
            t = theta_of(phi[c_lo], phi[c_hi]);
        } else if t_lo == CELL_AIR && t_hi == CELL_FLUID {
            t = theta_of(phi[c_hi], phi[c_lo]);
        }
    }
    theta[f] = t;
    weight[f] = face_open[f] / t;
}

// Index of the face on side `side` (0 +x, 1 −x, 2 +y, 3 −y, 4 +z, 5 −z) of cell q.
fn side_face(q: vec3<u32>, side: u32) -> u32 {
    let axis = side / 2u;
    var f = q;
    if side % 2u == 0u { f[axis] += 1u; }
    let fd = face_dims(params.dims, axis);
    return face_base(params.face_counts, axis) + f.x + fd.x * (f.y + fd.y * f.z);
}

// After pressure_mg.wgsl's fine_matrix (in the solve's setup): the extra diagonal Σ (weight − open) = Σ w·(1/θ − 1)
// over an unknown's air neighbours, in units of 1/1024, into bits 7..=31 of its packed fine-matrix row, so that
// MGPCG's V-cycle works on the ghost-fluid operator (twin: surge_cpu's Galerkin hierarchy of the ghost-fluid matrix).
@compute @workgroup_size(WG)
fn mg_diag(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    let w = mg[c];
    if (w & 8u) != 0u || (w & 7u) == 0u {
        return;
    }
    let q = cell_coords(params.dims, c);
    var n = cell_neighbours(params.dims, c, q);
    var extra = 0.0;
    for (var i = 0u; i < 6u; i++) {
        if n[i] != NO_CELL && cell_type[n[i]] == CELL_AIR {
            let f = side_face(q, i);
            extra += weight[f] - face_open[f];
        }
    }
    let units = u32(clamp(round(extra * 1024.0), 0.0, 33554431.0));
    mg[c] = (w & 127u) | (units << 7u);
}
