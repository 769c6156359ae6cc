// Pass 11, extrapolate: one Jacobi layer filling each unknown face with the average of its known lattice neighbours.
//
// Twin: surge_cpu::extrapolate::extrapolate_velocity. Each layer reads the previous state (src) and
// writes the next (dst), so the result does not depend on thread order; the host ping-pongs between
// the field and scratch buffers. Neighbours are the +-1 faces along each axis of the face's own
// component lattice, visited -x, +x, -y, +y, -z, +z and summed from 0 in that order, then divided with
// a correctly rounded division, so the averages are bit-identical to the CPU's. Entry points:
// - `layer`: one layer;
// - `last_layer`: one layer, then faces still unknown get velocity 0 (the CPU's final zeroing);
// - `zero_unknown`: only the zeroing (a run of 0 layers).
// Velocities m/s; valid flags u32 0/1.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src_velocity: array<f32>;
@group(0) @binding(2) var<storage, read> src_valid: array<u32>;
@group(0) @binding(3) var<storage, read_write> dst_velocity: array<f32>;
@group(0) @binding(4) var<storage, read_write> dst_valid: array<u32>;

// sum / n, correctly rounded (what the CPU's f32 division gives), for n in 1..=6.
// Vulkan only bounds f32 division to 2.5 ulp, so q0 = sum / n may be off by a few ulp. The remainder
// r = sum - n·q0 is computed exactly: q0 is split into hi (12 significant bits) and lo (the rest), so
// hi·n and lo·n are exact (<= 15 bits), sum - hi·n is exact by Sterbenz' lemma, and r, a small
// multiple of ulp(q0), is representable. q0 + r/n then rounds to the nearest float of sum/n: the
// error of r/n (ulp-sized relative to r, ~2^-22 ulp(q0)) is far below the distance of sum/n from any
// rounding midpoint (>= ulp/12 for n <= 6, no ties). Exact products also make fused multiply-adds
// harmless. Subnormal results may differ where a driver flushes them.
fn div_small(sum: f32, n: u32) -> f32 {
    let nf = f32(n);
    let q0 = sum / nf;
    if !(abs(q0) <= 3.0e38) {
        return q0;
    }
    let hi = bitcast<f32>(bitcast<u32>(q0) & 0xfffff000u);
    let lo = q0 - hi;
    let r = (sum - hi * nf) - lo * nf;
    return q0 + r / nf;
}

// Adds face g of src to the running sum when it is known.
fn visit(g: u32, sum: ptr<function, f32>, n: ptr<function, u32>) {
    if src_valid[g] != 0u {
        *sum = *sum + src_velocity[g];
        *n = *n + 1u;
    }
}

fn step(gid: vec3<u32>, extrapolate: bool, zero_unknown: bool) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    if src_valid[f] != 0u {
        dst_velocity[f] = src_velocity[f];
        dst_valid[f] = src_valid[f];
        return;
    }
    var value = src_velocity[f];
    var known = 0u;
    if extrapolate {
        let axis = face_axis_of(params.face_counts, f);
        let base = face_base(params.face_counts, axis);
        let fd = face_dims(params.dims, axis);
        let l = f - base;
        let i = l % fd.x;
        let j = (l / fd.x) % fd.y;
        let k = l / (fd.x * fd.y);
        // Strides of the component's lattice, x fastest.
        let sy = fd.x;
        let sz = fd.x * fd.y;
        var sum = 0.0;
        var n = 0u;
        if i > 0u {
            visit(f - 1u, &sum, &n);
        }
        if i + 1u < fd.x {
            visit(f + 1u, &sum, &n);
        }
        if j > 0u {
            visit(f - sy, &sum, &n);
        }
        if j + 1u < fd.y {
            visit(f + sy, &sum, &n);
        }
        if k > 0u {
            visit(f - sz, &sum, &n);
        }
        if k + 1u < fd.z {
            visit(f + sz, &sum, &n);
        }
        if n > 0u {
            value = div_small(sum, n);
            known = 1u;
        }
    }
    if known == 0u && zero_unknown {
        value = 0.0;
    }
    dst_velocity[f] = value;
    dst_valid[f] = known;
}

@compute @workgroup_size(WG)
fn layer(@builtin(global_invocation_id) gid: vec3<u32>) {
    step(gid, true, false);
}

@compute @workgroup_size(WG)
fn last_layer(@builtin(global_invocation_id) gid: vec3<u32>) {
    step(gid, true, true);
}

@compute @workgroup_size(WG)
fn zero_unknown(@builtin(global_invocation_id) gid: vec3<u32>) {
    step(gid, false, true);
}
