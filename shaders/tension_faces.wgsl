// Surface tension, part 2: the liquid's pressure at the surface per face, and its share of the pressure rhs.
//
// Twin: surge_cpu::ghost::Interface::across and surge_cpu::tension::add_jump.
// - `faces`: on a face between fluid cell i and air cell j, p_Γ = J (Pa), the smoothed jump σκ of i
//   (tension_curvature.wgsl); 0 on every other face. project.wgsl adds it to the air side's pressure.
// - θ is the ghost-fluid surface's (ghost_faces.wgsl).
// - `rhs`: each fluid cell's pressure right-hand side gains w·p_Γ/θ per air face-neighbour whose face is open
//   (w > 0, w the face's open fraction: the obstacles', 1 without obstacles, where multiplying by it changes no
//   bit), after divergence.wgsl or solid_grid.wgsl wrote it.

struct Tension {
    kernel_radius: f32,
    sigma: f32,
    max_curvature: f32,
    pad: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> tension: Tension;
@group(0) @binding(2) var<storage, read> cell_type: array<u32>;
@group(0) @binding(3) var<storage, read> jump: array<f32>;
@group(0) @binding(4) var<storage, read> theta: array<f32>;
@group(0) @binding(5) var<storage, read_write> face_jump: array<f32>;
@group(0) @binding(6) var<storage, read_write> rhs: array<f32>;
// Per face, the open fraction (solid.wgsl with obstacles, else all 1): a face a solid closes carries no jump.
@group(0) @binding(7) var<storage, read> face_open: array<f32>;

@compute @workgroup_size(WG)
fn faces(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    let axis = face_axis_of(params.face_counts, f);
    let fc = face_coords_of(params.dims, params.face_counts, f, axis);
    let n = fc[axis];
    var p = 0.0;
    if n > 0u && n < params.dims[axis] {
        var lo = fc;
        lo[axis] = n - 1u;
        let c_lo = cell_index(params.dims, lo);
        let c_hi = cell_index(params.dims, fc);
        let t_lo = cell_type[c_lo];
        let t_hi = cell_type[c_hi];
        var fluid = NO_CELL;
        if t_lo == CELL_FLUID && t_hi == CELL_AIR {
            fluid = c_lo;
        } else if t_lo == CELL_AIR && t_hi == CELL_FLUID {
            fluid = c_hi;
        }
        if fluid != NO_CELL {
            p = jump[fluid];
        }
    }
    face_jump[f] = p;
}

// Index of the face on side `side` (0 +x, 1 −x, 2 +y, 3 −y, 4 +z, 5 −z) of cell q.
fn side_face(q: vec3<u32>, side: u32) -> u32 {
    let axis = side / 2u;
    var f = q;
    if side % 2u == 0u { f[axis] += 1u; }
    let fd = face_dims(params.dims, axis);
    return face_base(params.face_counts, axis) + f.x + fd.x * (f.y + fd.y * f.z);
}

@compute @workgroup_size(WG)
fn rhs_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w || cell_type[c] != CELL_FLUID {
        return;
    }
    let q = cell_coords(params.dims, c);
    var n = cell_neighbours(params.dims, c, q);
    // The CPU's side order: −x, +x, −y, +y, −z, +z.
    var b = rhs[c];
    for (var a = 0u; a < 3u; a++) {
        for (var s = 0u; s < 2u; s++) {
            let side = 2u * a + (1u - s);
            if n[side] != NO_CELL && cell_type[n[side]] == CELL_AIR {
                let f = side_face(q, side);
                let w = face_open[f];
                if w > 0.0 {
                    b += (w * face_jump[f]) / theta[f];
                }
            }
        }
    }
    rhs[c] = b;
}
