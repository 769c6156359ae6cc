// Pass 9, pressure solve: the control shared by Jacobi, RBGS and PCG: setup, true residual, convergence checks, report.
//
// The system (docs/NUMERICS.md, "Pressure projection", twin surge_cpu::pressure): one unknown per fluid cell that has a
// non-solid neighbour; row c reads Σ_{open n} (p_c − p_n) = b_c, air neighbours holding p_n = 0, solid neighbours
// and the domain walls (outside the grid) dropping out. It is applied on the fly from the cell types; b is
// scratch.rhs (already scaled so that p is in Pa). Stopping rule: ‖b − A·p‖∞ ≤ tolerance·‖b‖∞ over the unknowns, or
// every row's residual within its f32 floor where that lies higher (see `floor_of` and `check`).
//
// Every solver carries its iterate as an unevaluated sum hi + lo of two f32 (double-float): hi is field.pressure
// (what is returned), lo = scratch.precond holds the rounding error of each update (|lo| ≤ ulp(hi)/2). Plain
// f32 updates p += δ lose δ's low bits every iteration, and that noise, not the f32 representation of p, is what
// held the residual an order of magnitude above the f32 floor (PCG, hydrostatic column 64 deep: 6.0e-5 against
// 5.0e-6). With lo the iterates follow the f64 CPU twin's to within an ulp, hi tends to the f32 nearest the exact
// solution (PCG on that column: 5.0e-6), and the checks test the residual of hi: exactly what the host gets.
//
// Words of ScratchBuffers::scalars (0..3 in the prelude; 4.. are the solvers', mirrored in passes/pressure.rs).
// Every access here is atomic because the setup counts with atomics (integer adds and ORs are order-free).

const METHOD_PCG: u32 = 2u;   // METHOD_MGPCG = 3 is CG too (singular handling alike)
const SCALAR_DONE: u32 = 4u;        // u32: 1 once the iteration stopped (converged, breakdown, NaN, or b = 0)
const SCALAR_BNORM: u32 = 5u;       // f32: ‖b − mean‖∞ over the unknowns
const SCALAR_B_MEAN: u32 = 6u;      // f32: mean of b over the unknowns when the system is singular, else 0
const SCALAR_OPEN: u32 = 10u;       // u32: 1 when some unknown has an air neighbour (a Dirichlet row)
const SCALAR_UNKNOWNS: u32 = 11u;   // u32: number of unknowns
const SCALAR_SINGULAR: u32 = 12u;   // u32: 1 for PCG on a system without Dirichlet rows (mean projected out)
const SCALAR_X_MEAN: u32 = 13u;     // f32: mean of the solution removed at the end of a singular solve
const SCALAR_BEST: u32 = 14u;       // f32: smallest relative residual of any check so far
const SCALAR_STALE: u32 = 15u;      // u32: checks since the last new smallest residual
const SCALAR_Z_MEAN: u32 = 16u;     // f32: mean of MGPCG's z = M⁻¹r over the unknowns (singular solves only)
const SCALAR_OVER: u32 = 17u;       // u32: 1 when the last residual pass met a row above its allowance (see `floor_of`)
const CONVERGED_TOLERANCE: u32 = 1u; // SCALAR_CONVERGED: ‖r‖∞ ≤ tolerance·‖b‖∞
const CONVERGED_FLOOR: u32 = 2u;     // SCALAR_CONVERGED: not that, but every cell within its f32 floor
const EPS: f32 = 1.1920929e-7;       // 2⁻²³, f32 machine epsilon
// Checks without a new smallest residual after which the iteration is declared stalled (see `check`).
const STALL_CHECKS: u32 = 16u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> solver: Solver;
@group(0) @binding(2) var<storage, read> cell_type: array<u32>;
@group(0) @binding(3) var<storage, read> rhs: array<f32>;
@group(0) @binding(4) var<storage, read> x: array<f32>;
@group(0) @binding(5) var<storage, read_write> partials: array<u32>;
@group(0) @binding(6) var<storage, read_write> scalars: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read_write> y: array<f32>;
@group(0) @binding(8) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(9) var<storage, read_write> lo: array<f32>;
@group(0) @binding(10) var<storage, read> face_open: array<f32>; // face weights (see side_open)

