// Shared prelude of every Surge shader: the parameter block, grid indexing and the transfer kernels.
// The host prepends this file to each pass; it mirrors crates/surge-core/src/gpu.rs and grid.rs.

struct Params {
    dims: vec4<u32>,        // nx, ny, nz, cell count
    face_counts: vec4<u32>, // faces of u, v, w, total (face buffers hold u, then v, then w)
    gravity_dt: vec4<f32>,  // gravity m/s^2 (xyz), substep dt s (w)
    dx: f32,                // cell edge, m
    inv_dx: f32,            // 1/m
    flip_ratio: f32,
    density: f32,           // kg/m^3
    particle_count: u32,
    kernel: u32,            // 0 linear, 1 quadratic B-spline
    transfer: u32,          // 0 PIC, 1 FLIP, 2 APIC
    runaway_speed: f32,     // m/s: G2P flags a particle faster than this (surge_cpu::runaway_speed); 0: no bound
}

// One particle chunk (buffers::ChunkUniform): the particle passes bind the chunk's own positions,
// velocities and affine vectors, indexed by the local index l < count; first + l is the particle's
// global index, or slot (cell_of, sorted, ids); ids[first + l] is its original index, the user's
// order (the status names particles by it). One chunk (first 0, count = all) unless the particle
// buffers would exceed the device's binding limit.
struct Chunk {
    first: u32,   // global index of the chunk's first particle
    count: u32,   // particles in the chunk; also the block stride of its affine buffer
    index: u32,   // chunk number, from 0
    chunks: u32,  // chunks in all
}

const WG: u32 = 256u;         // threads per workgroup (surge_core::gpu::WORKGROUP_SIZE)
const ROW_GROUPS: u32 = 32768u; // workgroups per row of a 2D dispatch (surge_core::gpu::ROW_GROUPS)
const KERNEL_LINEAR: u32 = 0u;
const KERNEL_QUADRATIC: u32 = 1u;
const TRANSFER_PIC: u32 = 0u;
const TRANSFER_FLIP: u32 = 1u;
const TRANSFER_APIC: u32 = 2u;
const CELL_AIR: u32 = 0u;
const CELL_FLUID: u32 = 1u;
const CELL_SOLID: u32 = 2u;

// Flat thread index of a 1D-or-2D dispatch (see ComputeKernel::dispatch on the host).
fn thread_index(gid: vec3<u32>) -> u32 {
    return gid.x + gid.y * (ROW_GROUPS * WG);
}

fn cell_index(dims: vec4<u32>, c: vec3<u32>) -> u32 {
    return c.x + dims.x * (c.y + dims.y * c.z);
}

fn cell_coords(dims: vec4<u32>, index: u32) -> vec3<u32> {
    return vec3<u32>(index % dims.x, (index / dims.x) % dims.y, index / (dims.x * dims.y));
}

// No cell: a neighbour beyond the grid in a `cell_neighbours` list.
const NO_CELL: u32 = 0xffffffffu;

// The axis a gravity vector g leans along most (the first of equals), 3 when g is zero: the vertical of the
// obstacles' liquid fill and of the ghost-fluid level set's level directions (surge_core::obstacle::fill_up).
fn gravity_axis(g: vec3<f32>) -> u32 {
    var axis = 0u;
    for (var a = 1u; a < 3u; a++) {
        if abs(g[a]) > abs(g[axis]) {
            axis = a;
        }
    }
    return select(axis, 3u, g[axis] == 0.0);
}

// The six face neighbours (+x, −x, +y, −y, +z, −z) of cell c at coordinates q, NO_CELL beyond
// the grid.
fn cell_neighbours(d: vec4<u32>, c: u32, q: vec3<u32>) -> array<u32, 6> {
    var n = array<u32, 6>(NO_CELL, NO_CELL, NO_CELL, NO_CELL, NO_CELL, NO_CELL);
    if q.x + 1u < d.x { n[0] = c + 1u; }
    if q.x > 0u { n[1] = c - 1u; }
    if q.y + 1u < d.y { n[2] = c + d.x; }
    if q.y > 0u { n[3] = c - d.x; }
    if q.z + 1u < d.z { n[4] = c + d.x * d.y; }
    if q.z > 0u { n[5] = c - d.x * d.y; }
    return n;
}

// Dimensions of the face lattice of component `axis`: one more along its own axis.
fn face_dims(dims: vec4<u32>, axis: u32) -> vec3<u32> {
    var d = dims.xyz;
    d[axis] = d[axis] + 1u;
    return d;
}

// Start of component `axis` in a face buffer (u, then v, then w).
fn face_base(counts: vec4<u32>, axis: u32) -> u32 {
    if axis == 0u { return 0u; }
    if axis == 1u { return counts.x; }
    return counts.x + counts.y;
}

