//! The pressure Poisson solvers against docs/NUMERICS.md, "Validation cases", case 1 (closed-form
//! discrete errors of two eigenmodes and their convergence order), on systems built from cell
//! types, on a singular closed box, and for bit-identical results whatever the rayon thread count.
//!
//! The mode cases use h = 1/n on the unit cube and are solved to a relative residual of 1e-10, far
//! below the discretisation error, so the error against the exact u is the discretisation error
//! alone. Since the modes are eigenvectors of the discrete operator, the discrete solution is
//! `(λ/λ_h)·u` (λ the continuous eigenvalue) and its max error is `|λ/λ_h − 1|·max|u|`, the max
//! taken over cell centres. The table of docs/NUMERICS.md, "Validation cases", case 1 (1.2218e-2,
//! 3.1727e-3, 8.0068e-4, 2.0064e-4) is exactly that, max|u| = cos³(πh/2) included (without it n = 8
//! would give 1.2951e-2), and the orders quoted there (1.945, …; tank 1.960, …) come out only with
//! the factor included.

use std::f64::consts::PI;

use surge_core::{CellType, Grid, PressureSolver};
use surge_cpu::pressure::{PoissonSystem, SolveParams, SolveReport, SolverWorkspace, solve};

/// splitmix64: reproducible test data without a dependency.
fn hash(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Uniform in [−1, 1).
fn signed_unit(x: u64) -> f64 {
    (hash(x) >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

fn params(method: PressureSolver, tolerance: f64, max_iterations: u32) -> SolveParams {
    SolveParams {
        method,
        tolerance,
        max_iterations,
        sor_omega: None,
    }
}

fn max_abs(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// `‖b − A·p‖∞` over the unknown rows.
fn true_residual(sys: &PoissonSystem, b: &[f64], p: &[f64]) -> f64 {
    let mut ap = vec![0.0; sys.len()];
    sys.apply(p, &mut ap);
    max_abs(
        (0..sys.len())
            .filter(|&c| sys.diag[c] != 0.0)
            .map(|c| b[c] - ap[c]),
    )
}

/// `‖b‖∞` over the unknown rows.
fn rhs_norm(sys: &PoissonSystem, b: &[f64]) -> f64 {
    max_abs((0..sys.len()).filter(|&c| sys.diag[c] != 0.0).map(|c| b[c]))
}

/// One of the two eigenmode cases of docs/NUMERICS.md, "Validation cases", case 1.
#[derive(Clone, Copy, Debug)]
enum Mode {
    /// p = 0 on all faces; u = sin πx sin πy sin πz, f = 3π²u.
    DirichletBox,
    /// Neumann on the x and y faces and at z = 0, p = 0 at z = 1; u = cos πx cos πy cos(πz/2),
    /// f = (9/4)π²u.
    Tank,
}

impl Mode {
    /// The continuous eigenvalue λ (f = λu).
    fn lambda(self) -> f64 {
        match self {
            Mode::DirichletBox => 3.0 * PI * PI,
            Mode::Tank => 2.25 * PI * PI,
        }
    }

    /// The discrete eigenvalue λ_h of the 7-point operator (divided by h²) on this mode.
    fn lambda_h(self, n: usize) -> f64 {
        let h = 1.0 / n as f64;
        let s = |x: f64| x.sin() * x.sin();
        match self {
            Mode::DirichletBox => 12.0 * s(PI * h / 2.0) / (h * h),
            Mode::Tank => 4.0 / (h * h) * (2.0 * s(PI * h / 2.0) + s(PI * h / 4.0)),
        }
    }

    /// The exact u at the centre of cell (i, j, k).
    fn u(self, n: usize, i: usize, j: usize, k: usize) -> f64 {
        let h = 1.0 / n as f64;
        let [x, y, z] = [i, j, k].map(|a| (a as f64 + 0.5) * h);
        match self {
            Mode::DirichletBox => (PI * x).sin() * (PI * y).sin() * (PI * z).sin(),
            Mode::Tank => (PI * x).cos() * (PI * y).cos() * (PI * z / 2.0).cos(),
        }
    }

    /// The system on n³ cells, built directly (not from cell types): an in-grid neighbour couples
    /// with weight 1 and adds 1 to the diagonal; a missing neighbour behind a Dirichlet face is the
    /// ghost −p_c, which adds 2 to the diagonal; behind a Neumann face it adds nothing.
    fn system(self, n: usize) -> PoissonSystem {
        let cells = n * n * n;
        let mut sys = PoissonSystem {
            dims: [n, n, n],
            diag: vec![0.0; cells],
            plus_x: vec![0.0; cells],
            plus_y: vec![0.0; cells],
            plus_z: vec![0.0; cells],
        };
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let c = i + n * (j + n * k);
                    let mut diag = 0.0;
                    for (axis, a) in [i, j, k].into_iter().enumerate() {
                        for (inside, high) in [(a > 0, false), (a + 1 < n, true)] {
                            let dirichlet = match self {
                                Mode::DirichletBox => true,
                                // Only the top face, z = 1.
                                Mode::Tank => axis == 2 && high,
                            };
                            diag += match (inside, dirichlet) {
                                (true, _) => 1.0,
                                (false, true) => 2.0,
                                (false, false) => 0.0,
                            };
                        }
                    }
                    sys.diag[c] = diag;
                    sys.plus_x[c] = if i + 1 < n { 1.0 } else { 0.0 };
                    sys.plus_y[c] = if j + 1 < n { 1.0 } else { 0.0 };
                    sys.plus_z[c] = if k + 1 < n { 1.0 } else { 0.0 };
                }
            }
        }
        sys
    }

    /// `b = h²·λ·u` and the exact u at the cell centres.
    fn rhs_and_exact(self, n: usize) -> (Vec<f64>, Vec<f64>) {
        let h = 1.0 / n as f64;
        let mut exact = Vec::with_capacity(n * n * n);
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    exact.push(self.u(n, i, j, k));
                }
            }
        }
        let b = exact.iter().map(|u| h * h * self.lambda() * u).collect();
        (b, exact)
    }
}