var<workgroup> wg_unknowns: atomic<u32>;
var<workgroup> wg_open: atomic<u32>;
var<workgroup> wg_over: atomic<u32>;

fn scalar_f32(word: u32) -> f32 {
    return bitcast<f32>(atomicLoad(&scalars[word]));
}

// One neighbour's term of (A·x)_c in difference form, and its share of the diagonal: fluid → (x_c − x_n, 1),
// air → (x_c, 1) (p = 0 there), solid → nothing.
fn term(n: u32, xc: f32, w: f32) -> vec2<f32> {
    let t = cell_type[n];
    if t == CELL_FLUID {
        return vec2<f32>(w * (xc - x[n]), w);
    }
    if t == CELL_AIR {
        return vec2<f32>(w * xc, w);
    }
    return vec2<f32>(0.0, 0.0);
}

// ((A·x)_c, diag_c) of fluid cell c, neighbours in the CPU's order +x, −x, +y, −y, +z, −z. The difference form
// Σ (x_c − x_n) equals diag·x_c − Σ x_n, but a difference of close neighbours is exact in f32 (Sterbenz), so the
// residual stays accurate where p ≫ b (a deep tank), which diag·x_c − Σ x_n would lose to rounding.
fn stencil(c: u32) -> vec2<f32> {
    let d = params.dims;
    let q = cell_coords(d, c);
    let xc = x[c];
    var a = vec2<f32>(0.0, 0.0);
    if q.x + 1u < d.x { a += term(c + 1u, xc, side_open(q, 0u)); }
    if q.x > 0u { a += term(c - 1u, xc, side_open(q, 1u)); }
    if q.y + 1u < d.y { a += term(c + d.x, xc, side_open(q, 2u)); }
    if q.y > 0u { a += term(c - d.x, xc, side_open(q, 3u)); }
    if q.z + 1u < d.z { a += term(c + d.x * d.y, xc, side_open(q, 4u)); }
    if q.z > 0u { a += term(c - d.x * d.y, xc, side_open(q, 5u)); }
    return a;
}

// (A·lo)_c in difference form (fluid cell c): the low part's share of the residual of hi + lo.
fn stencil_lo(c: u32) -> f32 {
    let d = params.dims;
    let q = cell_coords(d, c);
    let lc = lo[c];
    var a = 0.0;
    if q.x + 1u < d.x { a += term_lo(c + 1u, lc, side_open(q, 0u)); }
    if q.x > 0u { a += term_lo(c - 1u, lc, side_open(q, 1u)); }
    if q.y + 1u < d.y { a += term_lo(c + d.x, lc, side_open(q, 2u)); }
    if q.y > 0u { a += term_lo(c - d.x, lc, side_open(q, 3u)); }
    if q.z + 1u < d.z { a += term_lo(c + d.x * d.y, lc, side_open(q, 4u)); }
    if q.z > 0u { a += term_lo(c - d.x * d.y, lc, side_open(q, 5u)); }
    return a;
}

fn term_lo(n: u32, lc: f32, w: f32) -> f32 {
    let t = cell_type[n];
    if t == CELL_FLUID {
        return w * (lc - lo[n]);
    }
    return select(0.0, w * lc, t == CELL_AIR);
}

// Spacing of the f32 values around |v| (exact for normal v; 0 for 0 and subnormals, inf for inf and NaN).
fn ulp(v: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(v) & 0x7f800000u) * EPS;
}

