//! Conjugate gradient preconditioned by modified incomplete Cholesky, MIC(0) (Bridson 2015, §5.4).
//!
//! The algorithm is Bridson's PCG with his MIC(0) preconditioner (tuning constant τ = 0.97, safety
//! constant σ = 0.25) and its application by two triangular solves, all in `f64`. The matrix-vector
//! product, the vector updates and the dot products run in parallel over chunks of rows; the
//! triangular solves are sequential by nature (each cell needs its −x, −y, −z neighbours' results),
//! and so is building the preconditioner.
//!
//! Stopping: the recursive residual `r` drifts from `b − A·p` in floating point, so when it passes
//! `‖r‖∞ ≤ tol·‖b‖∞` the true residual is computed; only if that passes too does the solve stop,
//! else CG restarts from the true residual.
//!
//! A closed region that is entirely fluid has no Dirichlet row and is singular (the constant is in
//! the null space, and b must have zero mean for a solution to exist). When no row of the whole
//! system has a Dirichlet contribution, the mean is projected out of `b` (the compatible part is
//! what is solved, and the residual is reported against it), of every preconditioned residual (so
//! the search directions stay in the range of A) and of the final iterate. A mixed system, with
//! some closed regions and some open ones, is not detected: its closed regions converge only if
//! their part of `b` is compatible (as a divergence of velocities that are zero on solid walls is).

use rayon::prelude::*;

use super::{
    Layout, PoissonSystem, SolveParams, SolveReport, SolverWorkspace, begin, copy_spans, dot_slice,
    dot_spans, max_abs_slice, nan_max, par_zero, residual, row_stencil, sum_spans,
};

/// MIC(0) tuning constant τ (Bridson 2015, §5.4: 0.97 works well in practice).
const TAU: f64 = 0.97;
/// MIC(0) safety constant σ: a pivot below `σ·diag` is replaced by `diag` (Bridson 2015, §5.4).
const SIGMA: f64 = 0.25;

// The MIC(0) factor in the form the triangular solves use.
//
// Bridson (2015, §5.4) stores `precon_c = 1/√e_c` and applies `M⁻¹ = (Lᵀ)⁻¹L⁻¹` with
// `L = F·D⁻¹ + D`, `D = diag(√e)`, F the strictly lower part of A (entries −coupling). Only squares
// of `precon` ever enter, so this keeps `ip_c = 1/e_c` instead and substitutes `ŷ = D⁻¹y` (y his
// intermediate vector):
//
//     forward:  ŷ_c = ip_c·(r_c + Σ_{n<c} A_nc·ŷ_n)
//     backward: z_c = ŷ_c + ip_c·Σ_{n>c} A_cn·z_n
//
// (A_nc the couplings, ≥ 0). That is the same operator, `M = L·Lᵀ = (E + F)·E⁻¹·(E + Fᵀ)` with
// `E = D² = diag(e)`, without a square root or a `precon` multiply on the serial chain along x,
// which is left with one multiply and one add per cell (the coefficient `ip_c·A` is formed off the
// chain).
//
// `ip` stays `f64` so that M is exactly the MIC(0) factor (on a 1-D chain it is exact Cholesky and
// PCG takes one iteration); the couplings are read from the system's `f32` arrays.

/// Builds the MIC(0) factor (Bridson 2015, §5.4), sequentially in lexicographic order over the
/// unknown spans:
///
/// ```text
/// e_c = A_cc − Σ_{n ∈ {c−x̂, c−ŷ, c−ẑ}} A_nc·ip_n·(A_nc + τ·(the other two +couplings of n))
/// ```
///
/// (Bridson's `(A_nc·precon_n)² + τ·A_nc·(…)·precon_n²`), with `e_c` replaced by `A_cc` when it
/// falls below `σ·A_cc`; `ip_c = 1/e_c`. Entries of `ip` outside the spans must be finite (they are
/// read as neighbours, times a zero coupling).
fn build_mic0(system: &PoissonSystem, layout: &Layout, ip: &mut [f64]) {
    let st = layout.strides;
    let (nx, ny, nxy) = (st.nx, st.ny, st.nxy);
    let (dg, ax, ay, az) = (&system.diag, &system.plus_x, &system.plus_y, &system.plus_z);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    for row in 0..st.rows {
        let (a, e) = layout.spans[row];
        if a == e {
            continue;
        }
        let (j, k) = (row % ny, row / ny);
        // The cell before the span is not an unknown (or lies outside the grid): ip = 0 there.
        let mut prev_ip = 0.0;
        for i in a..e {
            let c = row * nx + i;
            let d = f(dg, c);
            if d == 0.0 {
                ip[c] = 0.0;
                prev_ip = 0.0;
                continue;
            }
            let mut off = 0.0;
            if j > 0 {
                let n = c - nx;
                let w = f(ay, n);
                off += w * ip[n] * (w + TAU * (f(ax, n) + f(az, n)));
            }
            if k > 0 {
                let n = c - nxy;
                let w = f(az, n);
                off += w * ip[n] * (w + TAU * (f(ax, n) + f(ay, n)));
            }
            if i > 0 {
                let n = c - 1;
                let w = f(ax, n);
                off += w * prev_ip * (w + TAU * (f(ay, n) + f(az, n)));
            }
            let mut piv = d - off;
            if piv.is_nan() || piv < SIGMA * d {
                piv = d;
            }
            prev_ip = 1.0 / piv;
            ip[c] = prev_ip;
        }
    }
}

