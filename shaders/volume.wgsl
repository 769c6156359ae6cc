// Pass 12b, volume correction: the density right-hand side, then (after a second pressure solve) the particle displacement down its gradient.
//
// Twin: surge_cpu::volume (see its module docs). All entry points share one bind group layout
// (bindings 0-8); the host records, just before G2P: save pressure and the solver report, `rhs_main`,
// clear pressure, the pressure solve (into `pressure`: q), `displace` per particle chunk, restore.
// - `rhs_main`: rhs[c] = kappa·e·dx^2 for FLUID cells (n from the binning pass's integer counts,
//   the same as the CPU's), 0 elsewhere (m^2). e = (n − ppc ∓ DEAD_BAND)/ppc beyond the dead band
//   (0 within DEAD_BAND particles of the rest count), clamped to [−MAX_DEFICIT, MAX_EXCESS] in an
//   interior cell (no face neighbour AIR; the domain walls count as solid) and to [0, MAX_EXCESS]
//   in a cell beside air: a thinned cell inside the liquid draws particles in, while a surface
//   cell, legitimately part empty, is never pulled inwards. Signed, the correction keeps the
//   volume the one-sided form inflated (11.7 % in the sloshing tank's first second at κ = 0.01);
//   the dead band stops it trading the particles nearest a face between two cells a particle or
//   two off rest, which piled them on faces and walls (surge_cpu::volume's docs, the numbers).
// - `displace`: each particle in a FLUID cell moves by D = −(q_hi − q_lo)/dx, interpolated
//   linearly along each axis between its cell's two faces of that axis (0 on walls, on faces of
//   SOLID cells and on faces between two non-fluid cells), each component clamped to ±MAX_SHIFT
//   cells, then clamped into the domain like advection. With obstacles (volume.has_solids = 1)
//   the particles of a cell with a corner node φ_s below SOLID_CLEARANCE cells stay.

struct Volume {
    kappa: f32,              // physics.volume_correction
    particles_per_cell: u32, // solver.particles_per_cell, the rest count
    has_solids: u32,         // 1: `node_phi` holds the obstacles' node distances
    reserved: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> volume: Volume;
@group(0) @binding(2) var<storage, read> cell_count: array<u32>;
@group(0) @binding(3) var<storage, read> cell_type: array<u32>;
@group(0) @binding(4) var<storage, read_write> rhs: array<f32>;
@group(0) @binding(5) var<storage, read> pressure: array<f32>;          // q, m^2
@group(0) @binding(6) var<storage, read_write> positions: array<vec4<f32>>; // the chunk's, world metres
@group(0) @binding(7) var<uniform> chunk: Chunk;
@group(0) @binding(8) var<storage, read> node_phi: array<f32>;          // (nx+1)(ny+1)(nz+1), m

// surge_cpu::volume::MAX_EXCESS, MAX_DEFICIT, DEAD_BAND and MAX_SHIFT.
const MAX_EXCESS: f32 = 1.0;
const MAX_DEFICIT: f32 = 0.5;
const DEAD_BAND: u32 = 2u;
const MAX_SHIFT: f32 = 0.5;
const SOLID_CLEARANCE: f32 = 2.0;
// surge_cpu::advect::WALL_MARGIN.
const WALL_MARGIN: f32 = 1e-3;

@compute @workgroup_size(WG)
fn rhs_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    var b = 0.0;
    // A cell not clear of the solids has no say (twin volume_rhs): the solid and the push-out margin
    // take part of it, so its count does not measure the liquid's density.
    let near_solid = volume.has_solids == 1u && !clear_of_solids(cell_coords(params.dims, c));
    if cell_type[c] == CELL_FLUID && !near_solid {
        let ppc = max(volume.particles_per_cell, 1u);
        let n = cell_count[c];
        // Beyond the dead band, counted from its edge (integers, so exactly the CPU's).
        var beyond = 0.0;
        if n > ppc + DEAD_BAND {
            beyond = f32(n - ppc - DEAD_BAND);
        } else if n + DEAD_BAND < ppc {
            beyond = -f32(ppc - DEAD_BAND - n);
        }
        var lowest = 0.0;
        if is_interior(c) {
            lowest = -MAX_DEFICIT;
        }
        let e = clamp(beyond / f32(ppc), lowest, MAX_EXCESS);
        b = volume.kappa * params.dx * params.dx * e;
    }
    rhs[c] = b;
}