// The f32 floor of row c for the iterate x, in the units of b: rounding the exact solution p* to f32 moves every
// p by at most half its ulp, so its residual in row c is at most F_c = Σ_{open n} w·(ulp(x_c) + ulp(x_n))/2
// (an air neighbour holds p = 0 exactly); evaluating the residual in f32 adds at most E_c = 4ε·(|b_c| + Σ |w·(x_c −
// x_n)|) (each term rounded once or twice, six terms summed, then subtracted from b_c). No f32 vector can be
// promised a smaller residual, so a check accepts row c at |r_c| ≤ max(tolerance·‖b‖∞, F_c + E_c) (see `check`).
fn floor_of(c: u32, b: f32) -> f32 {
    let d = params.dims;
    let q = cell_coords(d, c);
    let xc = x[c];
    let uc = ulp(xc);
    var f = 0.0;
    var t = abs(b);
    var n = cell_neighbours(d, c, q);
    for (var i = 0u; i < 6u; i++) {
        if n[i] == NO_CELL {
            continue;
        }
        let w = side_open(q, i);
        let kind = cell_type[n[i]];
        if kind == CELL_FLUID {
            let xn = x[n[i]];
            f += w * (uc + ulp(xn));
            t += abs(w * (xc - xn));
        } else if kind == CELL_AIR {
            f += w * uc;
            t += abs(w * xc);
        }
    }
    return 0.5 * f + 4.0 * EPS * t;
}

// (non-solid neighbours, air neighbours) of cell c.
fn open_air(c: u32) -> vec2<u32> {
    let d = params.dims;
    let q = cell_coords(d, c);
    var n = cell_neighbours(d, c, q);
    var open = 0u;
    var air = 0u;
    for (var i = 0u; i < 6u; i++) {
        if n[i] != NO_CELL && side_open(q, i) > 0.0 {
            let t = cell_type[n[i]];
            open += select(0u, 1u, t != CELL_SOLID);
            air += select(0u, 1u, t == CELL_AIR);
        }
    }
    return vec2<u32>(open, air);
}

// Whether cell c is an unknown: fluid with at least one non-solid neighbour (else diag = 0, p = 0).
fn is_unknown(c: u32) -> bool {
    return cell_type[c] == CELL_FLUID && open_air(c).x > 0u;
}

// Level-1 partial of workgroup `wid` of a reduction over the cells (shared/krylov.wgsl's layout).
fn write_partial(lid: u32, wid: vec3<u32>, v: u32) {
    let g = partial_slot(lid, wid, params.dims.w);
    if g != NO_PARTIAL {
        partials[g] = v;
    }
}

// The whole workgroup leaves together when scalars[word] != 0 (uniform, so barriers may follow).
fn flag_set(lid: u32, word: u32) -> bool {
    if lid == 0u {
        wg_flag = atomicLoad(&scalars[word]);
    }
    return workgroupUniformLoad(&wg_flag) != 0u;
}

fn stop_non_finite(bits: u32) {
    atomicStore(&scalars[SCALAR_DONE], 1u);
    atomicStore(&scalars[SCALAR_RESIDUAL], bits);
    atomicOr(&status[STATUS_NAN_PRESSURE], 1u);
    note_pass(PASS_PRESSURE);
}

// Setup, per cell: zero p where it is not an unknown (y = pressure) and the low part lo everywhere; level-1
// partials of Σ b over the unknowns; count the unknowns and note a Dirichlet row (atomics into words the host
// cleared).
@compute @workgroup_size(WG)
fn prepare(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let c = thread_index(gid);
    var b = 0.0;
    if c < params.dims.w {
        lo[c] = 0.0;
        var unknown = false;
        if cell_type[c] == CELL_FLUID {
            let oa = open_air(c);
            unknown = oa.x > 0u;
            if oa.y > 0u {
                atomicOr(&wg_open, 1u);
            }
        }
        if unknown {
            b = rhs[c];
            atomicAdd(&wg_unknowns, 1u);
        } else {
            y[c] = 0.0;
        }
    }
    let total = tree_sum(lid, b);
    write_partial(lid, wid, bitcast<u32>(total));
    if lid == 0u {
        let u = atomicLoad(&wg_unknowns);
        if u > 0u {
            atomicAdd(&scalars[SCALAR_UNKNOWNS], u);
        }
        if atomicLoad(&wg_open) != 0u {
            atomicOr(&scalars[SCALAR_OPEN], 1u);
        }
    }
}

