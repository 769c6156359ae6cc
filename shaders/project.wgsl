// Pass 10, project: u_f -= (dt/(rho dx)) (p_c - p_{c-1}) on faces next to a FLUID cell; marks known faces.
//
// Twin: surge_cpu::project::subtract_pressure_gradient. Pressure in Pa at cell centres (AIR cells hold
// 0), velocities m/s. Solid faces (walls, next to SOLID cells) get the solid's normal velocity 0 and
// count as known; faces between a FLUID cell and a FLUID or AIR cell get the gradient and are known;
// every other face (AIR/AIR) is unknown until extrapolation (valid 0).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_type: array<u32>;
@group(0) @binding(2) var<storage, read> pressure: array<f32>;
@group(0) @binding(3) var<storage, read_write> velocity: array<f32>;
@group(0) @binding(4) var<storage, read_write> valid: array<u32>;

// Component (0 u, 1 v, 2 w) of face `f` of the concatenated face buffer.
fn face_axis(f: u32) -> u32 {
    if f < params.face_counts.x {
        return 0u;
    }
    if f < params.face_counts.x + params.face_counts.y {
        return 1u;
    }
    return 2u;
}

// Lattice coordinates of face `f` of component `axis` (face i lies between cells i-1 and i).
fn face_coords(f: u32, axis: u32) -> vec3<u32> {
    let l = f - face_base(params.face_counts, axis);
    let fd = face_dims(params.dims, axis);
    return vec3<u32>(l % fd.x, (l / fd.x) % fd.y, l / (fd.x * fd.y));
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    let axis = face_axis(f);
    let fc = face_coords(f, axis);
    let n = fc[axis];
    // Walls: the domain boundary faces.
    if n == 0u || n == params.dims[axis] {
        velocity[f] = 0.0;
        valid[f] = 1u;
        return;
    }
    var lo = fc;
    lo[axis] = n - 1u;
    let c_lo = cell_index(params.dims, lo);
    let c_hi = cell_index(params.dims, fc);
    let t_lo = cell_type[c_lo];
    let t_hi = cell_type[c_hi];
    if t_lo == CELL_SOLID || t_hi == CELL_SOLID {
        velocity[f] = 0.0;
        valid[f] = 1u;
        return;
    }
    if t_lo == CELL_FLUID || t_hi == CELL_FLUID {
        // s/(kg/m^3 · m) · Pa = m/s.
        let scale = params.gravity_dt.w / (params.density * params.dx);
        velocity[f] = velocity[f] - scale * (pressure[c_hi] - pressure[c_lo]);
        valid[f] = 1u;
    } else {
        valid[f] = 0u;
    }
}