// Whether no face neighbour of cell c (flat index) is AIR (surge_cpu::volume::is_interior).
fn is_interior(c: u32) -> bool {
    let nx = params.dims.x;
    let nxy = nx * params.dims.y;
    let i = c % nx;
    let j = (c / nx) % params.dims.y;
    let k = c / nxy;
    return !((i > 0u && cell_type[c - 1u] == CELL_AIR)
        || (i + 1u < nx && cell_type[c + 1u] == CELL_AIR)
        || (j > 0u && cell_type[c - nx] == CELL_AIR)
        || (j + 1u < params.dims.y && cell_type[c + nx] == CELL_AIR)
        || (k > 0u && cell_type[c - nxy] == CELL_AIR)
        || (k + 1u < params.dims.z && cell_type[c + nxy] == CELL_AIR));
}

// Displacement of face f (lattice coordinates of component `axis`), metres.
fn face_shift(axis: u32, f: vec3<u32>) -> f32 {
    if f[axis] == 0u || f[axis] == params.dims[axis] {
        return 0.0;
    }
    var lo = f;
    lo[axis] = lo[axis] - 1u;
    let hi_c = cell_index(params.dims, f);
    let lo_c = cell_index(params.dims, lo);
    let a = cell_type[lo_c];
    let b = cell_type[hi_c];
    if a == CELL_SOLID || b == CELL_SOLID {
        return 0.0;
    }
    if a != CELL_FLUID && b != CELL_FLUID {
        return 0.0;
    }
    return -(pressure[hi_c] - pressure[lo_c]) / params.dx;
}

// Whether every corner node of cell c is at least SOLID_CLEARANCE cells from the solids.
fn clear_of_solids(c: vec3<u32>) -> bool {
    let clearance = SOLID_CLEARANCE * params.dx;
    let sx = params.dims.x + 1u;
    let sy = params.dims.y + 1u;
    for (var n = 0u; n < 8u; n++) {
        let a = c.x + (n & 1u);
        let b = c.y + ((n >> 1u) & 1u);
        let d = c.z + (n >> 2u);
        if !(node_phi[a + sx * (b + sy * d)] >= clearance) {
            return false;
        }
    }
    return true;
}

// floor(x·inv_dx) clamped into [0, n − 1] (bin_count.wgsl's cell_coord).
fn cell_coord(x: f32, n: u32) -> u32 {
    let g = max(floor(x * params.inv_dx), 0.0);
    return min(u32(min(g, 4294967040.0)), n - 1u);
}

@compute @workgroup_size(WG)
fn displace(@builtin(global_invocation_id) gid: vec3<u32>) {
    let l = thread_index(gid);
    if l >= chunk.count || chunk.first + l >= params.particle_count {
        return;
    }
    let x = positions[l].xyz;
    let ijk = vec3<u32>(
        cell_coord(x.x, params.dims.x),
        cell_coord(x.y, params.dims.y),
        cell_coord(x.z, params.dims.z),
    );
    if cell_type[cell_index(params.dims, ijk)] != CELL_FLUID {
        return;
    }
    if volume.has_solids == 1u && !clear_of_solids(ijk) {
        return;
    }
    let limit = MAX_SHIFT * params.dx;
    var d = vec3<f32>(0.0);
    for (var axis = 0u; axis < 3u; axis++) {
        var up = ijk;
        up[axis] = up[axis] + 1u;
        let d0 = face_shift(axis, ijk);
        let d1 = face_shift(axis, up);
        let t = clamp(x[axis] * params.inv_dx - f32(ijk[axis]), 0.0, 1.0);
        d[axis] = clamp((1.0 - t) * d0 + t * d1, -limit, limit);
    }
    let margin = WALL_MARGIN * params.dx;
    let hi = vec3<f32>(params.dims.xyz) * params.dx - vec3<f32>(margin);
    positions[l] = vec4<f32>(clamp(x + d, vec3<f32>(margin), hi), positions[l].w);
}