// Single workgroup: the mean of b, projected out when PCG meets a system with no Dirichlet row (all-fluid closed
// box: singular, solvable only for the zero-mean part of b, as in surge_cpu's pcg).
@compute @workgroup_size(WG)
fn begin_mean(@builtin(local_invocation_index) lid: u32) {
    let top = top_span(params.dims.w);
    var v = 0.0;
    if lid < top.y {
        v = bitcast<f32>(partials[top.x + lid]);
    }
    let total = tree_sum(lid, v);
    if lid == 0u {
        let unknowns = atomicLoad(&scalars[SCALAR_UNKNOWNS]);
        let singular = solver.method >= METHOD_PCG && unknowns > 0u
            && atomicLoad(&scalars[SCALAR_OPEN]) == 0u;
        var mean = 0.0;
        if singular {
            mean = total / f32(unknowns);
            atomicStore(&scalars[SCALAR_SINGULAR], 1u);
        }
        atomicStore(&scalars[SCALAR_B_MEAN], bitcast<u32>(mean));
    }
}

// Level-1 partials of max |b − mean| over the unknowns.
@compute @workgroup_size(WG)
fn rhs_norm(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    let c = thread_index(gid);
    let mean = scalar_f32(SCALAR_B_MEAN);
    var v = 0u;
    if c < params.dims.w && is_unknown(c) {
        v = abs_bits(rhs[c] - mean);
    }
    write_partial(lid, wid, tree_max(lid, v));
}

// Single workgroup: ‖b‖∞. b = 0 on the unknowns means p = 0 exactly: done, converged after 0 iterations
// (finalize zeroes p). A NaN or inf in b stops the solve and raises STATUS_NAN_PRESSURE.
@compute @workgroup_size(WG)
fn begin(@builtin(local_invocation_index) lid: u32) {
    let top = top_span(params.dims.w);
    var v = 0u;
    if lid < top.y {
        v = partials[top.x + lid];
    }
    let m = tree_max(lid, v);
    if lid == 0u {
        atomicStore(&scalars[SCALAR_BNORM], m);
        atomicStore(&scalars[SCALAR_BEST], NON_FINITE);
        if m == 0u {
            atomicStore(&scalars[SCALAR_DONE], 1u);
            atomicStore(&scalars[SCALAR_CONVERGED], 1u);
        } else if m >= NON_FINITE {
            stop_non_finite(m);
        }
    }
}

// Level-1 partials of ‖(b − mean) − A·x‖∞ over the unknowns (x = hi, the solution as returned). With `replace`,
// also the residual of the whole iterate hi + lo into y (PCG's residual replacement; 0 off the unknowns).
// Skipped once converged (not merely done: after a breakdown the final report still needs the true residual).
fn residual_pass(gid: vec3<u32>, lid: u32, wid: vec3<u32>, replace: bool) {
    if flag_set(lid, SCALAR_CONVERGED) {
        return;
    }
    let c = thread_index(gid);
    let mean = scalar_f32(SCALAR_B_MEAN);
    let bound = solver.tolerance * scalar_f32(SCALAR_BNORM);
    var v = 0u;
    if c < params.dims.w {
        var r = 0.0;
        if cell_type[c] == CELL_FLUID {
            let a = stencil(c);
            if a.y > 0.0 {
                let b = rhs[c] - mean;
                r = b - a.x;
                v = abs_bits(r);
                // Written so that a NaN residual counts as over.
                if !(abs(r) <= max(bound, floor_of(c, b))) {
                    atomicOr(&wg_over, 1u);
                }
                if replace {
                    r = r - stencil_lo(c);
                }
            }
        }
        if replace {
            y[c] = r;
        }
    }
    // tree_max's barriers make every thread's wg_over visible to thread 0.
    write_partial(lid, wid, tree_max(lid, v));
    if lid == 0u && atomicLoad(&wg_over) != 0u {
        atomicOr(&scalars[SCALAR_OVER], 1u);
    }
}

