// Pass 6b, implicit viscosity: (I − νΔt∇²) u* = u on the MAC faces next to liquid, by Jacobi-preconditioned CG.
//
// Twin: surge_cpu::viscosity (the same system, there solved per component by MIC(0)-PCG in f64; here one CG over
// all faces, u then v then w, in f32: the components are independent, so one CG on their direct sum converges
// to the same solution). Unknowns: faces that are not solid faces and touch a FLUID cell. Row f reads
//   diag_f·u_f − α·Σ_{unknown neighbours g} u_g = b_f,   α = νΔt/Δx²,
// diag_f = 1 + α·(unknown and solid-face neighbours) + wall·(neighbours across a tangential wall), wall = 2α for
// no slip (mirror ghost −u), 0 for free slip; air neighbours (Neumann) add nothing. `setup` stores diag per face
// (0 off the unknowns, which marks them) and b = u; the iterate is field.velocity itself (warm start u).
// Dot products: workgroup trees → `reduce` levels → the last level inside the single-workgroup kernels, pairs of
// (f32 sum, u32 max of |x| bits) throughout (shared/krylov.wgsl); the α, β and direction steps and the stop on
// V_DONE are shared/cg.wgsl's.

struct Viscosity {
    nu: f32,        // kinematic viscosity, m²/s
    no_slip: u32,   // 1: no-slip walls, 0: free slip
    tolerance: f32, // stop once ‖r‖∞ ≤ tolerance·‖b‖∞
    reserved: u32,
}

// Which level `reduce` reads (1 = the per-workgroup partials of the producing kernel); 0 elsewhere.
struct Level {
    index: u32,
    reserved0: u32,
    reserved1: u32,
    reserved2: u32,
}

// Words of the viscosity scalar block (passes/viscosity.rs mirrors them); 0..=3 are copied into the frame report.
const V_ITERATIONS: u32 = 0u; // u32: CG iterations done
const V_RESIDUAL: u32 = 1u;   // f32: relative residual ‖r‖∞/‖b‖∞ of the last iterate (recursive r)
const V_CONVERGED: u32 = 2u;  // u32: 1 once it met the tolerance
const V_DONE: u32 = 3u;       // u32: 1 once the iteration stopped
const V_BNORM: u32 = 4u;      // f32: ‖b‖∞ over the unknowns
const V_RHO: u32 = 5u;        // f32: ρ = r·D⁻¹r
const V_ALPHA: u32 = 6u;      // f32: CG step α
const V_BETA: u32 = 7u;       // f32: CG β (0: restart, s = z)
// The words cg.wgsl's steps use.
const CG_ITERATIONS: u32 = V_ITERATIONS;
const CG_DONE: u32 = V_DONE;
const CG_RHO: u32 = V_RHO;
const CG_ALPHA: u32 = V_ALPHA;
const CG_BETA: u32 = V_BETA;

const KIND_UNKNOWN: u32 = 0u;
const KIND_SOLID: u32 = 1u;  // a solid face with a known velocity (wall normal to the component, side of a solid)
const KIND_BURIED: u32 = 2u; // between two solid cells
const KIND_FREE: u32 = 3u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> visc: Viscosity;
@group(0) @binding(2) var<uniform> level: Level;
@group(0) @binding(3) var<storage, read> cell_type: array<u32>;
@group(0) @binding(4) var<storage, read_write> x: array<f32>;    // field.velocity: the iterate
@group(0) @binding(5) var<storage, read_write> b: array<f32>;    // right-hand side
@group(0) @binding(6) var<storage, read_write> diag: array<f32>; // diagonal, 0 off the unknowns
@group(0) @binding(7) var<storage, read_write> r: array<f32>;
@group(0) @binding(8) var<storage, read_write> s: array<f32>;
@group(0) @binding(9) var<storage, read_write> q: array<f32>;
@group(0) @binding(10) var<storage, read_write> partials: array<vec2<u32>>;
@group(0) @binding(11) var<storage, read_write> scalars: array<u32>;

fn alpha() -> f32 {
    return visc.nu * params.gravity_dt.w * params.inv_dx * params.inv_dx;
}

fn cell_at(c: vec3<u32>) -> u32 {
    return cell_type[cell_index(params.dims, c)];
}

