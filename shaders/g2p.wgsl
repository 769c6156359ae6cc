// Pass 12, G2P: each particle's new velocity from the face velocities (PIC, FLIP blend or APIC) and, for APIC, its affine vectors.
//
// Twin: surge_cpu::g2p::grid_to_particles. PIC: v = I(u_new). FLIP: v = α(v + I(u_new − u_old)) +
// (1 − α)·I(u_new), α = flip_ratio. APIC (Jiang et al. 2015, on the MAC grid): v = I(u_new) and per
// component c = Σ ∇w·u (linear) or D⁻¹ Σ w·u·(x_f − x_p), D = Δx²/4 (quadratic). Positions are world
// metres; stencils in cells (x·inv_dx). Nodes outside the lattice are clamped onto it (constant
// extension), exactly like surge_cpu::interp::for_each_node; the linear non-APIC path uses the
// clamped-coordinate trilinear stencil of surge_cpu::interp::Trilinear, as the CPU does.
// One dispatch per particle chunk: positions, velocities and affine are the chunk's (local index);
// the status names a bad particle by its original index (`ids`, the user's order).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> velocity: array<f32>;          // u, v, w faces (m/s)
@group(0) @binding(2) var<storage, read> velocity_old: array<f32>;      // saved after P2G (m/s)
@group(0) @binding(3) var<storage, read> positions: array<vec4<f32>>;   // world metres
@group(0) @binding(4) var<storage, read_write> velocities: array<vec4<f32>>; // m/s
// APIC vectors (1/s): c_u of the chunk's particles, then c_v, then c_w, each block chunk.count long.
@group(0) @binding(5) var<storage, read_write> affine: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(7) var<uniform> chunk: Chunk;
@group(0) @binding(8) var<storage, read> ids: array<u32>;              // global slot -> original index

// The test-only fault hook (sim/checks.rs): true only in the pipeline variant that
// G2pPass::with_fault_hook builds for a planned fault's substep.
override FAULT_HOOK: bool = false;

// What one component's update produces.
struct Component {
    v: f32,          // new particle velocity component, m/s
    c: vec3<f32>,    // APIC affine vector, 1/s (0 unless APIC)
}

// Linear kernel without APIC: one trilinear stencil (q clamped into the lattice, base ≤ n − 2, a zero
// step where n = 1) weights both the new and the saved field.
fn trilinear(axis: u32, x: vec3<f32>, v: f32, alpha: f32) -> f32 {
    let fd = face_dims(params.dims, axis);
    let o = face_offset(axis);
    let stride = vec3<u32>(1u, fd.x, fd.x * fd.y);
    var base = vec3<u32>(0u);
    var step = vec3<u32>(0u);
    var t = vec3<f32>(0.0);
    for (var d = 0u; d < 3u; d++) {
        let n = fd[d];
        let q = clamp(x[d] * params.inv_dx - o[d], 0.0, f32(n - 1u));
        let i0 = min(u32(q), max(n, 2u) - 2u);
        base[d] = i0;
        t[d] = q - f32(i0);
        step[d] = select(0u, stride[d], n > 1u);
    }
    let b = face_base(params.face_counts, axis) + base.x + fd.x * (base.y + fd.y * base.z);
    var pic = 0.0;
    var old = 0.0;
    for (var c = 0u; c < 8u; c++) {
        let a = c & 1u;
        let bb = (c >> 1u) & 1u;
        let cc = c >> 2u;
        let index = b + a * step.x + bb * step.y + cc * step.z;
        let wx = select(1.0 - t.x, t.x, a == 1u);
        let wy = select(1.0 - t.y, t.y, bb == 1u);
        let wz = select(1.0 - t.z, t.z, cc == 1u);
        let w = wx * wy * wz;
        pic += w * velocity[index];
        old += w * velocity_old[index];
    }
    if alpha > 0.0 {
        return alpha * (v + pic - old) + (1.0 - alpha) * pic;
    }
    return pic;
}