/// Solves `mode` on each n of `ns` with `method`, from p = 0 to a relative residual of 1e-10, and
/// checks: convergence and the true residual; the max error against the exact u equals the closed
/// form `|λ/λ_h − 1|·max|u|` within 1 %; the closed form matches the table of docs/NUMERICS.md,
/// "Validation cases", case 1 (Dirichlet box) within 2 %; the order between successive n is ≥ 1.9
/// and within 0.002 of the orders that case quotes. `omega(n)` sets the SOR factor.
fn check_mode(
    mode: Mode,
    method: PressureSolver,
    ns: &[usize],
    omega: impl Fn(usize) -> Option<f64>,
) {
    const TOL: f64 = 1e-10;
    let mut errors = Vec::new();
    for &n in ns {
        let sys = mode.system(n);
        let (b, exact) = mode.rhs_and_exact(n);
        let mut p = vec![0.0; sys.len()];
        let mut prm = params(method, TOL, 200_000);
        prm.sor_omega = omega(n);
        let rep = solve(&sys, &b, &mut p, &prm, &mut SolverWorkspace::default());
        assert!(rep.converged, "{mode:?} {method:?} n = {n}: {rep:?}");
        let bnorm = rhs_norm(&sys, &b);
        let r = true_residual(&sys, &b, &p);
        assert!(
            r <= TOL * bnorm,
            "{mode:?} {method:?} n = {n}: true residual {r:e} > {:e}",
            TOL * bnorm
        );
        let err = max_abs(p.iter().zip(&exact).map(|(p, u)| p - u));
        let max_u = max_abs(exact.iter().copied());
        let closed = (mode.lambda() / mode.lambda_h(n) - 1.0).abs() * max_u;
        assert!(
            ((err - closed) / closed).abs() <= 0.01,
            "{mode:?} {method:?} n = {n}: max error {err:e}, closed form {closed:e}"
        );
        if let Mode::DirichletBox = mode {
            let table = match n {
                8 => Some(1.2218e-2),
                16 => Some(3.1727e-3),
                32 => Some(8.0068e-4),
                64 => Some(2.0064e-4),
                _ => None,
            };
            if let Some(t) = table {
                assert!(
                    ((closed - t) / t).abs() <= 0.02,
                    "n = {n}: closed form {closed:e} vs the validation case {t:e}"
                );
                assert!(
                    ((err - t) / t).abs() <= 0.02,
                    "n = {n}: error {err:e} vs the validation case {t:e}"
                );
            }
        }
        println!(
            "{mode:?} {method:?} n = {n}: {} iterations, residual {:.1e}, max error {err:.4e} (closed form {closed:.4e})",
            rep.iterations, rep.residual
        );
        errors.push((n, err));
    }
    for w in errors.windows(2) {
        let ((n0, e0), (n1, e1)) = (w[0], w[1]);
        let order = (e0 / e1).ln() / (n1 as f64 / n0 as f64).ln();
        assert!(
            order >= 1.9,
            "{mode:?} {method:?}: order {order:.3} between n = {n0} and {n1}"
        );
        // The orders docs/NUMERICS.md, "Validation cases", case 1 quotes for 8→16, 16→32, 32→64.
        let quoted = match (mode, n0, n1) {
            (Mode::DirichletBox, 8, 16) => Some(1.945),
            (Mode::DirichletBox, 16, 32) => Some(1.986),
            (Mode::DirichletBox, 32, 64) => Some(1.997),
            (Mode::Tank, 8, 16) => Some(1.960),
            (Mode::Tank, 16, 32) => Some(1.990),
            (Mode::Tank, 32, 64) => Some(1.998),
            _ => None,
        };
        if let Some(q) = quoted {
            assert!(
                (order - q).abs() <= 0.002,
                "{mode:?} {method:?}: order {order:.4} between n = {n0} and {n1}, validation case {q}"
            );
        }
    }
}

