//! Pass 10: subtract the pressure gradient, `u_f −= (Δt/ρ)(p_c − p_{c−1})/Δx`, on faces between a
//! fluid cell and a fluid or air cell (air holds p = 0), and mark which faces now hold a known
//! velocity (those, and the solid faces, which keep the solid's velocity).

use rayon::prelude::*;
use surge_core::{CellType, Grid};

use crate::field::FaceArrays;
use crate::ghost::Interface;

/// Applies the pressure gradient (`pressure` in Pa, `dt` s, `density` kg/m³) and fills `valid`.
pub fn subtract_pressure_gradient(
    grid: &Grid,
    cell_type: &[CellType],
    pressure: &[f64],
    dt: f64,
    density: f64,
    velocity: &mut FaceArrays,
    valid: &mut [Vec<u8>; 3],
) {
    subtract_pressure_gradient_ghost(
        grid,
        cell_type,
        pressure,
        &Interface::default(),
        dt,
        density,
        velocity,
        valid,
    );
}

/// [`subtract_pressure_gradient`] with the free surface's condition `interface` (`crate::ghost`):
/// across a face between a fluid and an air cell the difference is the ghost pressure's,
/// `(p_Γ − p_fluid)/θ` ([`Interface::difference`]; θ = 1 and p_Γ = 0, the air cell's centre
/// holding p = 0, is the cell-centre condition without surface tension).
#[allow(clippy::too_many_arguments)]
pub fn subtract_pressure_gradient_ghost(
    grid: &Grid,
    cell_type: &[CellType],
    pressure: &[f64],
    interface: &Interface<'_>,
    dt: f64,
    density: f64,
    velocity: &mut FaceArrays,
    valid: &mut [Vec<u8>; 3],
) {
    let scale = dt / (density * f64::from(grid.dx));
    for axis in 0..3 {
        let fd = grid.face_dims(axis);
        let slab = fd[0] * fd[1];
        velocity[axis]
            .par_chunks_mut(slab)
            .zip(valid[axis].par_chunks_mut(slab))
            .enumerate()
            .for_each(|(k, (vel, ok))| {
                for j in 0..fd[1] {
                    let row = j * fd[0]..(j + 1) * fd[0];
                    project_row(
                        grid,
                        cell_type,
                        pressure,
                        interface,
                        scale,
                        axis,
                        [j, k],
                        &mut vel[row.clone()],
                        &mut ok[row],
                    );
                }
            });
    }
}

/// One row (`j`, `k`) of the face lattice of component `axis`: the faces between the cell rows
/// below and above each face along `axis` (contiguous slices of the cell arrays, so the loop runs
/// without per-face index arithmetic). Wall faces (the first and last face layer along `axis`) are
/// solid.
#[allow(clippy::too_many_arguments)]
fn project_row(
    grid: &Grid,
    cell_type: &[CellType],
    pressure: &[f64],
    interface: &Interface<'_>,
    scale: f64,
    axis: usize,
    [j, k]: [usize; 2],
    vel: &mut [f32],
    ok: &mut [u8],
) {
    let [nx, ny, nz] = grid.dims;
    let wall = |vel: &mut [f32], ok: &mut [u8]| {
        vel.fill(0.0);
        ok.fill(1);
    };
    // Cell rows on the low and high side of the row's faces, and the faces that have both.
    let (lo, hi, faces) = match axis {
        0 => {
            let c = grid.cell_index(0, j, k);
            // Faces 1 ..= nx − 1 lie between cells i − 1 and i of the same row.
            vel[0] = 0.0;
            ok[0] = 1;
            vel[nx] = 0.0;
            ok[nx] = 1;
            (c..c + nx - 1, c + 1..c + nx, 1..nx)
        }
        1 => {
            if j == 0 || j == ny {
                return wall(vel, ok);
            }
            let hi = grid.cell_index(0, j, k);
            let lo = grid.cell_index(0, j - 1, k);
            (lo..lo + nx, hi..hi + nx, 0..nx)
        }
        _ => {
            if k == 0 || k == nz {
                return wall(vel, ok);
            }
            let hi = grid.cell_index(0, j, k);
            let lo = grid.cell_index(0, j, k - 1);
            (lo..lo + nx, hi..hi + nx, 0..nx)
        }
    };
    let (t_lo, t_hi) = (&cell_type[lo.clone()], &cell_type[hi.clone()]);
    let (l0, h0) = (lo.start, hi.start);
    let (vel, ok) = (&mut vel[faces.clone()], &mut ok[faces]);
    for n in 0..vel.len() {
        let (a, b) = (t_lo[n], t_hi[n]);
        if a == CellType::Solid || b == CellType::Solid {
            vel[n] = 0.0;
            ok[n] = 1;
        } else if a == CellType::Fluid || b == CellType::Fluid {
            let dp = interface.difference((a, b), l0 + n, h0 + n, pressure);
            vel[n] = (f64::from(vel[n]) - scale * dp) as f32;
            ok[n] = 1;
        } else {
            ok[n] = 0;
        }
    }
}