// The true residual's norm of x (Jacobi, RBGS checks; final reports).
@compute @workgroup_size(WG)
fn residual_norm(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    residual_pass(gid, lid, wid, false);
}

// The true residual of x into y (PCG's residual replacement at each check) and its norm.
@compute @workgroup_size(WG)
fn residual_replace(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    residual_pass(gid, lid, wid, true);
}

// Single workgroup: the convergence check every K iterations. Reads the residual pass's partials and its over flag
// (clearing it for the next pass), stores the relative residual (of hi, the f32 solution), and stops the iteration
// when it meets the tolerance (CONVERGED_TOLERANCE), or when every row is within its allowance
// max(tolerance·‖b‖∞, f32 floor) (CONVERGED_FLOOR, see `floor_of`): in a deep, nearly still tank (max|p| ≫ ‖b‖∞) the
// f32 floor lies above tolerance·‖b‖∞ in the deep rows, the tolerance cannot be met, and further iterations only
// shuffle rounding. It also stops on a residual that is not finite, and when the solve has stalled (no check set
// a new smallest residual for STALL_CHECKS checks) above its allowance: the report then says not converged, with
// the residual reached, and the rest of the recorded iterations are skipped instead of burnt. (hi alone standing
// still says nothing: the progress may be in lo.)
@compute @workgroup_size(WG)
fn check(@builtin(local_invocation_index) lid: u32) {
    var over = 0u;
    if lid == 0u {
        over = atomicExchange(&scalars[SCALAR_OVER], 0u);
    }
    if flag_set(lid, SCALAR_DONE) {
        return;
    }
    let top = top_span(params.dims.w);
    var v = 0u;
    if lid < top.y {
        v = partials[top.x + lid];
    }
    let m = tree_max(lid, v);
    if lid == 0u {
        let rel = bitcast<f32>(m) / scalar_f32(SCALAR_BNORM);
        let bits = abs_bits(rel);
        if bits >= NON_FINITE {
            stop_non_finite(bits);
        } else {
            atomicStore(&scalars[SCALAR_RESIDUAL], bits);
            if rel <= solver.tolerance || over == 0u {
                atomicStore(
                    &scalars[SCALAR_CONVERGED],
                    select(CONVERGED_FLOOR, CONVERGED_TOLERANCE, rel <= solver.tolerance),
                );
                atomicStore(&scalars[SCALAR_DONE], 1u);
                return;
            }
            // Non-negative floats order like their bits.
            if bits < atomicLoad(&scalars[SCALAR_BEST]) {
                atomicStore(&scalars[SCALAR_BEST], bits);
                atomicStore(&scalars[SCALAR_STALE], 0u);
            } else if atomicAdd(&scalars[SCALAR_STALE], 1u) + 1u >= STALL_CHECKS {
                atomicStore(&scalars[SCALAR_DONE], 1u);
            }
        }
    }
}

// Single workgroup: the final report of a solve that did not converge at a check (iteration cap, breakdown):
// the relative residual of what is returned, and whether it meets the tolerance, or its f32 floor, after all.
@compute @workgroup_size(WG)
fn finish(@builtin(local_invocation_index) lid: u32) {
    var over = 1u;
    if lid == 0u {
        over = atomicExchange(&scalars[SCALAR_OVER], 0u);
    }
    if flag_set(lid, SCALAR_CONVERGED) {
        return;
    }
    let top = top_span(params.dims.w);
    var v = 0u;
    if lid < top.y {
        v = partials[top.x + lid];
    }
    let m = tree_max(lid, v);
    if lid == 0u {
        let rel = bitcast<f32>(m) / scalar_f32(SCALAR_BNORM);
        if abs_bits(rel) >= NON_FINITE {
            stop_non_finite(abs_bits(rel));
        } else {
            atomicStore(&scalars[SCALAR_RESIDUAL], bitcast<u32>(rel));
            var converged = select(0u, CONVERGED_FLOOR, over == 0u);
            if rel <= solver.tolerance {
                converged = CONVERGED_TOLERANCE;
            }
            atomicStore(&scalars[SCALAR_CONVERGED], converged);
            atomicStore(&scalars[SCALAR_DONE], 1u);
        }
    }
}

