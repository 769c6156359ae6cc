//! Red-black Gauss–Seidel with successive over-relaxation (SOR).
//!
//! Cells with `i + j + k` even are red, the others black; the 7-point stencil couples red only to
//! black, so all red cells can be updated at once from the black values, then all black cells from
//! the new red values — the same result as a sequential Gauss–Seidel sweep in red-then-black order,
//! hence independent of threads. Each cell moves by `ω·r_c/diag_c`; `ω` defaults to
//! `2/(1 + sin(π/n))`, n the largest dimension, the optimum for a Dirichlet box of n cells, where
//! Jacobi's spectral radius is `cos(π/n)` (Young's optimal factor `2/(1 + √(1 − ρ_J²))` for
//! consistently ordered matrices, which red-black ordering makes the 7-point Laplacian). With
//! Neumann walls the optimum is larger; callers can pass `sor_omega`.
//!
//! No unsafe code shares one vector between threads, so a half-sweep reads one buffer and writes
//! the other: the red half writes red cells updated and black cells copied, the black half the
//! reverse. The red half visits every cell anyway, so it also yields the residual of the iterate it
//! reads, which makes the stopping test free.

use rayon::prelude::*;

use super::{
    Layout, PoissonSystem, SolveParams, SolveReport, SolverWorkspace, begin, nan_max, par_zero,
    row_stencil,
};

/// Half a sweep: cells of colour `colour` (0 red, 1 black) of `src` move by `ω·r/diag`, the others
/// are copied, into `dst`. The red half, which reads a complete iterate, returns `‖b − A·src‖∞`;
/// the black half returns 0.
fn half_sweep(
    system: &PoissonSystem,
    layout: &Layout,
    b: &[f64],
    src: &[f64],
    dst: &mut [f64],
    colour: usize,
    omega: f64,
) -> f64 {
    let want_residual = colour == 0;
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
                let (j, k) = (row % st.ny, row / st.ny);
                // Cell a + t has the colour (a + t + j + k) mod 2; `shift` makes "t even" mean
                // `colour`.
                let shift = (a + j + k + colour) & 1;
                let cell = row * st.nx + a;
                let out = &mut out[cell - base..cell - base + (e - a)];
                let b = &b[cell..cell + (e - a)];
                row_stencil(system, &st, src, row, a, e, |t, d, vc, ns| {
                    out[t] = if d != 0.0 {
                        let r = b[t] - (d * vc - ns);
                        if want_residual {
                            m = nan_max(m, r.abs());
                        }
                        if (t + shift) & 1 == 0 {
                            vc + omega * r / d
                        } else {
                            vc
                        }
                    } else {
                        0.0
                    };
                });
            }
            m
        })
        .reduce(|| 0.0, nan_max)
}

/// The default SOR factor `2/(1 + sin(π/n))` for the largest dimension n of `dims`.
pub(crate) fn default_omega(dims: [usize; 3]) -> f64 {
    let n = dims.iter().copied().max().unwrap_or(1).max(2) as f64;
    2.0 / (1.0 + (std::f64::consts::PI / n).sin())
}

/// Red-black SOR solve; see [`super::solve`].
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
    let omega = params
        .sor_omega
        .unwrap_or_else(|| default_omega(system.dims));
    let layout = &work.layout;
    let other = &mut work.vectors[0];
    // Entries outside the unknown spans are read (times a zero coupling) but never written.
    par_zero(other);
    let tol = params.tolerance * bnorm;
    let mut iterations = 0;
    let rnorm = loop {
        // Red half: pressure → other, with the residual of the full iterate in `pressure`.
        let rnorm = half_sweep(system, layout, rhs, pressure, other, 0, omega);
        if rnorm <= tol || !rnorm.is_finite() || iterations >= params.max_iterations {
            break rnorm;
        }
        // Black half: other → pressure.
        half_sweep(system, layout, rhs, other, pressure, 1, omega);
        iterations += 1;
    };
    let residual = rnorm / bnorm;
    SolveReport {
        iterations,
        residual,
        converged: residual <= params.tolerance,
    }
}

#[cfg(test)]
mod tests {
    use super::default_omega;

    #[test]
    fn default_omega_is_youngs_optimum_for_the_largest_dimension() {
        let w = default_omega([64, 8, 8]);
        assert!((w - 2.0 / (1.0 + (std::f64::consts::PI / 64.0).sin())).abs() < 1e-15);
        assert!(w > 1.0 && w < 2.0);
        assert!(default_omega([1, 1, 1]) < 2.0);
    }
}
