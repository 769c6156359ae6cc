// Pass 8, divergence: the pressure right-hand side -(rho dx/dt)·(net outflow) per FLUID cell, and max |div u| (1/s).
//
// Twins: surge_cpu::divergence::pressure_rhs and max_divergence. All entry points share one bind
// group layout (bindings 0-5); each uses a subset.
// - `rhs`: scratch.rhs[c] = -(rho dx/dt)·dx(div u)_c for FLUID cells, 0 elsewhere, so the
//   unit-Laplacian solve yields pressure in Pa (docs/NUMERICS.md, "Pressure projection").
// - `max_partial` then `max_final`: max over FLUID cells of |dx(div u)| per workgroup into
//   reduce_partials, then one workgroup reduces the partials and writes max |div u| = max/dx (1/s, f32
//   bits) into scalars[SCALAR_MAX_DIVERGENCE]. The max runs on the f32 bit patterns of non-negative
//   values as u32 (monotone for them), so it is exact and order-independent; a NaN divergence has bits
//   above +inf and so wins, reporting NaN.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> velocity: array<f32>;
@group(0) @binding(2) var<storage, read> cell_type: array<u32>;
@group(0) @binding(3) var<storage, read_write> rhs: array<f32>;
@group(0) @binding(4) var<storage, read_write> partials: array<u32>;
@group(0) @binding(5) var<storage, read_write> scalars: array<u32>;

var<workgroup> wg_max: array<u32, WG>;

// Index of face (i, j, k) of component `axis` in the concatenated face buffer.
fn face_at(axis: u32, i: u32, j: u32, k: u32) -> u32 {
    let fd = face_dims(params.dims, axis);
    return face_base(params.face_counts, axis) + i + fd.x * (j + fd.y * k);
}

// dx·(div u) of cell c: the net outflow of its six faces, m/s, summed in the CPU twin's order
// (surge_cpu::divergence::net_outflow) so the f32 result is the same.
fn net_outflow(c: vec3<u32>) -> f32 {
    let i = c.x;
    let j = c.y;
    let k = c.z;
    return (velocity[face_at(0u, i + 1u, j, k)] - velocity[face_at(0u, i, j, k)])
        + (velocity[face_at(1u, i, j + 1u, k)] - velocity[face_at(1u, i, j, k)])
        + (velocity[face_at(2u, i, j, k + 1u)] - velocity[face_at(2u, i, j, k)]);
}

@compute @workgroup_size(WG)
fn rhs_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    var b = 0.0;
    if cell_type[c] == CELL_FLUID {
        // kg/m^3 · m / s · m/s = Pa (the solve's matrix is the unit Laplacian).
        let scale = (-params.density * params.dx) / params.gravity_dt.w;
        b = scale * net_outflow(cell_coords(params.dims, c));
    }
    rhs[c] = b;
}

// Tree reduction of wg_max by max; every thread of the workgroup must call it (barriers).
fn reduce_workgroup(lid: u32) {
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        if lid < s {
            wg_max[lid] = max(wg_max[lid], wg_max[lid + s]);
        }
        workgroupBarrier();
    }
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
            // |x| as bits: clear the sign.
            m = bitcast<u32>(net_outflow(cell_coords(params.dims, c))) & 0x7fffffffu;
        }
    }
    wg_max[lid] = m;
    reduce_workgroup(lid);
    // Flat workgroup index of a 1D or 2D dispatch; rows of a 2D dispatch may overshoot.
    let g = wid.x + wid.y * ROW_GROUPS;
    if lid == 0u && g < (params.dims.w + WG - 1u) / WG {
        partials[g] = wg_max[0];
    }
}

// Dispatched as one workgroup.
@compute @workgroup_size(WG)
fn max_final(@builtin(local_invocation_index) lid: u32) {
    let groups = (params.dims.w + WG - 1u) / WG;
    var m = 0u;
    for (var g = lid; g < groups; g = g + WG) {
        m = max(m, partials[g]);
    }
    wg_max[lid] = m;
    reduce_workgroup(lid);
    if lid == 0u {
        // dx(div u) in m/s over dx in m: 1/s.
        scalars[SCALAR_MAX_DIVERGENCE] = bitcast<u32>(bitcast<f32>(wg_max[0]) / params.dx);
    }
}
