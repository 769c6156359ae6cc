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

/// Calls `f(i, outflow)` for every cell `i` of row (`j`, `k`) with its [`net_outflow`] (the same
/// sum in the same order), reading the row's faces as contiguous slices.
#[inline]
fn row_outflow(
    grid: &Grid,
    velocity: &FaceArrays,
    [j, k]: [usize; 2],
    mut f: impl FnMut(usize, f32),
) {
    let [nx, ny, _] = grid.dims;
    let u0 = grid.face_index(0, 0, j, k);
    let u = &velocity[0][u0..u0 + nx + 1];
    let v0 = grid.face_index(1, 0, j, k);
    let (v_lo, v_hi) = (
        &velocity[1][v0..v0 + nx],
        &velocity[1][v0 + nx..v0 + 2 * nx],
    );
    let w0 = grid.face_index(2, 0, j, k);
    let slab = nx * ny;
    let (w_lo, w_hi) = (
        &velocity[2][w0..w0 + nx],
        &velocity[2][w0 + slab..w0 + slab + nx],
    );
    for i in 0..nx {
        f(
            i,
            (u[i + 1] - u[i]) + (v_hi[i] - v_lo[i]) + (w_hi[i] - w_lo[i]),
        );
    }
}

/// Largest `|∇·u|` over fluid cells, 1/s.
pub fn max_divergence(grid: &Grid, velocity: &FaceArrays, cell_type: &[CellType]) -> f64 {
    let [nx, ny, _] = grid.dims;
    cell_type
        .par_chunks(nx)
        .enumerate()
        .map(|(row, types)| {
            let mut max = 0.0f64;
            row_outflow(grid, velocity, [row % ny, row / ny], |i, d| {
                if types[i] == CellType::Fluid {
                    max = max.max(f64::from(d.abs()));
                }
            });
            max
        })
        .reduce(|| 0.0, f64::max)
        / f64::from(grid.dx)
}

/// Right-hand side of the pressure system for fluid cells, `b = −(ρΔx/Δt)·Δx∇·u` (0 elsewhere), so
/// that the unit-Laplacian system of [`crate::pressure`] yields the pressure in Pa
/// (docs/NUMERICS.md, "Pressure projection": `(Δt/(ρΔx²))(N p_c − Σ p_n) = −∇·u`). Returns the
/// largest |∇·u| before projection, 1/s.
pub fn pressure_rhs(
    grid: &Grid,
    velocity: &FaceArrays,
    cell_type: &[CellType],
    density: f64,
    dt: f64,
    rhs: &mut Vec<f64>,
) -> f64 {
    let [nx, ny, _] = grid.dims;
    rhs.resize(grid.cell_count(), 0.0);
    let scale = -density * f64::from(grid.dx) / dt;
    rhs.par_chunks_mut(nx)
        .zip(cell_type.par_chunks(nx))
        .enumerate()
        .map(|(row, (b, types))| {
            let mut max = 0.0f64;
            row_outflow(grid, velocity, [row % ny, row / ny], |i, d| {
                b[i] = if types[i] == CellType::Fluid {
                    scale * f64::from(d)
                } else {
                    0.0
                };
                max = max.max(b[i].abs());
            });
            max
        })
        .reduce(|| 0.0, f64::max)
        / (scale.abs() * f64::from(grid.dx))
}