/// The SOR factor for the tank: Young's optimum `2/(1 + √(1 − ρ_J²))` with Jacobi's spectral radius
/// `ρ_J ≈ 1 − λ_min h²/6`, λ_min h² = 4 sin²(πh/4) the lowest tank mode (constant in x and y). The
/// default `2/(1 + sin(π/n))` is the Dirichlet box's optimum; on the tank it would need ~6× more
/// sweeps at n = 64.
fn tank_omega(n: usize) -> Option<f64> {
    let h = 1.0 / n as f64;
    let rho = 1.0 - 4.0 * (PI * h / 4.0).sin().powi(2) / 6.0;
    Some(2.0 / (1.0 + (1.0 - rho * rho).sqrt()))
}

#[test]
fn pcg_dirichlet_box_matches_closed_form_error_and_order_2() {
    check_mode(
        Mode::DirichletBox,
        PressureSolver::Pcg,
        &[8, 16, 32, 64],
        |_| None,
    );
}

#[test]
fn pcg_tank_matches_closed_form_error_and_order_2() {
    check_mode(Mode::Tank, PressureSolver::Pcg, &[8, 16, 32, 64], |_| None);
}

#[test]
fn rbgs_dirichlet_box_matches_closed_form_error_and_order_2() {
    check_mode(
        Mode::DirichletBox,
        PressureSolver::Rbgs,
        &[8, 16, 32, 64],
        |_| None,
    );
}

#[test]
fn rbgs_tank_matches_closed_form_error_and_order_2() {
    check_mode(
        Mode::Tank,
        PressureSolver::Rbgs,
        &[8, 16, 32, 64],
        tank_omega,
    );
}

#[test]
fn mgpcg_dirichlet_box_matches_closed_form_error_and_order_2() {
    check_mode(
        Mode::DirichletBox,
        PressureSolver::Mgpcg,
        &[8, 16, 32, 64],
        |_| None,
    );
}

#[test]
fn mgpcg_tank_matches_closed_form_error_and_order_2() {
    check_mode(Mode::Tank, PressureSolver::Mgpcg, &[8, 16, 32, 64], |_| {
        None
    });
}

/// Jacobi needs ~ln(1e10)/(1 − cos(π/n)) sweeps: 4 772 at n = 32 on the Dirichlet box (measured),
/// ~19 000 at n = 64 on 8× the cells (~15 s here, too slow for this file), so the box stops at
/// n = 32.
#[test]
fn jacobi_dirichlet_box_matches_closed_form_error_and_order_2() {
    check_mode(
        Mode::DirichletBox,
        PressureSolver::Jacobi,
        &[8, 16, 32],
        |_| None,
    );
}

/// With Neumann walls Jacobi's spectral radius is far closer to 1 (≈ 0.99959 at n = 32): 2 312,
/// 8 625 and 30 533 sweeps to 1e-10 at n = 8, 16, 32 (measured; n = 32 takes ~3.5 s in release on 2
/// cores). n = 64 would need ~120 000 sweeps on 8× the cells, so the tank stops at n = 32.
#[test]
fn jacobi_tank_matches_closed_form_error_and_order_2() {
    check_mode(Mode::Tank, PressureSolver::Jacobi, &[8, 16, 32], |_| None);
}