// What face p of component `axis` is to the system (the CPU's FaceKind).
fn face_kind(axis: u32, p: vec3<u32>) -> u32 {
    let n = p[axis];
    let has_lo = n > 0u;
    let has_hi = n < params.dims[axis];
    var lo = CELL_SOLID;
    var hi = CELL_SOLID;
    if has_lo {
        var c = p;
        c[axis] = n - 1u;
        lo = cell_at(c);
    }
    if has_hi {
        hi = cell_at(p);
    }
    if has_lo && has_hi && lo == CELL_SOLID && hi == CELL_SOLID {
        return KIND_BURIED;
    }
    if lo == CELL_SOLID || hi == CELL_SOLID {
        return KIND_SOLID;
    }
    if lo == CELL_FLUID || hi == CELL_FLUID {
        return KIND_UNKNOWN;
    }
    return KIND_FREE;
}

// Lattice stride of direction `dir` in component `axis`'s face lattice.
fn stride(fd: vec3<u32>, dir: u32) -> u32 {
    if dir == 0u { return 1u; }
    if dir == 1u { return fd.x; }
    return fd.x * fd.y;
}

// Σ over the unknown neighbours g of face f of v_g (v = x or s), neighbours in the CPU's order +x, −x, +y, −y, +z, −z.
fn neighbour_sum_x(f: u32) -> f32 {
    let axis = face_axis_of(params.face_counts, f);
    let p = face_coords_of(params.dims, params.face_counts, f, axis);
    let fd = face_dims(params.dims, axis);
    var sum = 0.0;
    for (var d = 0u; d < 3u; d++) {
        let st = stride(fd, d);
        if p[d] + 1u < fd[d] && diag[f + st] > 0.0 { sum += x[f + st]; }
        if p[d] > 0u && diag[f - st] > 0.0 { sum += x[f - st]; }
    }
    return sum;
}

fn neighbour_sum_s(f: u32) -> f32 {
    let axis = face_axis_of(params.face_counts, f);
    let p = face_coords_of(params.dims, params.face_counts, f, axis);
    let fd = face_dims(params.dims, axis);
    var sum = 0.0;
    for (var d = 0u; d < 3u; d++) {
        let st = stride(fd, d);
        if p[d] + 1u < fd[d] && diag[f + st] > 0.0 { sum += s[f + st]; }
        if p[d] > 0u && diag[f - st] > 0.0 { sum += s[f - st]; }
    }
    return sum;
}

fn pair(sum: f32, maxbits: u32) -> vec2<u32> {
    return vec2<u32>(bitcast<u32>(sum), maxbits);
}

// The last level (at most WG pairs) of a reduction over the faces, reduced by one workgroup.
fn top_pair(lid: u32) -> vec2<u32> {
    let top = top_span(params.face_counts.w);
    var v = vec2<u32>(0u, 0u);
    if lid < top.y {
        v = partials[top.x + lid];
    }
    return tree_pair(lid, v);
}

// Level-1 partial of workgroup `wid` of a reduction over the faces.
fn write_partial(lid: u32, wid: vec3<u32>, v: vec2<u32>) {
    let g = partial_slot(lid, wid, params.face_counts.w);
    if g != NO_PARTIAL {
        partials[g] = v;
    }
}

// Per face: diag (0 off the unknowns), b = u; level-1 partials of ‖b‖∞ over the unknowns.
@compute @workgroup_size(WG)
fn setup(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let f = thread_index(gid);
    var m = 0u;
    if f < params.face_counts.w {
        let axis = face_axis_of(params.face_counts, f);
        let p = face_coords_of(params.dims, params.face_counts, f, axis);
        let fd = face_dims(params.dims, axis);
        let a = alpha();
        let wall = select(0.0, 2.0 * a, visc.no_slip != 0u);
        var d = 0.0;
        if face_kind(axis, p) == KIND_UNKNOWN {
            d = 1.0;
            for (var dir = 0u; dir < 3u; dir++) {
                for (var up = 0u; up < 2u; up++) {
                    var inside = p[dir] > 0u;
                    if up == 1u {
                        inside = p[dir] + 1u < fd[dir];
                    }
                    if !inside {
                        d += wall;
                        continue;
                    }
                    var g = p;
                    if up == 1u { g[dir] = p[dir] + 1u; } else { g[dir] = p[dir] - 1u; }
                    let k = face_kind(axis, g);
                    if k == KIND_UNKNOWN || k == KIND_SOLID {
                        d += a;
                    } else if k == KIND_BURIED {
                        d += wall;
                    }
                }
            }
            m = abs_bits(x[f]);
        }
        diag[f] = d;
        b[f] = x[f];
    }
    write_partial(lid, wid, tree_pair(lid, pair(0.0, m)));
}

// One level of the pair reduction into the next (reduce.wgsl's reduce_sum and reduce_max at once).
@compute @workgroup_size(WG)
fn reduce(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let src = level_span(params.face_counts.w, level.index);
    let dst = level_span(params.face_counts.w, level.index + 1u);
    let t = thread_index(gid);
    var v = vec2<u32>(0u, 0u);
    if t < src.y {
        v = partials[src.x + t];
    }
    let total = tree_pair(lid, v);
    let g = wid.x + wid.y * ROW_GROUPS;
    if lid == 0u && g < dst.y {
        partials[dst.x + g] = total;
    }
}