// Jacobi after an odd number of sweeps: the last iterate is in x (the ping-pong vector); copy it into y = p
// unless the iteration stopped at a check (then p already holds the accepted iterate).
@compute @workgroup_size(WG)
fn finalize_copy(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w || atomicLoad(&scalars[SCALAR_DONE]) != 0u {
        return;
    }
    y[c] = x[c];
}

// Last touch on y = p: 0 everywhere when b = 0 (the answer); minus the solution's mean for a singular PCG solve.
@compute @workgroup_size(WG)
fn finalize(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    if atomicLoad(&scalars[SCALAR_BNORM]) == 0u {
        y[c] = 0.0;
        return;
    }
    if atomicLoad(&scalars[SCALAR_SINGULAR]) != 0u && is_unknown(c) {
        y[c] = y[c] - scalar_f32(SCALAR_X_MEAN);
    }
}

// Singular PCG only: level-1 partials of Σ x over the unknowns.
@compute @workgroup_size(WG)
fn x_sum(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    if !flag_set(lid, SCALAR_SINGULAR) {
        return;
    }
    let c = thread_index(gid);
    var v = 0.0;
    if c < params.dims.w && is_unknown(c) {
        v = x[c];
    }
    write_partial(lid, wid, bitcast<u32>(tree_sum(lid, v)));
}

// Singular MGPCG only, while iterating: level-1 partials of Σ z over the unknowns (x = z = scratch.product). The
// V-cycle of a singular system is only semi-definite and amplifies the constant part that rounding leaves in r;
// without removing z's mean (as the CPU twin does every iteration) CG diverges once converged.
@compute @workgroup_size(WG)
fn z_sum(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    if !flag_set(lid, SCALAR_SINGULAR) || flag_set(lid, SCALAR_DONE) {
        return;
    }
    let c = thread_index(gid);
    var v = 0.0;
    if c < params.dims.w && is_unknown(c) {
        v = x[c];
    }
    write_partial(lid, wid, bitcast<u32>(tree_sum(lid, v)));
}

// Single workgroup, singular MGPCG only, while iterating: the mean of z, which pressure_pcg's rho removes.
@compute @workgroup_size(WG)
fn z_mean(@builtin(local_invocation_index) lid: u32) {
    if !flag_set(lid, SCALAR_SINGULAR) || flag_set(lid, SCALAR_DONE) {
        return;
    }
    let top = top_span(params.dims.w);
    var v = 0.0;
    if lid < top.y {
        v = bitcast<f32>(partials[top.x + lid]);
    }
    let total = tree_sum(lid, v);
    if lid == 0u {
        let mean = total / f32(atomicLoad(&scalars[SCALAR_UNKNOWNS]));
        atomicStore(&scalars[SCALAR_Z_MEAN], bitcast<u32>(mean));
    }
}

// Single workgroup, singular PCG only: the mean of x over the unknowns, which finalize removes.
@compute @workgroup_size(WG)
fn x_mean(@builtin(local_invocation_index) lid: u32) {
    if !flag_set(lid, SCALAR_SINGULAR) {
        return;
    }
    let top = top_span(params.dims.w);
    var v = 0.0;
    if lid < top.y {
        v = bitcast<f32>(partials[top.x + lid]);
    }
    let total = tree_sum(lid, v);
    if lid == 0u {
        let mean = total / f32(atomicLoad(&scalars[SCALAR_UNKNOWNS]));
        atomicStore(&scalars[SCALAR_X_MEAN], bitcast<u32>(mean));
    }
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