/// Cell types of a `dims` grid: random fluid/air/solid, then every fluid region (6-connected) that
/// touches no air gets its first cell turned to air, so the system is positive definite.
fn random_open_types(dims: [usize; 3], seed: u64) -> Vec<CellType> {
    let grid = Grid::new(dims, 0.1);
    let n = grid.cell_count();
    let mut t: Vec<CellType> = (0..n as u64)
        .map(|c| match hash(seed ^ (c << 16)) % 10 {
            0..=1 => CellType::Air,
            2..=3 => CellType::Solid,
            _ => CellType::Fluid,
        })
        .collect();
    let neighbours = |c: usize| -> Vec<usize> {
        let [i, j, k] = grid.cell_coords(c);
        let [nx, ny, nz] = dims;
        let mut v = Vec::new();
        if i > 0 {
            v.push(c - 1);
        }
        if i + 1 < nx {
            v.push(c + 1);
        }
        if j > 0 {
            v.push(c - nx);
        }
        if j + 1 < ny {
            v.push(c + nx);
        }
        if k > 0 {
            v.push(c - nx * ny);
        }
        if k + 1 < nz {
            v.push(c + nx * ny);
        }
        v
    };
    let mut seen = vec![false; n];
    for start in 0..n {
        if seen[start] || t[start] != CellType::Fluid {
            continue;
        }
        let mut stack = vec![start];
        seen[start] = true;
        let mut touches_air = false;
        while let Some(c) = stack.pop() {
            for m in neighbours(c) {
                match t[m] {
                    CellType::Air => touches_air = true,
                    CellType::Fluid if !seen[m] => {
                        seen[m] = true;
                        stack.push(m);
                    }
                    _ => {}
                }
            }
        }
        if !touches_air {
            t[start] = CellType::Air;
        }
    }
    t
}

/// On a 13×7×5 grid (not a multiple of anything) with a random pattern, PCG, RBGS, Jacobi and
/// MGPCG all reach 1e-8, the true residual of what they return is within tolerance, non-unknown rows come
/// back 0 from a garbage warm start, and the four answers agree within 1e-6 relative.
#[test]
fn all_solvers_agree_on_random_cell_types() {
    const TOL: f64 = 1e-8;
    let dims = [13, 7, 5];
    let grid = Grid::new(dims, 0.1);
    let types = random_open_types(dims, 42);
    let sys = PoissonSystem::from_cell_types(&grid, &types);
    let fluid = types.iter().filter(|&&t| t == CellType::Fluid).count();
    assert!(fluid > 200, "pattern too sparse: {fluid} fluid cells");
    // Non-unknown rows of b hold garbage too: they must be ignored.
    let b: Vec<f64> = (0..sys.len() as u64)
        .map(|c| signed_unit(c + 1000))
        .collect();
    let bnorm = rhs_norm(&sys, &b);
    let mut answers = Vec::new();
    for (method, cap) in [
        (PressureSolver::Pcg, 1_000),
        (PressureSolver::Rbgs, 100_000),
        (PressureSolver::Jacobi, 100_000),
        (PressureSolver::Mgpcg, 1_000),
    ] {
        let mut p: Vec<f64> = (0..sys.len() as u64)
            .map(|c| 5.0 * signed_unit(c + 77))
            .collect();
        let rep = solve(
            &sys,
            &b,
            &mut p,
            &params(method, TOL, cap),
            &mut SolverWorkspace::default(),
        );
        assert!(rep.converged, "{method:?}: {rep:?}");
        let r = true_residual(&sys, &b, &p);
        assert!(
            r <= TOL * bnorm,
            "{method:?}: true residual {r:e} > {:e}",
            TOL * bnorm
        );
        assert!(
            (r / bnorm - rep.residual).abs() <= 1e-3 * TOL,
            "{method:?}: reported residual {:e}, true {:e}",
            rep.residual,
            r / bnorm
        );
        for (c, &v) in p.iter().enumerate() {
            if sys.diag[c] == 0.0 {
                assert_eq!(v, 0.0, "{method:?}: non-unknown cell {c} holds {v}");
            }
        }
        answers.push((method, p));
    }
    let scale = max_abs(answers[0].1.iter().copied());
    for (method, p) in &answers[1..] {
        let diff = max_abs(p.iter().zip(&answers[0].1).map(|(a, b)| a - b));
        assert!(
            diff <= 1e-6 * scale,
            "{method:?} vs PCG: {diff:e} (scale {scale:e})"
        );
    }
}

/// A closed box full of fluid (no air: singular, the constant is in the null space) with a
/// zero-mean b: PCG and MGPCG converge. With a b of non-zero mean they solve the compatible part
/// b − mean(b).
#[test]
fn cg_solvers_converge_on_a_singular_closed_box() {
    for method in [PressureSolver::Pcg, PressureSolver::Mgpcg] {
        singular_closed_box(method);
    }
}

