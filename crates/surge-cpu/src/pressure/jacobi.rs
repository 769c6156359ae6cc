//! Plain Jacobi iteration (ω = 1): every unknown at once from its neighbours' previous values,
//! `p_c ← p_c + r_c / diag_c` with `r = b − A·p`. The simplest iterative solver and the slowest
//! (its spectral radius is `cos(π/n)` on an n³ Dirichlet box, far closer to 1 with Neumann walls);
//! it is here as the twin of the GPU's Jacobi pass, not for speed.
//!
//! Each sweep reads one vector and writes the other, so the cells are independent and the result
//! does not depend on the order (or the thread) in which they are computed. The same pass yields
//! the residual of the vector it reads, so checking the stopping rule costs nothing extra: the
//! sweep whose residual passes is discarded and its input returned.

use rayon::prelude::*;

use super::{
    Layout, PoissonSystem, SolveParams, SolveReport, SolverWorkspace, begin, nan_max, par_zero,
    row_stencil,
};

/// One Jacobi sweep `dst = src + D⁻¹(b − A·src)` on the unknown spans; returns `‖b − A·src‖∞`.
fn sweep(system: &PoissonSystem, layout: &Layout, b: &[f64], src: &[f64], dst: &mut [f64]) -> f64 {
    let st = layout.strides;
    dst.par_chunks_mut(st.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .map(|(ci, out)| {
            let mut m = 0.0f64;
            let base = ci * st.rows_per_chunk * st.nx;
            for row in st.chunk_rows(ci) {
                let (a, e) = layout.spans[row];
                if a == e {
                    continue;
                }
                let cell = row * st.nx + a;
                let out = &mut out[cell - base..cell - base + (e - a)];
                let b = &b[cell..cell + (e - a)];
                row_stencil(system, &st, src, row, a, e, |t, d, vc, ns| {
                    out[t] = if d != 0.0 {
                        let r = b[t] - (d * vc - ns);
                        m = nan_max(m, r.abs());
                        vc + r / d
                    } else {
                        0.0
                    };
                });
            }
            m
        })
        .reduce(|| 0.0, nan_max)
}

/// Jacobi solve; see [`super::solve`].
pub(super) fn solve(
    system: &PoissonSystem,
    rhs: &[f64],
    pressure: &mut [f64],
    params: &SolveParams,
    work: &mut SolverWorkspace,
) -> SolveReport {
    let bnorm = begin(system, rhs, pressure, work, 1);
    if bnorm == 0.0 {
        return SolveReport {
            iterations: 0,
            residual: 0.0,
            converged: true,
        };
    }
    let layout = &work.layout;
    let other = &mut work.vectors[0];
    // Entries outside the unknown spans are read (times a zero coupling) but never written.
    par_zero(other);
    let tol = params.tolerance * bnorm;
    let mut iterations = 0;
    // Which buffer holds the current iterate: `pressure` (false) or `other` (true).
    let mut in_other = false;
    let rnorm = loop {
        let rnorm = if in_other {
            sweep(system, layout, rhs, other, pressure)
        } else {
            sweep(system, layout, rhs, pressure, other)
        };
        if rnorm <= tol || !rnorm.is_finite() || iterations >= params.max_iterations {
            break rnorm;
        }
        iterations += 1;
        in_other = !in_other;
    };
    if in_other {
        super::copy_spans(layout, other, pressure);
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

    /// A 1-D chain 0..n with Dirichlet ends: Jacobi converges and stops on the stated rule.
    #[test]
    fn jacobi_converges_on_a_chain() {
        let n = 10;
        let sys = PoissonSystem {
            dims: [n, 1, 1],
            diag: vec![2.0; n],
            plus_x: (0..n).map(|i| if i + 1 < n { 1.0 } else { 0.0 }).collect(),
            plus_y: vec![0.0; n],
            plus_z: vec![0.0; n],
        };
        let b = vec![1.0; n];
        let mut p = vec![0.0; n];
        let params = SolveParams {
            method: PressureSolver::Jacobi,
            tolerance: 1e-9,
            max_iterations: 10_000,
            sor_omega: None,
        };
        let rep = solve(&sys, &b, &mut p, &params, &mut SolverWorkspace::default());
        assert!(rep.converged, "{rep:?}");
        assert!(rep.iterations > 0);
        let mut ap = vec![0.0; n];
        sys.apply(&p, &mut ap);
        let r = ap
            .iter()
            .zip(&b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(r <= 1e-9);
        assert!((r - rep.residual).abs() <= 1e-15, "{r} vs {}", rep.residual);
        // Exact discrete solution with p = 0 at the air cells −1 and n: p_i = (i+1)(n−i)/2.
        for (i, &v) in p.iter().enumerate() {
            let want = ((i + 1) * (n - i)) as f64 / 2.0;
            assert!((v - want).abs() <= 1e-6 * want, "p[{i}] = {v}, want {want}");
        }
    }
}