/// `z = M⁻¹·r` with M the MIC(0) preconditioner (Bridson 2015, §5.4, in the form described above):
/// forward sweep into `z` (ŷ), then backward sweep in place. Returns `z·r`, summed in the fixed
/// (reverse lexicographic) order of the backward sweep. Entries of `z` outside the spans must be 0.
///
/// The rows away from the first (forward) or last (backward) z-slab run over equal-length
/// sub-slices split off the vector being written, so the compiler drops the bounds checks; as in
/// [`row_stencil`], the flat neighbours need no grid check there because couplings across a domain
/// face are 0.
fn apply_mic0(
    system: &PoissonSystem,
    layout: &Layout,
    ip: &[f64],
    r: &[f64],
    z: &mut [f64],
) -> f64 {
    let st = layout.strides;
    let (nx, ny, nz, nxy) = (st.nx, st.ny, st.nz, st.nxy);
    let (ax, ay, az) = (&system.plus_x, &system.plus_y, &system.plus_z);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    for row in 0..st.rows {
        let (a, e) = layout.spans[row];
        if a == e {
            continue;
        }
        let (j, k) = (row % ny, row / ny);
        let (s0, len) = (row * nx + a, e - a);
        let (done, cur) = z.split_at_mut(s0);
        let cur = &mut cur[..len];
        let (rr, ipr) = (&r[s0..s0 + len], &ip[s0..s0 + len]);
        // ŷ of the cell before the span: 0 (not an unknown, or outside the grid).
        let mut prev = 0.0;
        if k > 0 {
            let wx = &ax[s0 - 1..s0 - 1 + len];
            let (wy, yy) = (&ay[s0 - nx..s0 - nx + len], &done[s0 - nx..s0 - nx + len]);
            let (wz, yz) = (
                &az[s0 - nxy..s0 - nxy + len],
                &done[s0 - nxy..s0 - nxy + len],
            );
            for t in 0..len {
                let p = ipr[t];
                let off = rr[t] + f64::from(wy[t]) * yy[t] + f64::from(wz[t]) * yz[t];
                prev = p * off + (p * f64::from(wx[t])) * prev;
                cur[t] = prev;
            }
        } else {
            for t in 0..len {
                let c = s0 + t;
                let p = ipr[t];
                let mut off = rr[t];
                if j > 0 {
                    off += f(ay, c - nx) * done[c - nx];
                }
                let wx = if a + t > 0 { f(ax, c - 1) } else { 0.0 };
                prev = p * off + (p * wx) * prev;
                cur[t] = prev;
            }
        }
    }
    let mut rho = 0.0;
    for row in (0..st.rows).rev() {
        let (a, e) = layout.spans[row];
        if a == e {
            continue;
        }
        let (j, k) = (row % ny, row / ny);
        let (s0, len) = (row * nx + a, e - a);
        let (head, done) = z.split_at_mut(s0 + len);
        let cur = &mut head[s0..];
        let (rr, ipr, wx) = (&r[s0..s0 + len], &ip[s0..s0 + len], &ax[s0..s0 + len]);
        // z of the cell after the span: 0 (not an unknown, or outside the grid; then plus_x is 0).
        let mut next = 0.0;
        // `done` starts at cell s0 + len: the +ŷ neighbour of cell s0 + t sits at nx − len + t.
        if k + 1 < nz {
            let (wy, zy) = (&ay[s0..s0 + len], &done[nx - len..nx]);
            let (wz, zz) = (&az[s0..s0 + len], &done[nxy - len..nxy]);
            for t in (0..len).rev() {
                let p = ipr[t];
                let off = f64::from(wy[t]) * zy[t] + f64::from(wz[t]) * zz[t];
                next = (cur[t] + p * off) + (p * f64::from(wx[t])) * next;
                cur[t] = next;
                rho += next * rr[t];
            }
        } else {
            for t in (0..len).rev() {
                let c = s0 + t;
                let p = ipr[t];
                let mut off = 0.0;
                if j + 1 < ny {
                    off += f(ay, c) * done[nx - len + t];
                }
                next = (cur[t] + p * off) + (p * f64::from(wx[t])) * next;
                cur[t] = next;
                rho += next * rr[t];
            }
        }
    }
    rho
}

