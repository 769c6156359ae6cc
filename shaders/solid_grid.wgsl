// Obstacles: the grid passes with face open fractions — classify, boundary, divergence (rhs, max) and projection.
//
// Twins: surge_cpu::solid::SolidField::{classify, enforce_boundary, pressure_rhs, max_divergence,
// project}. With obstacles the step runs these entry points in place of classify.wgsl,
// boundary.wgsl, divergence.wgsl's rhs/max_partial and project.wgsl; scenes without obstacles
// never run them. open / solid_velocity / node_phi come from solid.wgsl. All entry points share one
// bind group layout (bindings 0-13).
// - `classify`: SOLID where all six faces are closed, else FLUID with a particle, else AIR.
// - `fill` (recorded LIQUID_FILL_PASSES times, each after copying cell_type into cell_before): an
//   AIR cell whose centre is inside a solid (mean φ of its corners < 0) becomes FLUID when an open
//   face joins it to a FLUID cell of cell_before and none joins it to an AIR cell whose centre lies
//   outside the solids, except the face above it (against gravity; `fill_up`). Once a pass changes
//   nothing the rest change nothing either, so running every pass gives the CPU's early-exit result.
// - `boundary`: closed faces (w = 0, the walls included) take the solid's normal velocity.
// - `rhs`: b = −(ρΔx/Δt)·Σ_f ±(w u + (1 − w) u_s) per FLUID cell (0 elsewhere). f32 here, f64 in
//   the twin.
// - `max_partial`: per workgroup, the max over FLUID cells of the |weighted outflow| bits into
//   partials (divergence.wgsl's max_final then folds them into scalars).
// - `project`: u −= (Δt/(ρΔx))(p_hi − p_lo) on open faces next to FLUID; closed faces take u_s;
//   both known; open faces between non-fluid cells unknown. With the ghost-fluid surface (twin
//   SolidField::project_ghost, through surge_cpu::ghost::Interface::difference) the difference
//   across an open FLUID–AIR face is divided by that face's θ and the AIR side holds surface
//   tension's p_Γ instead of 0, as in project.wgsl.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> open: array<f32>;
@group(0) @binding(2) var<storage, read> solid_velocity: array<f32>;
@group(0) @binding(3) var<storage, read> node_phi: array<f32>;
@group(0) @binding(4) var<storage, read> cell_count: array<u32>;
@group(0) @binding(5) var<storage, read_write> cell_type: array<u32>;
@group(0) @binding(6) var<storage, read_write> cell_before: array<u32>;
@group(0) @binding(7) var<storage, read_write> velocity: array<f32>;
@group(0) @binding(8) var<storage, read_write> rhs: array<f32>;
@group(0) @binding(9) var<storage, read_write> partials: array<u32>;
@group(0) @binding(10) var<storage, read> pressure: array<f32>;
@group(0) @binding(11) var<storage, read_write> valid: array<u32>;
// Per face, θ of the ghost-fluid surface (ghost_faces.wgsl): the fraction of the way from the FLUID cell to the
// AIR cell where p = 0; 1 on every other face, and on every face without the ghost-fluid surface, where
// dividing by it changes no bit.
@group(0) @binding(12) var<storage, read> face_theta: array<f32>;
// Per face, surface tension's pressure p_Γ at the liquid surface (tension_faces.wgsl), Pa, which the AIR side of
// a FLUID–AIR face holds instead of 0; 0 on every other face and without surface tension, where adding it changes
// no bit.
@group(0) @binding(13) var<storage, read> face_jump: array<f32>;

var<workgroup> wg_max: array<u32, WG>;

// Index of face (i, j, k) of component `axis` in the concatenated face buffers.
fn face_at(axis: u32, c: vec3<u32>) -> u32 {
    let fd = face_dims(params.dims, axis);
    return face_base(params.face_counts, axis) + c.x + fd.x * (c.y + fd.y * c.z);
}

fn hi(c: vec3<u32>, axis: u32) -> vec3<u32> {
    var h = c;
    h[axis] += 1u;
    return h;
}

fn enclosed(c: vec3<u32>) -> bool {
    return open[face_at(0u, c)] == 0.0 && open[face_at(0u, hi(c, 0u))] == 0.0
        && open[face_at(1u, c)] == 0.0 && open[face_at(1u, hi(c, 1u))] == 0.0
        && open[face_at(2u, c)] == 0.0 && open[face_at(2u, hi(c, 2u))] == 0.0;
}

@compute @workgroup_size(WG)
fn classify(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    var t = CELL_AIR;
    if enclosed(cell_coords(params.dims, c)) {
        t = CELL_SOLID;
    } else if cell_count[c] > 0u {
        t = CELL_FLUID;
    }
    cell_type[c] = t;
}

// Mean φ of the eight corners of cell c, summed in the twin's order.
fn centre_phi(c: vec3<u32>) -> f32 {
    let mx = params.dims.x + 1u;
    let my = params.dims.y + 1u;
    var sum = 0.0;
    for (var n = 0u; n < 8u; n++) {
        let a = c.x + (n & 1u);
        let b = c.y + ((n >> 1u) & 1u);
        let d = c.z + (n >> 2u);
        sum += node_phi[a + mx * (b + my * d)];
    }
    return sum * 0.125;
}