// Which component a flat face index of a face buffer (u, then v, then w) belongs to.
fn face_axis_of(counts: vec4<u32>, f: u32) -> u32 {
    if f < counts.x {
        return 0u;
    }
    if f < counts.x + counts.y {
        return 1u;
    }
    return 2u;
}

// Lattice coordinates of flat face index `f` of component `axis`.
fn face_coords_of(dims: vec4<u32>, counts: vec4<u32>, f: u32, axis: u32) -> vec3<u32> {
    let l = f - face_base(counts, axis);
    let fd = face_dims(dims, axis);
    return vec3<u32>(l % fd.x, (l / fd.x) % fd.y, l / (fd.x * fd.y));
}

// NaN or ±Inf, tested on the exponent bits so that no compiler can fold it away (x != x can be).
fn any_non_finite(v: vec3<f32>) -> bool {
    let e = bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u);
    return any(e == vec3<u32>(0x7f800000u));
}

// Offset, in cells, of component `axis`'s samples from integer grid coordinates.
fn face_offset(axis: u32) -> vec3<f32> {
    var o = vec3<f32>(0.5, 0.5, 0.5);
    o[axis] = 0.0;
    return o;
}

// 1D kernel value N(s), s in cells (docs/NUMERICS.md, "Kernels and transfers").
fn kernel_weight(kernel: u32, s: f32) -> f32 {
    let a = abs(s);
    if kernel == KERNEL_LINEAR {
        return max(0.0, 1.0 - a);
    }
    if a < 0.5 {
        return 0.75 - a * a;
    }
    if a < 1.5 {
        return 0.5 * (1.5 - a) * (1.5 - a);
    }
    return 0.0;
}

// Derivative dN/ds.
fn kernel_derivative(kernel: u32, s: f32) -> f32 {
    let a = abs(s);
    let sgn = select(1.0, -1.0, s < 0.0);
    if kernel == KERNEL_LINEAR {
        return select(0.0, -sgn, a < 1.0);
    }
    if a < 0.5 {
        return -2.0 * s;
    }
    if a < 1.5 {
        return -sgn * (1.5 - a);
    }
    return 0.0;
}

// First node of the stencil at lattice coordinate q: floor(q) (linear) or floor(q - 0.5) (quadratic).
fn stencil_base(kernel: u32, q: f32) -> i32 {
    if kernel == KERNEL_LINEAR {
        return i32(floor(q));
    }
    return i32(floor(q - 0.5));
}

fn stencil_len(kernel: u32) -> i32 {
    return select(3, 2, kernel == KERNEL_LINEAR);
}

// Words of the status block (ScratchBuffers::status), set with atomicOr/atomicMax by any pass and
// read back once per frame by the host, which turns them into typed errors.
const STATUS_NAN_VELOCITY: u32 = 0u;  // bit FLAG_NAN: a particle velocity or position became NaN/Inf
                                      // (advect, g2p, max_speed); bit FLAG_RUNAWAY: a particle's speed
                                      // after G2P exceeds params.runaway_speed
const STATUS_NAN_PRESSURE: u32 = 1u;  // the pressure solve produced NaN/Inf
const STATUS_FIRST_BAD_PARTICLE: u32 = 2u; // atomicMin of the first bad particle's original index (init 0xffffffff)
const STATUS_MAX_SPEED: u32 = 3u;     // atomicMax of the f32 bits of the largest particle speed, m/s
                                      // (bits of non-negative floats order like the floats)
// Words 4 and 5 belong to the obstacles (solid.wgsl).
const STATUS_FIRST_PASS: u32 = 6u;    // PASS_* of the first check that failed this frame (first writer, 0 none)
const STATUS_RUNAWAY_SPEED: u32 = 7u; // atomicMax of the f32 bits of the speeds G2P flagged as runaway, m/s
const STATUS_FAULT: u32 = 8u;         // test-only fault (sim/checks.rs): original index + 1 of the particle
                                      // whose G2P velocity becomes words 9..11 (f32 bits); 0: none
const FLAG_NAN: u32 = 1u;
const FLAG_RUNAWAY: u32 = 2u;
// Check points that name the pass of a failure (surge_gpu's CHECK_PASSES, index = code).
const PASS_ADVECT: u32 = 1u;
const PASS_PRESSURE: u32 = 2u;
const PASS_G2P: u32 = 3u;
const PASS_MAX_SPEED: u32 = 4u;

// Words of the solver scalar block (ScratchBuffers::scalars) that the host reads after a solve.
const SCALAR_ITERATIONS: u32 = 0u;    // u32: iterations actually performed
const SCALAR_RESIDUAL: u32 = 1u;      // f32: final relative residual ||r||inf / ||b||inf
const SCALAR_CONVERGED: u32 = 2u;     // u32: 1 once the residual met the tolerance (pressure: 2 at its f32 floor)
const SCALAR_MAX_DIVERGENCE: u32 = 3u; // f32: max |div u| over fluid cells after projection, 1/s
// Words 4.. belong to the pressure solvers (alpha, beta, rho ...).