/// `q = A·s` on the unknown spans and returns `s·q` (chunked, see the module docs of `pressure`).
fn matvec_dot(
    system: &PoissonSystem,
    layout: &Layout,
    s: &[f64],
    q: &mut [f64],
    sums: &mut Vec<f64>,
) -> f64 {
    let st = layout.strides;
    q.par_chunks_mut(st.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .map(|(ci, out)| {
            let base = ci * st.rows_per_chunk * st.nx;
            let mut acc = 0.0;
            for row in st.chunk_rows(ci) {
                let (a, e) = layout.spans[row];
                if a == e {
                    continue;
                }
                let cell = row * st.nx + a;
                let out = &mut out[cell - base..cell - base + (e - a)];
                row_stencil(system, &st, s, row, a, e, |t, d, vc, ns| {
                    out[t] = if d != 0.0 { d * vc - ns } else { 0.0 };
                });
                acc += dot_slice(&s[cell..cell + (e - a)], out);
            }
            acc
        })
        .collect_into_vec(sums);
    sums.iter().sum()
}

/// `x += α·s`, `r −= α·q` on the unknown spans; returns the new `‖r‖∞`.
fn update_xr(
    layout: &Layout,
    alpha: f64,
    s: &[f64],
    q: &[f64],
    x: &mut [f64],
    r: &mut [f64],
) -> f64 {
    let len = layout.strides.chunk_len();
    x.par_chunks_mut(len)
        .zip(r.par_chunks_mut(len))
        .enumerate()
        .with_min_len(layout.min_chunks)
        .map(|(ci, (xc, rc))| {
            let mut m = 0.0f64;
            layout.for_spans(ci, |o, cell, n| {
                let (xs, rs) = (&mut xc[o..o + n], &mut rc[o..o + n]);
                let (ss, qs) = (&s[cell..cell + n], &q[cell..cell + n]);
                for t in 0..n {
                    xs[t] += alpha * ss[t];
                    rs[t] -= alpha * qs[t];
                }
                m = nan_max(m, max_abs_slice(rs));
            });
            m
        })
        .reduce(|| 0.0, nan_max)
}

/// `s = z + β·s` on the unknown spans.
fn update_s(layout: &Layout, beta: f64, z: &[f64], s: &mut [f64]) {
    s.par_chunks_mut(layout.strides.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .for_each(|(ci, sc)| {
            layout.for_spans(ci, |o, cell, n| {
                for (s, &z) in sc[o..o + n].iter_mut().zip(&z[cell..cell + n]) {
                    *s = z + beta * *s;
                }
            });
        });
}

/// Whether some unknown row has a Dirichlet contribution: a diagonal larger than the sum of its
/// couplings (beyond `f32` rounding).
fn has_dirichlet_row(system: &PoissonSystem, layout: &Layout) -> bool {
    let st = layout.strides;
    (0..st.chunks)
        .into_par_iter()
        .with_min_len(layout.min_chunks)
        .any(|ci| {
            st.chunk_rows(ci).any(|row| {
                let (a, e) = layout.spans[row];
                let (j, k) = (row % st.ny, row / st.ny);
                (a..e).any(|i| {
                    let c = row * st.nx + i;
                    let d = f64::from(system.diag[c]);
                    if d == 0.0 {
                        return false;
                    }
                    let f = |v: &[f32], c: usize| f64::from(v[c]);
                    let mut sum = 0.0;
                    if i + 1 < st.nx {
                        sum += f(&system.plus_x, c);
                    }
                    if i > 0 {
                        sum += f(&system.plus_x, c - 1);
                    }
                    if j + 1 < st.ny {
                        sum += f(&system.plus_y, c);
                    }
                    if j > 0 {
                        sum += f(&system.plus_y, c - st.nx);
                    }
                    if k + 1 < st.nz {
                        sum += f(&system.plus_z, c);
                    }
                    if k > 0 {
                        sum += f(&system.plus_z, c - st.nxy);
                    }
                    d - sum > 1e-5 * d
                })
            })
        })
}

/// Subtracts the mean over the unknowns from the unknown entries of `v` (entries that are not
/// unknowns stay 0).
fn remove_mean(system: &PoissonSystem, layout: &Layout, v: &mut [f64], sums: &mut Vec<f64>) {
    if layout.unknowns == 0 {
        return;
    }
    let mean = sum_spans(layout, v, sums) / layout.unknowns as f64;
    v.par_chunks_mut(layout.strides.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .for_each(|(ci, vc)| {
            layout.for_spans(ci, |o, cell, n| {
                for (x, &d) in vc[o..o + n].iter_mut().zip(&system.diag[cell..cell + n]) {
                    if d != 0.0 {
                        *x -= mean;
                    }
                }
            });
        });
}

/// A preconditioner of [`cg`]: an SPD operator `M⁻¹` applied to residuals.
pub(super) trait Preconditioner {
    /// Builds what [`Self::apply`] needs for `system` (called once per solve, after the workspace
    /// layout is refreshed).
    fn prepare(&mut self, system: &PoissonSystem, layout: &Layout);

    /// `z = M⁻¹·r` on the unknown spans (entries outside them stay 0); returns `z·r` when it comes
    /// for free, else `None` and the caller sums it.
    fn apply(
        &mut self,
        system: &PoissonSystem,
        layout: &Layout,
        r: &[f64],
        z: &mut [f64],
    ) -> Option<f64>;
}

/// MIC(0) as a [`Preconditioner`]: the factor `ip` (see [`build_mic0`]).
struct Mic0<'a> {
    ip: &'a mut Vec<f64>,
}

impl Preconditioner for Mic0<'_> {
    fn prepare(&mut self, system: &PoissonSystem, layout: &Layout) {
        // Read at neighbours outside the spans (times zero couplings): zero, not stale.
        self.ip.resize(system.len(), 0.0);
        self.ip
            .par_chunks_mut(super::CHUNK_CELLS)
            .with_min_len(super::FILL_MIN_CHUNKS * super::min_items(super::CHUNK_CELLS))
            .for_each(|c| c.fill(0.0));
        build_mic0(system, layout, self.ip);
    }

    fn apply(
        &mut self,
        system: &PoissonSystem,
        layout: &Layout,
        r: &[f64],
        z: &mut [f64],
    ) -> Option<f64> {
        Some(apply_mic0(system, layout, self.ip, r, z))
    }
}

/// MIC(0)-PCG solve; see [`super::solve`] and the module docs.
pub(super) fn solve(
    system: &PoissonSystem,
    rhs: &[f64],
    x: &mut [f64],
    params: &SolveParams,
    work: &mut SolverWorkspace,
) -> SolveReport {
    solve_checked(system, rhs, x, params, work, false)
}

/// [`solve`] for a system the caller knows to be positive definite (`definite`): the singular-system
/// test and its mean projection are skipped. That test compares each diagonal with the sum of its
/// couplings, which cannot tell `I + αL` with a large α from a singular Laplacian.
pub(super) fn solve_checked(
    system: &PoissonSystem,
    rhs: &[f64],
    x: &mut [f64],
    params: &SolveParams,
    work: &mut SolverWorkspace,
    definite: bool,
) -> SolveReport {
    if begin(system, rhs, x, work, CG_VECTORS) == 0.0 {
        return SolveReport {
            iterations: 0,
            residual: 0.0,
            converged: true,
        };
    }
    let SolverWorkspace {
        vectors,
        layout,
        sums,
        precon,
        ..
    } = work;
    cg(
        system,
        rhs,
        x,
        params,
        &mut vectors[..CG_VECTORS],
        layout,
        sums,
        &mut Mic0 { ip: precon },
        definite,
    )
}

/// Work vectors [`cg`] takes from the workspace.
pub(super) const CG_VECTORS: usize = 5;

/// Preconditioned CG from the warm start in `x` (Bridson 2015, §5.4's loop with `precon` in place
/// of MIC(0)), with the stopping, restart and singular-system rules of the module docs (the
/// singular test skipped when the caller says the system is `definite`). The caller
/// has run [`begin`] (with [`CG_VECTORS`] vectors, which `vectors` holds) and found `‖b‖∞ > 0`.
#[allow(
    clippy::too_many_arguments,
    reason = "the split borrows of one workspace"
)]
pub(super) fn cg(
    system: &PoissonSystem,
    rhs: &[f64],
    x: &mut [f64],
    params: &SolveParams,
    vectors: &mut [Vec<f64>],
    layout: &Layout,
    sums: &mut Vec<f64>,
    precon: &mut impl Preconditioner,
    definite: bool,
) -> SolveReport {
    let zero = SolveReport {
        iterations: 0,
        residual: 0.0,
        converged: true,
    };
    let [r, z, s, q, bp] = vectors else {
        unreachable!("the caller passes CG_VECTORS vectors")
    };
    // z and s are read at neighbours outside the spans (times zero couplings).
    par_zero(z);
    par_zero(s);

    let singular = !definite && !has_dirichlet_row(system, layout);
    let b: &[f64] = if singular {
        // Solve the compatible part of b: b − mean(b) on the unknowns.
        par_zero(bp);
        copy_spans(layout, rhs, bp);
        // Non-unknown entries inside a span were copied from rhs; clear them.
        super::zero_non_unknowns(system, bp);
        remove_mean(system, layout, bp, sums);
        remove_mean(system, layout, x, sums);
        bp
    } else {
        rhs
    };
    let bnorm = super::max_abs_unknowns(system, layout, b);
    if bnorm == 0.0 {
        // b is constant on a singular system: p = 0 (up to the null space) solves it exactly.
        par_zero(x);
        return zero;
    }
    let tol = params.tolerance * bnorm;

    precon.prepare(system, layout);

    let mut rnorm = residual(system, layout, b, x, r);
    let mut iterations = 0;
    let mut converged = rnorm <= tol;
    // z = M⁻¹r (mean-free on a singular system); returns z·r.
    let mut precondition = |r: &[f64], z: &mut [f64], sums: &mut Vec<f64>| -> f64 {
        let rho = precon.apply(system, layout, r, z);
        if singular {
            remove_mean(system, layout, z, sums);
            dot_spans(layout, z, r, sums)
        } else {
            rho.unwrap_or_else(|| dot_spans(layout, z, r, sums))
        }
    };
    // (Re)starts CG from the residual in r: z = M⁻¹r, s = z.
    let mut rho = 0.0;
    if !converged {
        rho = precondition(r, z, sums);
        copy_spans(layout, z, s);
    }
    while !converged && iterations < params.max_iterations && rnorm.is_finite() {
        let sq = matvec_dot(system, layout, s, q, sums);
        if !(sq > 0.0 && sq.is_finite() && rho.is_finite()) {
            // Breakdown: A not positive definite on s (a malformed system) or a NaN.
            break;
        }
        let alpha = rho / sq;
        rnorm = update_xr(layout, alpha, s, q, x, r);
        iterations += 1;
        if rnorm <= tol {
            // The recursive residual says converged: check the true one, and restart from it if
            // not.
            rnorm = residual(system, layout, b, x, r);
            if rnorm <= tol {
                converged = true;
                break;
            }
            rho = precondition(r, z, sums);
            copy_spans(layout, z, s);
            continue;
        }
        let rho_new = precondition(r, z, sums);
        let beta = rho_new / rho;
        rho = rho_new;
        update_s(layout, beta, z, s);
    }
    if singular {
        remove_mean(system, layout, x, sums);
    }
    if !converged {
        // Report the true residual of what is returned.
        rnorm = residual(system, layout, b, x, r);
    } else if singular {
        // Removing the mean changes A·x only by rounding; report the residual of the returned x.
        rnorm = residual(system, layout, b, x, r);
    }
    let residual = rnorm / bnorm;
    SolveReport {
        iterations,
        residual,
        converged: residual <= params.tolerance,
    }
}

#[cfg(test)]
mod tests {
    use super::super::{PoissonSystem, SolveParams, SolverWorkspace, solve};
    use surge_core::PressureSolver;

    /// On a 1-D chain the incomplete factor has no dropped fill, so MIC(0) is the exact Cholesky
    /// factor and PCG converges in one iteration.
    #[test]
    fn mic0_is_exact_on_a_chain() {
        let n = 37;
        let sys = PoissonSystem {
            dims: [n, 1, 1],
            diag: (0..n).map(|i| if i == 0 { 3.0 } else { 2.0 }).collect(),
            plus_x: (0..n).map(|i| if i + 1 < n { 1.0 } else { 0.0 }).collect(),
            plus_y: vec![0.0; n],
            plus_z: vec![0.0; n],
        };
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut p = vec![0.0; n];
        let params = SolveParams {
            method: PressureSolver::Pcg,
            tolerance: 1e-12,
            max_iterations: 50,
            sor_omega: None,
        };
        let rep = solve(&sys, &b, &mut p, &params, &mut SolverWorkspace::default());
        assert!(rep.converged, "{rep:?}");
        assert_eq!(rep.iterations, 1, "{rep:?}");
    }
}