// The side above a cell, against gravity (surge_core::obstacle::fill_up): the axis gravity leans along most (the
// first of equals) in x, 1 when that side is the + side, 0 the − side; x = 3 without gravity.
fn fill_up() -> vec2<u32> {
    let g = params.gravity_dt.xyz;
    let axis = gravity_axis(g);
    if axis == 3u {
        return vec2<u32>(3u, 0u);
    }
    return vec2<u32>(axis, select(0u, 1u, g[axis] < 0.0));
}

@compute @workgroup_size(WG)
fn fill(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w || cell_before[c] != CELL_AIR {
        return;
    }
    let q = cell_coords(params.dims, c);
    if centre_phi(q) >= 0.0 {
        return;
    }
    let stride = vec3<u32>(1u, params.dims.x, params.dims.x * params.dims.y);
    let up = fill_up();
    var wet = false;
    var dry = false;
    for (var a = 0u; a < 3u; a++) {
        for (var plus = 0u; plus < 2u; plus++) {
            var n = q;
            var face = 0u;
            if plus == 1u {
                if q[a] + 1u >= params.dims[a] {
                    continue;
                }
                n[a] += 1u;
                face = face_at(a, n);
            } else {
                if q[a] == 0u {
                    continue;
                }
                n[a] -= 1u;
                face = face_at(a, q);
            }
            if open[face] <= 0.0 {
                continue;
            }
            let t = cell_before[cell_index(params.dims, n)];
            wet = wet || t == CELL_FLUID;
            // Air out of the solids beside or below (not above) dries the cell.
            let above = a == up.x && plus == up.y;
            dry = dry || (!above && t == CELL_AIR && centre_phi(n) >= 0.0);
        }
    }
    if wet && !dry {
        cell_type[c] = CELL_FLUID;
    }
}

@compute @workgroup_size(WG)
fn boundary(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    if open[f] == 0.0 {
        velocity[f] = solid_velocity[f];
    }
}

// Liquid plus solid flux through face f, m/s.
fn flux(f: u32) -> f32 {
    let w = open[f];
    return w * velocity[f] + (1.0 - w) * solid_velocity[f];
}

// Δx·d_c: the weighted net outflow of cell c, m/s, in the twin's order.
fn outflow(c: vec3<u32>) -> f32 {
    return (flux(face_at(0u, hi(c, 0u))) - flux(face_at(0u, c)))
        + (flux(face_at(1u, hi(c, 1u))) - flux(face_at(1u, c)))
        + (flux(face_at(2u, hi(c, 2u))) - flux(face_at(2u, c)));
}

@compute @workgroup_size(WG)
fn rhs_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    var b = 0.0;
    if cell_type[c] == CELL_FLUID {
        let scale = (-params.density * params.dx) / params.gravity_dt.w;
        b = scale * outflow(cell_coords(params.dims, c));
    }
    rhs[c] = b;
}

@compute @workgroup_size(WG)
fn max_partial(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let c = thread_index(gid);
    var m = 0u;
    if c < params.dims.w {
        if cell_type[c] == CELL_FLUID {
            m = bitcast<u32>(outflow(cell_coords(params.dims, c))) & 0x7fffffffu;
        }
    }
    wg_max[lid] = m;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        if lid < s {
            wg_max[lid] = max(wg_max[lid], wg_max[lid + s]);
        }
        workgroupBarrier();
    }
    let g = wid.x + wid.y * ROW_GROUPS;
    if lid == 0u && g < (params.dims.w + WG - 1u) / WG {
        partials[g] = wg_max[0];
    }
}

@compute @workgroup_size(WG)
fn project(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    if open[f] == 0.0 {
        velocity[f] = solid_velocity[f];
        valid[f] = 1u;
        return;
    }
    // An open face is interior (the walls are closed).
    let axis = face_axis_of(params.face_counts, f);
    let fc = face_coords_of(params.dims, params.face_counts, f, axis);
    var lo = fc;
    lo[axis] = fc[axis] - 1u;
    let c_lo = cell_index(params.dims, lo);
    let c_hi = cell_index(params.dims, fc);
    let t_lo = cell_type[c_lo];
    let t_hi = cell_type[c_hi];
    if t_lo == CELL_FLUID || t_hi == CELL_FLUID {
        let scale = params.gravity_dt.w / (params.density * params.dx);
        // An open face has no SOLID neighbour (a SOLID cell has all six faces closed), so the
        // other side is FLUID or AIR, and only an AIR side takes the jump, in project.wgsl's order.
        let jump_hi = select(0.0, face_jump[f], t_hi == CELL_AIR);
        let jump_lo = select(0.0, face_jump[f], t_lo == CELL_AIR);
        let dp = (pressure[c_hi] + jump_hi) - (pressure[c_lo] + jump_lo);
        velocity[f] = velocity[f] - scale * (dp / face_theta[f]);
        valid[f] = 1u;
    } else {
        valid[f] = 0u;
    }
}