// The general stencil (either kernel, APIC or not): nodes base .. base + len − 1 per axis, each
// clamped into the lattice, visited z outermost and x innermost like for_each_node.
fn stencil(axis: u32, x: vec3<f32>, v: f32, alpha: f32, apic: bool) -> Component {
    let kernel = params.kernel;
    let fd = face_dims(params.dims, axis);
    let first = face_base(params.face_counts, axis);
    let o = face_offset(axis);
    let q = x * params.inv_dx - o;
    let base = vec3<i32>(stencil_base(kernel, q.x), stencil_base(kernel, q.y), stencil_base(kernel, q.z));
    let len = stencil_len(kernel);
    // Per-axis weights and derivatives (per cell) of the up-to-3 nodes.
    var w: array<vec3<f32>, 3>;
    var dw: array<vec3<f32>, 3>;
    for (var m = 0; m < len; m++) {
        let s = q - vec3<f32>(base + vec3<i32>(m));
        w[m] = vec3<f32>(kernel_weight(kernel, s.x), kernel_weight(kernel, s.y), kernel_weight(kernel, s.z));
        dw[m] = vec3<f32>(kernel_derivative(kernel, s.x), kernel_derivative(kernel, s.y), kernel_derivative(kernel, s.z));
    }
    let top = vec3<i32>(fd) - vec3<i32>(1);
    var pic = 0.0;
    var delta = 0.0;
    var c = vec3<f32>(0.0);
    for (var cz = 0; cz < len; cz++) {
        let nk = base.z + cz;
        let k = u32(clamp(nk, 0, top.z));
        for (var by = 0; by < len; by++) {
            let nj = base.y + by;
            let j = u32(clamp(nj, 0, top.y));
            let wjk = w[by].y * w[cz].z;
            for (var ax = 0; ax < len; ax++) {
                let ni = base.x + ax;
                let i = u32(clamp(ni, 0, top.x));
                let wn = w[ax].x * wjk;
                let f = first + i + fd.x * (j + fd.y * k);
                let un = velocity[f];
                pic += wn * un;
                if alpha > 0.0 {
                    delta += wn * (un - velocity_old[f]);
                }
                if apic {
                    if kernel == KERNEL_LINEAR {
                        // ∇w in 1/m: the stencil's derivative is per cell.
                        let grad = vec3<f32>(
                            dw[ax].x * wjk,
                            w[ax].x * dw[by].y * w[cz].z,
                            w[ax].x * w[by].y * dw[cz].z,
                        );
                        c += grad * (un * params.inv_dx);
                    } else {
                        // D⁻¹ = 4/Δx²; x_f from the unclamped node, as on the CPU.
                        let xf = (vec3<f32>(vec3<i32>(ni, nj, nk)) + o) * params.dx;
                        c += (xf - x) * (wn * un * 4.0 * params.inv_dx * params.inv_dx);
                    }
                }
            }
        }
    }
    var out: Component;
    out.v = select(pic, alpha * (v + delta) + (1.0 - alpha) * pic, alpha > 0.0);
    out.c = c;
    return out;
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = thread_index(gid);
    // chunk.count is the chunk's capacity; params.particle_count the live particles (emitters, sinks).
    if p >= chunk.count || chunk.first + p >= params.particle_count {
        return;
    }
    let x = positions[p].xyz;
    let old = velocities[p];
    let apic = params.transfer == TRANSFER_APIC;
    let alpha = select(0.0, params.flip_ratio, params.transfer == TRANSFER_FLIP);
    var v = old.xyz;
    var bad = false;
    if params.kernel == KERNEL_LINEAR && !apic {
        for (var axis = 0u; axis < 3u; axis++) {
            v[axis] = trilinear(axis, x, old[axis], alpha);
        }
    } else {
        for (var axis = 0u; axis < 3u; axis++) {
            let r = stencil(axis, x, old[axis], alpha, apic);
            v[axis] = r.v;
            if apic {
                affine[axis * chunk.count + p] = vec4<f32>(r.c, 0.0);
                bad = bad || any_non_finite(r.c);
            }
        }
    }
    let id = ids[chunk.first + p];
    // The test-only fault of sim/checks.rs: as if G2P had produced words 9..11 for this particle.
    // Compiled in only for the substep a fault is planned in (FAULT_HOOK), so a real run reads none.
    if FAULT_HOOK && atomicLoad(&status[STATUS_FAULT]) == id + 1u {
        v = bitcast<vec3<f32>>(vec3<u32>(
            atomicLoad(&status[STATUS_FAULT + 1u]),
            atomicLoad(&status[STATUS_FAULT + 2u]),
            atomicLoad(&status[STATUS_FAULT + 3u]),
        ));
    }
    bad = bad || any_non_finite(v);
    if bad {
        atomicOr(&status[STATUS_NAN_VELOCITY], FLAG_NAN);
        atomicMin(&status[STATUS_FIRST_BAD_PARTICLE], id);
        note_pass(PASS_G2P);
    } else if params.runaway_speed > 0.0 && length(v) > params.runaway_speed {
        // Faster than the CFL plan can explain (surge_cpu::runaway_speed): blown up.
        atomicOr(&status[STATUS_NAN_VELOCITY], FLAG_RUNAWAY);
        atomicMin(&status[STATUS_FIRST_BAD_PARTICLE], id);
        atomicMax(&status[STATUS_RUNAWAY_SPEED], bitcast<u32>(length(v)));
        note_pass(PASS_G2P);
    }
    velocities[p] = vec4<f32>(v, old.w);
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
