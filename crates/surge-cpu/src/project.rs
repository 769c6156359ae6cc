//! Pass 10: subtract the pressure gradient, `u_f −= (Δt/ρ)(p_c − p_{c−1})/Δx`, on faces between a
//! fluid cell and a fluid or air cell (air holds p = 0), and mark which faces now hold a known
//! velocity (those, and the solid faces, which keep the solid's velocity).

use rayon::prelude::*;
use surge_core::{CellType, Grid};

use crate::boundary::is_solid_face;
use crate::field::FaceArrays;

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
                    for i in 0..fd[0] {
                        let f = i + fd[0] * j;
                        let ijk = [i, j, k];
                        if is_solid_face(grid, cell_type, axis, ijk) {
                            vel[f] = 0.0;
                            ok[f] = 1;
                            continue;
                        }
                        let mut lo = ijk;
                        lo[axis] -= 1;
                        let c_hi = grid.cell_index(i, j, k);
                        let c_lo = grid.cell_index(lo[0], lo[1], lo[2]);
                        if cell_type[c_hi] == CellType::Fluid || cell_type[c_lo] == CellType::Fluid
                        {
                            let dp = pressure[c_hi] - pressure[c_lo];
                            vel[f] = (f64::from(vel[f]) - scale * dp) as f32;
                            ok[f] = 1;
                        } else {
                            ok[f] = 0;
                        }
                    }
                }
            });
    }
}