fn singular_closed_box(method: PressureSolver) {
    const TOL: f64 = 1e-8;
    let dims = [12, 10, 8];
    let grid = Grid::new(dims, 0.1);
    let sys = PoissonSystem::from_cell_types(&grid, &vec![CellType::Fluid; grid.cell_count()]);
    let mut b: Vec<f64> = (0..sys.len() as u64).map(|c| signed_unit(c + 5)).collect();
    let mean = b.iter().sum::<f64>() / b.len() as f64;
    b.iter_mut().for_each(|x| *x -= mean);
    let mut p = vec![0.0; sys.len()];
    let mut work = SolverWorkspace::default();
    let rep = solve(&sys, &b, &mut p, &params(method, TOL, 1_000), &mut work);
    assert!(rep.converged, "{method:?}: {rep:?}");
    let r = true_residual(&sys, &b, &p);
    assert!(
        r <= TOL * rhs_norm(&sys, &b),
        "{method:?}: true residual {r:e}"
    );
    let p_mean = p.iter().sum::<f64>() / p.len() as f64;
    assert!(
        p_mean.abs() <= 1e-12 * max_abs(p.iter().copied()),
        "mean of p {p_mean:e}"
    );

    let shifted: Vec<f64> = b.iter().map(|x| x + 0.3).collect();
    let mut p2 = vec![0.0; sys.len()];
    let rep2 = solve(
        &sys,
        &shifted,
        &mut p2,
        &params(method, TOL, 1_000),
        &mut work,
    );
    assert!(rep2.converged, "{method:?}: {rep2:?}");
    let diff = max_abs(p.iter().zip(&p2).map(|(a, b)| a - b));
    assert!(
        diff <= 1e-6 * max_abs(p.iter().copied()),
        "compatible part solved differently: {diff:e}"
    );
}

/// The iteration cap is honoured and reported as not converged, with the true residual of what is
/// returned; a warm start from a converged answer takes 0 iterations.
#[test]
fn iteration_cap_and_warm_start_are_reported_honestly() {
    let dims = [13, 7, 5];
    let grid = Grid::new(dims, 0.1);
    let sys = PoissonSystem::from_cell_types(&grid, &random_open_types(dims, 42));
    let b: Vec<f64> = (0..sys.len() as u64)
        .map(|c| signed_unit(c + 1000))
        .collect();
    let bnorm = rhs_norm(&sys, &b);
    for method in [
        PressureSolver::Pcg,
        PressureSolver::Rbgs,
        PressureSolver::Jacobi,
        PressureSolver::Mgpcg,
    ] {
        let mut work = SolverWorkspace::default();
        let mut p = vec![0.0; sys.len()];
        let rep = solve(&sys, &b, &mut p, &params(method, 1e-12, 3), &mut work);
        assert_eq!(rep.iterations, 3, "{method:?}: {rep:?}");
        assert!(!rep.converged, "{method:?}: {rep:?}");
        let r = true_residual(&sys, &b, &p) / bnorm;
        assert!(
            (r - rep.residual).abs() <= 1e-12,
            "{method:?}: reported {}, true {r}",
            rep.residual
        );

        let cap = match method {
            PressureSolver::Pcg | PressureSolver::Mgpcg => 1_000,
            _ => 100_000,
        };
        let rep = solve(&sys, &b, &mut p, &params(method, 1e-9, cap), &mut work);
        assert!(rep.converged, "{method:?}: {rep:?}");
        let again = solve(&sys, &b, &mut p, &params(method, 1e-9, cap), &mut work);
        assert_eq!(
            again.iterations, 0,
            "{method:?}: warm start from the answer: {again:?}"
        );
        assert!(again.converged);
    }
}

/// A workspace used on a larger grid first gives bit-identical results to a fresh one (no state
/// leaks from one system into the next).
#[test]
fn reused_workspace_gives_identical_results() {
    let big = [40, 20, 16];
    let big_grid = Grid::new(big, 0.1);
    let big_sys = PoissonSystem::from_cell_types(&big_grid, &random_open_types(big, 5));
    let big_b: Vec<f64> = (0..big_sys.len() as u64)
        .map(|c| signed_unit(c + 3))
        .collect();
    let dims = [13, 7, 5];
    let grid = Grid::new(dims, 0.1);
    let sys = PoissonSystem::from_cell_types(&grid, &random_open_types(dims, 42));
    let b: Vec<f64> = (0..sys.len() as u64)
        .map(|c| signed_unit(c + 1000))
        .collect();
    for method in [
        PressureSolver::Pcg,
        PressureSolver::Rbgs,
        PressureSolver::Jacobi,
        PressureSolver::Mgpcg,
    ] {
        let prm = params(method, 1e-8, 100_000);
        let mut used = SolverWorkspace::default();
        let mut scratch = vec![0.0; big_sys.len()];
        solve(&big_sys, &big_b, &mut scratch, &prm, &mut used);
        let mut p_used = vec![0.0; sys.len()];
        let r_used = solve(&sys, &b, &mut p_used, &prm, &mut used);
        let mut p_fresh = vec![0.0; sys.len()];
        let r_fresh = solve(
            &sys,
            &b,
            &mut p_fresh,
            &prm,
            &mut SolverWorkspace::default(),
        );
        assert_eq!(r_used, r_fresh, "{method:?}");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(
            bits(&p_used) == bits(&p_fresh),
            "{method:?}: results differ"
        );
    }
}

