// Pass 9, pressure solve by conjugate gradient with the Jacobi (diagonal) preconditioner: vector kernels and the α, β steps.
//
// Twin: surge_cpu::pressure::pcg, which preconditions with MIC(0) instead: its triangular solves are sequential
// by nature, so MIC(0) stays on the CPU and the GPU uses M = diag(A), z = D⁻¹r (Bridson 2015, §5.4 for PCG).
// Vectors: x = field.pressure + scratch.precond (the iterate as an unevaluated f32 sum hi + lo, see
// pressure_control.wgsl; the solution returned is hi), r = scratch.residual, s = scratch.search,
// q = scratch.product (A·s); z = D⁻¹r is never stored and D is counted from the cell types where needed.
// Dot products: workgroup tree partials → reduce.wgsl levels → the last level inside the single-workgroup α/β
// kernels (shared/krylov.wgsl), which compute the step on the GPU with shared/cg.wgsl's steps; every kernel leaves
// at once when scalars[SCALAR_DONE] is set, and alpha counts the iterations actually done. pressure_control.wgsl
// recomputes the true residual r = b − A·x every K iterations (residual replacement) and checks the residual of
// the f32 solution.

const SCALAR_DONE: u32 = 4u;   // u32: 1 once the iteration stopped
const SCALAR_RHO: u32 = 7u;    // f32: ρ = z·r of the current residual
const SCALAR_ALPHA: u32 = 8u;  // f32: α = ρ / (s·A·s)
const SCALAR_BETA: u32 = 9u;   // f32: β = ρ_new / ρ (0 on a restart)
// The words cg.wgsl's steps use (SCALAR_ITERATIONS is the prelude's report word).
const CG_ITERATIONS: u32 = SCALAR_ITERATIONS;
const CG_DONE: u32 = SCALAR_DONE;
const CG_RHO: u32 = SCALAR_RHO;
const CG_ALPHA: u32 = SCALAR_ALPHA;
const CG_BETA: u32 = SCALAR_BETA;
// With METHOD_MGPCG, z = M⁻¹r is the V-cycle's (pressure_mg.wgsl), stored in q between update and matvec (q is
// dead there): rho reads z·r from it, direction s = z + β·s, and update's ρ partials go unused.
const METHOD_MGPCG: u32 = 3u;
const SCALAR_SINGULAR: u32 = 12u; // u32: 1 for a singular solve (no Dirichlet row)
const SCALAR_Z_MEAN: u32 = 16u;   // f32: mean of z, removed by rho in a singular MGPCG solve

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_type: array<u32>;
@group(0) @binding(2) var<storage, read_write> x: array<f32>;
@group(0) @binding(3) var<storage, read_write> x_lo: array<f32>;
@group(0) @binding(4) var<storage, read_write> r: array<f32>;
@group(0) @binding(5) var<storage, read_write> s: array<f32>;
@group(0) @binding(6) var<storage, read_write> q: array<f32>;
@group(0) @binding(7) var<storage, read_write> partials: array<u32>;
@group(0) @binding(8) var<storage, read_write> scalars: array<u32>;
@group(0) @binding(9) var<uniform> solver: Solver;
@group(0) @binding(10) var<storage, read> face_open: array<f32>; // face weights (see side_open)

// One neighbour's term of (A·s)_c in difference form (see pressure_control.wgsl) and its share of the diagonal.
fn term(n: u32, vc: f32, w: f32) -> vec2<f32> {
    let t = cell_type[n];
    if t == CELL_FLUID {
        return vec2<f32>(w * (vc - s[n]), w);
    }
    if t == CELL_AIR {
        return vec2<f32>(w * vc, w);
    }
    return vec2<f32>(0.0, 0.0);
}

// ((A·s)_c, diag_c), neighbours in the order +x, −x, +y, −y, +z, −z.
fn stencil(c: u32, vc: f32) -> vec2<f32> {
    let d = params.dims;
    let p = cell_coords(d, c);
    var a = vec2<f32>(0.0, 0.0);
    if p.x + 1u < d.x { a += term(c + 1u, vc, side_open(p, 0u)); }
    if p.x > 0u { a += term(c - 1u, vc, side_open(p, 1u)); }
    if p.y + 1u < d.y { a += term(c + d.x, vc, side_open(p, 2u)); }
    if p.y > 0u { a += term(c - d.x, vc, side_open(p, 3u)); }
    if p.z + 1u < d.z { a += term(c + d.x * d.y, vc, side_open(p, 4u)); }
    if p.z > 0u { a += term(c - d.x * d.y, vc, side_open(p, 5u)); }
    return a;
}

// Level-1 partial of workgroup `wid` of a reduction over the cells.
fn write_partial(lid: u32, wid: vec3<u32>, v: f32) {
    let g = partial_slot(lid, wid, params.dims.w);
    if g != NO_PARTIAL {
        partials[g] = bitcast<u32>(v);
    }
}

// Sum of the last level (at most WG partials) of a reduction over the cells.
fn top_sum(lid: u32) -> f32 {
    let top = top_span(params.dims.w);
    var v = 0.0;
    if lid < top.y {
        v = bitcast<f32>(partials[top.x + lid]);
    }
    return tree_sum(lid, v);
}

