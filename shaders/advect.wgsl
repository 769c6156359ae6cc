// Pass 1, advect: moves each particle by RK2 (midpoint) through the face velocities, trilinear, then clamps it into the domain.
//
// Twin: surge_cpu::advect::advect_particles with surge_cpu::interp::Trilinear. Positions are world
// metres in the buffer (xyz of a vec4, w kept); sampling works in grid space (cells) via inv_dx.
// One dispatch per particle chunk: `positions` is the chunk's, indexed locally; the status names
// the bad particle by its original index (`ids`, the user's order).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> velocity: array<f32>;       // u, then v, then w (m/s)
@group(0) @binding(2) var<storage, read_write> positions: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(4) var<uniform> chunk: Chunk;
@group(0) @binding(5) var<storage, read> ids: array<u32>;            // global slot -> original index

// Clamps q exactly like Trilinear::new: (x·inv_dx − offset) into [0, n − 1] of the component's lattice.
fn lattice_coord(x: f32, offset: f32, n: u32) -> f32 {
    return clamp(x * params.inv_dx - offset, 0.0, f32(n - 1u));
}

// Trilinear sample of component `axis` at world position x (m): the linear stencil with the lattice
// coordinate clamped into the lattice (constant extension at the walls), n = 1 handled by a zero step.
fn sample_axis(axis: u32, x: vec3<f32>) -> f32 {
    let fd = face_dims(params.dims, axis);
    let o = face_offset(axis);
    let stride = vec3<u32>(1u, fd.x, fd.x * fd.y);
    var base = vec3<u32>(0u);
    var step = vec3<u32>(0u);
    var t = vec3<f32>(0.0);
    for (var d = 0u; d < 3u; d++) {
        let n = fd[d];
        let q = lattice_coord(x[d], o[d], n);
        // q ≥ 0, so the conversion is floor; the last cell of the lattice is n − 2 (0 when n = 1).
        let i0 = min(u32(q), max(n, 2u) - 2u);
        base[d] = i0;
        t[d] = q - f32(i0);
        step[d] = select(0u, stride[d], n > 1u);
    }
    let b = face_base(params.face_counts, axis) + base.x + fd.x * (base.y + fd.y * base.z);
    var s = 0.0;
    // Corner c = (a, bb, cc) bits in the CPU's order, so the sum runs in the same order.
    for (var c = 0u; c < 8u; c++) {
        let a = c & 1u;
        let bb = (c >> 1u) & 1u;
        let cc = c >> 2u;
        let index = b + a * step.x + bb * step.y + cc * step.z;
        let wx = select(1.0 - t.x, t.x, a == 1u);
        let wy = select(1.0 - t.y, t.y, bb == 1u);
        let wz = select(1.0 - t.z, t.z, cc == 1u);
        s += wx * wy * wz * velocity[index];
    }
    return s;
}

fn sample_velocity(x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(sample_axis(0u, x), sample_axis(1u, x), sample_axis(2u, x));
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = thread_index(gid);
    // chunk.count is the chunk's capacity; params.particle_count the live particles (emitters, sinks).
    if p >= chunk.count || chunk.first + p >= params.particle_count {
        return;
    }
    let dt = params.gravity_dt.w;
    // Particles stay WALL_MARGIN (1e-3) of a cell inside the walls (surge_cpu::advect::WALL_MARGIN).
    let margin = 1e-3 * params.dx;
    let extent = vec3<f32>(params.dims.xyz) * params.dx;
    let lo = vec3<f32>(margin);
    let hi = extent - vec3<f32>(margin);
    let x = positions[p];
    let v1 = sample_velocity(x.xyz);
    let mid = clamp(x.xyz + v1 * (0.5 * dt), lo, hi);
    let v2 = sample_velocity(mid);
    let moved = x.xyz + v2 * dt;
    if any_non_finite(moved) {
        atomicOr(&status[STATUS_NAN_VELOCITY], FLAG_NAN);
        atomicMin(&status[STATUS_FIRST_BAD_PARTICLE], ids[chunk.first + p]);
        note_pass(PASS_ADVECT);
    }
    positions[p] = vec4<f32>(clamp(moved, lo, hi), x.w);
}

// The first failed check of the frame names its pass: only the first writer's code sticks.
fn note_pass(code: u32) {
    loop {
        let r = atomicCompareExchangeWeak(&status[STATUS_FIRST_PASS], 0u, code);
        if r.exchanged || r.old_value != 0u {
            break;
        }
    }
}
