//! Pass 8: divergence of the face velocities at fluid cell centres, and the pressure right-hand side.

use rayon::prelude::*;
use surge_core::{CellType, Grid};

use crate::field::FaceArrays;

/// `Δx·∇·u` of cell `(i, j, k)`: the net outflow of its six faces, m/s.
#[inline]
pub fn net_outflow(grid: &Grid, velocity: &FaceArrays, [i, j, k]: [usize; 3]) -> f32 {
    let u = |a: usize, i, j, k| velocity[a][grid.face_index(a, i, j, k)];
    (u(0, i + 1, j, k) - u(0, i, j, k))
        + (u(1, i, j + 1, k) - u(1, i, j, k))
        + (u(2, i, j, k + 1) - u(2, i, j, k))
}

/// Largest `|∇·u|` over fluid cells, 1/s.
pub fn max_divergence(grid: &Grid, velocity: &FaceArrays, cell_type: &[CellType]) -> f64 {
    (0..grid.cell_count())
        .into_par_iter()
        .filter(|&c| cell_type[c] == CellType::Fluid)
        .map(|c| f64::from(net_outflow(grid, velocity, grid.cell_coords(c)).abs()))
        .reduce(|| 0.0, f64::max)
        / f64::from(grid.dx)
}

/// Right-hand side of the pressure system for fluid cells, `b = −(ρΔx/Δt)·Δx∇·u` (0 elsewhere), so
/// that the unit-Laplacian system of [`crate::pressure`] yields the pressure in Pa
/// (ALGORITHMS.md: `(Δt/(ρΔx²))(N p_c − Σ p_n) = −∇·u`). Returns the largest |∇·u| before projection, 1/s.
pub fn pressure_rhs(
    grid: &Grid,
    velocity: &FaceArrays,
    cell_type: &[CellType],
    density: f64,
    dt: f64,
    rhs: &mut Vec<f64>,
) -> f64 {
    rhs.resize(grid.cell_count(), 0.0);
    let scale = -density * f64::from(grid.dx) / dt;
    rhs.par_iter_mut().enumerate().for_each(|(c, b)| {
        *b = if cell_type[c] == CellType::Fluid {
            scale * f64::from(net_outflow(grid, velocity, grid.cell_coords(c)))
        } else {
            0.0
        };
    });
    rhs.par_iter().map(|b| b.abs()).reduce(|| 0.0, f64::max) / (scale.abs() * f64::from(grid.dx))
}