/// b = 0 gives p = 0 after 0 iterations, whatever the warm start.
#[test]
fn zero_rhs_gives_zero_pressure() {
    let dims = [6, 5, 4];
    let grid = Grid::new(dims, 0.1);
    let sys = PoissonSystem::from_cell_types(&grid, &random_open_types(dims, 3));
    for method in [
        PressureSolver::Pcg,
        PressureSolver::Rbgs,
        PressureSolver::Jacobi,
        PressureSolver::Mgpcg,
    ] {
        let mut p = vec![1.5; sys.len()];
        let rep = solve(
            &sys,
            &vec![0.0; sys.len()],
            &mut p,
            &params(method, 1e-6, 100),
            &mut SolverWorkspace::default(),
        );
        assert_eq!(
            rep,
            SolveReport {
                iterations: 0,
                residual: 0.0,
                converged: true
            }
        );
        assert!(p.iter().all(|&v| v == 0.0), "{method:?}");
    }
}

/// A dam-break-like pattern on `dims`: fluid in the block `i < fx`, `j < fy` (all k), air
/// elsewhere; the domain walls (outside the grid) are solid.
fn dam_break(dims: [usize; 3], fx: usize, fy: usize) -> Vec<CellType> {
    let grid = Grid::new(dims, 0.1);
    (0..grid.cell_count())
        .map(|c| {
            let [i, j, _] = grid.cell_coords(c);
            if i < fx && j < fy {
                CellType::Fluid
            } else {
                CellType::Air
            }
        })
        .collect()
}

/// The same solve in a 1-thread and in 2- and 3-thread rayon pools gives bit-identical pressure and
/// the same report, for each solver. The grid must be large enough for the passes to be split at
/// all (a task gets at least ~16k cells of work): 96×48×48 with a 60×36 dam break (~10⁵ unknowns,
/// some made solid by an obstacle) spans 55 reduction chunks grouped into about 6 tasks, and PCG's
/// MIC(0) splits it into two blocks and a separator slab (`pcg.rs`'s unit tests check that it
/// does), so the parallel factor and sweeps are covered too.
#[test]
fn solves_are_bit_identical_across_thread_counts() {
    let dims = [96, 48, 48];
    let grid = Grid::new(dims, 0.1);
    let mut types = dam_break(dims, 60, 36);
    for (c, t) in types.iter_mut().enumerate() {
        let [i, j, k] = grid.cell_coords(c);
        if (10..16).contains(&i) && j < 6 && (12..20).contains(&k) {
            *t = CellType::Solid;
        }
    }
    let sys = PoissonSystem::from_cell_types(&grid, &types);
    let b: Vec<f64> = (0..sys.len() as u64).map(|c| signed_unit(c + 9)).collect();
    for (method, tol, cap) in [
        (PressureSolver::Pcg, 1e-8, 1_000),
        (PressureSolver::Rbgs, 1e-8, 60),
        (PressureSolver::Jacobi, 1e-8, 60),
        (PressureSolver::Mgpcg, 1e-8, 1_000),
    ] {
        let run = |threads: usize| -> (Vec<u64>, SolveReport) {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a rayon pool");
            pool.install(|| {
                let mut p = vec![0.0; sys.len()];
                let rep = solve(
                    &sys,
                    &b,
                    &mut p,
                    &params(method, tol, cap),
                    &mut SolverWorkspace::default(),
                );
                (p.iter().map(|v| v.to_bits()).collect(), rep)
            })
        };
        let (p1, r1) = run(1);
        for threads in [2, 3] {
            let (p2, r2) = run(threads);
            assert_eq!(r1, r2, "{method:?}: reports differ with {threads} threads");
            assert!(
                p1 == p2,
                "{method:?}: pressure differs bitwise with {threads} threads"
            );
        }
        if matches!(method, PressureSolver::Pcg | PressureSolver::Mgpcg) {
            assert!(r1.converged, "{method:?}: {r1:?}");
        }
    }
}