// Single workgroup: ‖b‖∞. b = 0 on the unknowns: u* = 0 = u there, done after 0 iterations.
@compute @workgroup_size(WG)
fn begin(@builtin(local_invocation_index) lid: u32) {
    let m = top_pair(lid).y;
    if lid == 0u {
        scalars[V_BNORM] = m;
        if m == 0u {
            scalars[V_DONE] = 1u;
            scalars[V_CONVERGED] = 1u;
        } else if m >= NON_FINITE {
            scalars[V_DONE] = 1u;
            scalars[V_RESIDUAL] = m;
        }
    }
}

// r = b − A·x on the unknowns (0 elsewhere); level-1 partials of (ρ = Σ r²/diag, ‖r‖∞).
@compute @workgroup_size(WG)
fn residual(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    if stopped(lid) {
        return;
    }
    let f = thread_index(gid);
    var v = pair(0.0, 0u);
    if f < params.face_counts.w {
        let d = diag[f];
        var rf = 0.0;
        if d > 0.0 {
            rf = b[f] - (d * x[f] - alpha() * neighbour_sum_x(f));
            v = pair(rf * rf / d, abs_bits(rf));
        }
        r[f] = rf;
    }
    write_partial(lid, wid, tree_pair(lid, v));
}

// Single workgroup after `residual` or `update`: the relative residual and the convergence test, then
// β = ρ_new/ρ (0 on the first pass: s = z). A non-finite value stops the iteration with it as the residual.
@compute @workgroup_size(WG)
fn beta(@builtin(local_invocation_index) lid: u32) {
    if stopped(lid) {
        return;
    }
    let t = top_pair(lid);
    if lid == 0u {
        let rho_new = bitcast<f32>(t.x);
        let rel = bitcast<f32>(t.y) / scalar_f32(V_BNORM);
        scalars[V_RESIDUAL] = bitcast<u32>(rel);
        if non_finite(rel) || non_finite(rho_new) {
            scalars[V_RESIDUAL] = NON_FINITE | 0x400000u;
            scalars[V_DONE] = 1u;
            return;
        }
        if rel <= visc.tolerance {
            scalars[V_CONVERGED] = 1u;
            scalars[V_DONE] = 1u;
            return;
        }
        cg_beta(rho_new, scalars[V_ITERATIONS] == 0u);
    }
}

// s = D⁻¹r + β·s on the unknowns (s = D⁻¹r when β = 0, so a stale s cannot leak in through 0·NaN).
@compute @workgroup_size(WG)
fn direction(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w || scalars[V_DONE] != 0u {
        return;
    }
    let d = diag[f];
    if d <= 0.0 {
        return;
    }
    s[f] = cg_direction(r[f] / d, s[f]);
}

// q = A·s on the unknowns; level-1 partials of s·q.
@compute @workgroup_size(WG)
fn matvec(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    if stopped(lid) {
        return;
    }
    let f = thread_index(gid);
    var v = pair(0.0, 0u);
    if f < params.face_counts.w {
        let d = diag[f];
        if d > 0.0 {
            let sf = s[f];
            let qf = d * sf - alpha() * neighbour_sum_s(f);
            q[f] = qf;
            v = pair(sf * qf, 0u);
        }
    }
    write_partial(lid, wid, tree_pair(lid, v));
}

// Single workgroup: α = ρ/(s·q) and count the iteration; s·q ≤ 0 or not finite is a breakdown and stops.
@compute @workgroup_size(WG)
fn alpha_step(@builtin(local_invocation_index) lid: u32) {
    if stopped(lid) {
        return;
    }
    cg_alpha(lid, bitcast<f32>(top_pair(lid).x));
}

// x += α·s, r −= α·q on the unknowns; level-1 partials of (ρ_new = Σ r²/diag, ‖r‖∞).
@compute @workgroup_size(WG)
fn update(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    if stopped(lid) {
        return;
    }
    let f = thread_index(gid);
    var v = pair(0.0, 0u);
    if f < params.face_counts.w {
        let d = diag[f];
        if d > 0.0 {
            let a = scalar_f32(V_ALPHA);
            x[f] = x[f] + a * s[f];
            let rf = r[f] - a * q[f];
            r[f] = rf;
            v = pair(rf * rf / d, abs_bits(rf));
        }
    }
    write_partial(lid, wid, tree_pair(lid, v));
}