// The preconditioner D⁻¹ at cell c: 1/(non-solid neighbours) on the unknowns, 0 elsewhere (which marks them).
fn inv_diag(c: u32) -> f32 {
    if cell_type[c] != CELL_FLUID {
        return 0.0;
    }
    let d = params.dims;
    let p = cell_coords(d, c);
    var diag = 0.0;
    if p.x + 1u < d.x && cell_type[c + 1u] != CELL_SOLID { diag += side_open(p, 0u); }
    if p.x > 0u && cell_type[c - 1u] != CELL_SOLID { diag += side_open(p, 1u); }
    if p.y + 1u < d.y && cell_type[c + d.x] != CELL_SOLID { diag += side_open(p, 2u); }
    if p.y > 0u && cell_type[c - d.x] != CELL_SOLID { diag += side_open(p, 3u); }
    if p.z + 1u < d.z && cell_type[c + d.x * d.y] != CELL_SOLID { diag += side_open(p, 4u); }
    if p.z > 0u && cell_type[c - d.x * d.y] != CELL_SOLID { diag += side_open(p, 5u); }
    return select(0.0, 1.0 / diag, diag > 0.0);
}

// x_c += d as a double-float (x, x_lo).
fn add_to_x(c: u32, d: f32) {
    let v = df_add(vec2<f32>(x[c], x_lo[c]), d);
    x[c] = v.x;
    x_lo[c] = v.y;
}

// Level-1 partials of ρ = z·r = Σ r²/diag (after the true residual replaced r); MGPCG: Σ z·r with z in q, and
// in a singular solve z first loses its mean (z_mean of pressure_control.wgsl), in place.
@compute @workgroup_size(WG)
fn rho(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    if stopped(lid) {
        return;
    }
    let c = thread_index(gid);
    var v = 0.0;
    if c < params.dims.w {
        let rc = r[c];
        if solver.method == METHOD_MGPCG {
            if inv_diag(c) != 0.0 {
                var z = q[c];
                if scalars[SCALAR_SINGULAR] != 0u {
                    z = z - scalar_f32(SCALAR_Z_MEAN);
                    q[c] = z;
                }
                v = rc * z;
            }
        } else {
            v = rc * rc * inv_diag(c);
        }
    }
    write_partial(lid, wid, tree_sum(lid, v));
}

// Single workgroup: ρ of a fresh residual, β = 0 (first direction s = z).
@compute @workgroup_size(WG)
fn restart(@builtin(local_invocation_index) lid: u32) {
    if stopped(lid) {
        return;
    }
    let total = top_sum(lid);
    if lid == 0u {
        cg_beta(total, true);
    }
}

// Single workgroup: β = ρ_new/ρ, ρ ← ρ_new. A non-finite ρ stops the iteration (the final report then finds the
// NaN in the true residual).
@compute @workgroup_size(WG)
fn beta(@builtin(local_invocation_index) lid: u32) {
    if stopped(lid) {
        return;
    }
    let total = top_sum(lid);
    if lid == 0u {
        if non_finite(total) {
            scalars[SCALAR_DONE] = 1u;
        } else {
            cg_beta(total, false);
        }
    }
}

// s = z + β·s on the unknowns (s = z when β = 0, so a stale s cannot leak in through 0·NaN).
@compute @workgroup_size(WG)
fn direction(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w || scalars[SCALAR_DONE] != 0u {
        return;
    }
    let inv = inv_diag(c);
    if inv == 0.0 {
        return;
    }
    var z = inv * r[c];
    if solver.method == METHOD_MGPCG {
        z = q[c];
    }
    s[c] = cg_direction(z, s[c]);
}

// q = A·s on the unknowns and level-1 partials of s·q.
@compute @workgroup_size(WG)
fn matvec(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    if stopped(lid) {
        return;
    }
    let c = thread_index(gid);
    var v = 0.0;
    if c < params.dims.w && cell_type[c] == CELL_FLUID {
        let sc = s[c];
        let a = stencil(c, sc);
        if a.y > 0.0 {
            q[c] = a.x;
            v = sc * a.x;
        }
    }
    write_partial(lid, wid, tree_sum(lid, v));
}

// Single workgroup: α = ρ/(s·q) and count the iteration; s·q ≤ 0 or not finite is a breakdown (A not positive
// definite on s, or a NaN) and stops the iteration, as the CPU twin does.
@compute @workgroup_size(WG)
fn alpha(@builtin(local_invocation_index) lid: u32) {
    if stopped(lid) {
        return;
    }
    cg_alpha(lid, top_sum(lid));
}

// x += α·s (double-float), r −= α·q on the unknowns, and level-1 partials of the next ρ = Σ r²/diag.
@compute @workgroup_size(WG)
fn update(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    if stopped(lid) {
        return;
    }
    let c = thread_index(gid);
    var v = 0.0;
    if c < params.dims.w {
        let inv = inv_diag(c);
        if inv != 0.0 {
            let a = scalar_f32(SCALAR_ALPHA);
            add_to_x(c, a * s[c]);
            let rc = r[c] - a * q[c];
            r[c] = rc;
            v = rc * rc * inv;
        }
    }
    write_partial(lid, wid, tree_sum(lid, v));
}

// x += α·s only: on a check iteration r is recomputed from x right after, and on the last one the report does.
@compute @workgroup_size(WG)
fn update_x(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w || scalars[SCALAR_DONE] != 0u {
        return;
    }
    if inv_diag(c) != 0.0 {
        add_to_x(c, scalar_f32(SCALAR_ALPHA) * s[c]);
    }
}