/// Timing of PCG on dam-break patterns (not an assertion; run with
/// `cargo test --release -p surge-cpu --test poisson -- --ignored --nocapture pcg_timing`): fluid in
/// the block `i < fx`, `j < fy` (all k), air elsewhere, walls outside the grid solid, random b on the
/// fluid cells, tolerance 1e-5, from p = 0.
///
/// Measured on the 2-core development VM (Xeon at 2.6 GHz, other builds running beside it), best of
/// 5: 128×64×64 (98 304 unknowns) 36 iterations, 81–93 ms (≈ 2.4 ms per iteration, about 40 % of
/// it in the MIC(0) sweeps, then sequential; see `pcg.rs` for the split that runs them on two
/// threads); 62×30×30 (10 560 unknowns) 20 iterations, 2.7 ms. Within the simulation
/// (`examples/profile.rs`, real divergence) the 62×30×30 dam break took 18.7 PCG iterations and
/// 3.2 ms of pressure per substep (assembly included), mantaflow's MIC(0)-PCG ~12 ms.
#[test]
#[ignore = "timing report, run by hand"]
fn pcg_timing() {
    for (dims, fx, fy) in [([128, 64, 64], 32, 48), ([62, 30, 30], 16, 22)] {
        let grid = Grid::new(dims, 0.1);
        let sys = PoissonSystem::from_cell_types(&grid, &dam_break(dims, fx, fy));
        let b: Vec<f64> = (0..sys.len() as u64)
            .map(|c| {
                if sys.diag[c as usize] != 0.0 {
                    signed_unit(c + 1)
                } else {
                    0.0
                }
            })
            .collect();
        let mut work = SolverWorkspace::default();
        let prm = params(PressureSolver::Pcg, 1e-5, 10_000);
        let mut best = f64::INFINITY;
        let mut rep = SolveReport::default();
        for _ in 0..5 {
            let mut p = vec![0.0; sys.len()];
            let t = std::time::Instant::now();
            rep = solve(&sys, &b, &mut p, &prm, &mut work);
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!(
            "{dims:?} fluid {fx}x{fy}x{}: {} iterations, residual {:.2e}, best of 5 {:.2} ms ({} threads)",
            dims[2],
            rep.iterations,
            rep.residual,
            best * 1e3,
            rayon::current_num_threads()
        );
    }
}

/// Cell types of the two iteration-count problems on `dims`, walls outside the grid solid: a tank
/// half full (fluid where `j < ny/2`, air above) and a dam break (fluid in the block `i < nx/4`,
/// `j < 3ny/4`, all k; air elsewhere).
fn tank_or_dam_break(dims: [usize; 3], dam: bool) -> Vec<CellType> {
    if dam {
        dam_break(dims, dims[0] / 4, 3 * dims[1] / 4)
    } else {
        dam_break(dims, dims[0], dims[1] / 2)
    }
}

/// The MGPCG pressure target of docs/ARCHITECTURE.md, "Targets": relative residual 1e-5 in ≤ 30
/// iterations, from p = 0 with a random b on the fluid cells (every frequency present), on a
/// half-full tank and a dam break at 32³ and 64³; and the count stays flat as the grid doubles
/// (within 2 iterations).
#[test]
fn mgpcg_reaches_1e5_in_at_most_30_iterations_flat_in_the_grid_size() {
    for dam in [false, true] {
        let mut counts = Vec::new();
        for n in [32, 64] {
            let dims = [n, n, n];
            let grid = Grid::new(dims, 0.1);
            let sys = PoissonSystem::from_cell_types(&grid, &tank_or_dam_break(dims, dam));
            let b: Vec<f64> = (0..sys.len() as u64)
                .map(|c| {
                    if sys.diag[c as usize] != 0.0 {
                        signed_unit(c + 17)
                    } else {
                        0.0
                    }
                })
                .collect();
            let mut p = vec![0.0; sys.len()];
            let rep = solve(
                &sys,
                &b,
                &mut p,
                &params(PressureSolver::Mgpcg, 1e-5, 30),
                &mut SolverWorkspace::default(),
            );
            println!(
                "{} {n}³: {} iterations, residual {:.2e}",
                if dam { "dam break" } else { "tank" },
                rep.iterations,
                rep.residual
            );
            assert!(rep.converged, "{dims:?} dam {dam}: {rep:?}");
            let r = true_residual(&sys, &b, &p) / rhs_norm(&sys, &b);
            assert!(r <= 1e-5, "{dims:?} dam {dam}: true residual {r:e}");
            counts.push(rep.iterations);
        }
        assert!(
            counts[1] <= counts[0] + 2,
            "dam {dam}: iterations grew from {} to {}",
            counts[0],
            counts[1]
        );
    }
}

/// Iteration counts and per-solve times of PCG and MGPCG side by side (not an assertion; run with
/// `cargo test --release -p surge-cpu --test poisson -- --ignored --nocapture --test-threads=1
/// mgpcg_vs_pcg_timing`; set `MGPCG_TIMING_BIG=1` to add 256×128×128): random b on the fluid cells,
/// tolerance 1e-5, from p = 0, best of `reps` solves, the two solvers alternating so that they
/// share the machine's load.
///
/// Measured on the 2-core development VM (2 threads, other builds running beside it; best of 5, of
/// 2 at 256×128×128), iterations and ms per solve, PCG → MGPCG:
///
/// | grid | tank (half full) | dam break (¼ × ¾ block) |
/// |---|---|---|
/// | 32³ | 26 it 4.0 ms → 6 it 3.7 ms | 17 it 1.6 ms → 6 it 2.2 ms |
/// | 64³ | 40 it 50.7 ms → 6 it 31.4 ms | 26 it 41.6 ms → 6 it 35.2 ms |
/// | 128×64×64 | 49 it 194 ms → 7 it 87 ms | 36 it 82 ms → 7 it 79 ms |
/// | 128³ | 78 it 1330 ms → 8 it 434 ms | 52 it 960 ms → 7 it 567 ms |
/// | 256×128×128 | 100 it 4651 ms → 8 it 1310 ms | 69 it 4796 ms → 7 it 1202 ms |
///
/// A V-cycle costs two to three PCG iterations (eight half-sweeps, a restriction and a
/// prolongation on the fine level), so MGPCG breaks even where PCG needs some 25 iterations and
/// wins by more the larger the grid.
#[test]
#[ignore = "timing report, run by hand"]
fn mgpcg_vs_pcg_timing() {
    let mut cases = vec![[32, 32, 32], [64, 64, 64], [128, 64, 64], [128, 128, 128]];
    if std::env::var_os("MGPCG_TIMING_BIG").is_some() {
        cases.push([256, 128, 128]);
    }
    for dims in cases {
        for dam in [false, true] {
            let grid = Grid::new(dims, 0.1);
            let sys = PoissonSystem::from_cell_types(&grid, &tank_or_dam_break(dims, dam));
            let b: Vec<f64> = (0..sys.len() as u64)
                .map(|c| {
                    if sys.diag[c as usize] != 0.0 {
                        signed_unit(c + 1)
                    } else {
                        0.0
                    }
                })
                .collect();
            let reps = if grid.cell_count() > 1 << 20 { 2 } else { 5 };
            let mut best = [f64::INFINITY; 2];
            let mut reps_seen = [SolveReport::default(); 2];
            let mut works = [SolverWorkspace::default(), SolverWorkspace::default()];
            for _ in 0..reps {
                for (s, method) in [PressureSolver::Pcg, PressureSolver::Mgpcg]
                    .into_iter()
                    .enumerate()
                {
                    let mut p = vec![0.0; sys.len()];
                    let t = std::time::Instant::now();
                    reps_seen[s] = solve(
                        &sys,
                        &b,
                        &mut p,
                        &params(method, 1e-5, 10_000),
                        &mut works[s],
                    );
                    best[s] = best[s].min(t.elapsed().as_secs_f64());
                }
            }
            // With a cap of 0: the common setup, the preconditioner's (MIC(0) factor, hierarchy)
            // and one application of it (CG starts from z = M⁻¹r before looking at the cap).
            let mut setup = [f64::INFINITY; 2];
            for (s, method) in [PressureSolver::Pcg, PressureSolver::Mgpcg]
                .into_iter()
                .enumerate()
            {
                for _ in 0..reps {
                    let mut p = vec![0.0; sys.len()];
                    let t = std::time::Instant::now();
                    solve(&sys, &b, &mut p, &params(method, 1e-5, 0), &mut works[s]);
                    setup[s] = setup[s].min(t.elapsed().as_secs_f64());
                }
            }
            println!(
                "{dims:?} {}: cap 0 (setup and one M⁻¹r) pcg {:.1} ms, mgpcg {:.1} ms",
                if dam { "dam break" } else { "tank" },
                setup[0] * 1e3,
                setup[1] * 1e3
            );
            println!(
                "{dims:?} {}: pcg {} it {:.1} ms | mgpcg {} it {:.1} ms (levels {:?}) | ratio {:.2} ({} threads)",
                if dam { "dam break" } else { "tank" },
                reps_seen[0].iterations,
                best[0] * 1e3,
                reps_seen[1].iterations,
                best[1] * 1e3,
                surge_cpu::pressure::multigrid_levels(dims),
                best[1] / best[0],
                rayon::current_num_threads()
            );
            assert!(reps_seen[1].converged && reps_seen[0].converged);
        }
    }
}
