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
// Per face, θ of the ghost-fluid surface (ghost_faces.wgsl; twin surge_cpu::project::subtract_pressure_gradient_ghost):
// the fraction of the way from the fluid cell to the air cell where p = 0; 1 on every other face, and everywhere
// with the cell-centre condition, where dividing by it changes no bit.
@group(0) @binding(5) var<storage, read> face_theta: array<f32>;
// Per face, surface tension's pressure p_Γ at the liquid surface (tension_faces.wgsl; twin
// surge_cpu::ghost::Interface::difference), Pa, which the air side of a fluid–air face holds instead of 0; 0 on
// every other face and without surface tension, where adding it changes no bit.
@group(0) @binding(6) var<storage, read> face_jump: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    let axis = face_axis_of(params.face_counts, f);
    let fc = face_coords_of(params.dims, params.face_counts, f, axis);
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
        let jump_hi = select(0.0, face_jump[f], t_hi == CELL_AIR);
        let jump_lo = select(0.0, face_jump[f], t_lo == CELL_AIR);
        let dp = (pressure[c_hi] + jump_hi) - (pressure[c_lo] + jump_lo);
        velocity[f] = velocity[f] - scale * (dp / face_theta[f]);
        valid[f] = 1u;
    } else {
        valid[f] = 0u;
    }
}
