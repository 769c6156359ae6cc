//! Pass 7: solid boundary condition V·n = 0 on the domain walls and on faces touching solid cells.

use rayon::prelude::*;
use surge_core::{CellType, Grid};

use crate::field::FaceArrays;

/// Whether face `(i, j, k)` of component `axis` lies on a domain wall or next to a solid cell.
#[inline]
pub fn is_solid_face(grid: &Grid, cell_type: &[CellType], axis: usize, ijk: [usize; 3]) -> bool {
    let n = ijk[axis];
    if n == 0 || n == grid.dims[axis] {
        return true;
    }
    let mut lo = ijk;
    lo[axis] -= 1;
    cell_type[grid.cell_index(lo[0], lo[1], lo[2])] == CellType::Solid
        || cell_type[grid.cell_index(ijk[0], ijk[1], ijk[2])] == CellType::Solid
}

/// Sets the normal velocity of every solid face to the solid's (0: walls and obstacles are static).
pub fn enforce_solid_boundary(grid: &Grid, cell_type: &[CellType], velocity: &mut FaceArrays) {
    // Without solid cells only the wall faces are solid: zero those two face layers per component
    // instead of testing every face.
    let any_solid = cell_type.par_iter().any(|&t| t == CellType::Solid);
    for (axis, vel) in velocity.iter_mut().enumerate() {
        let fd = grid.face_dims(axis);
        if !any_solid {
            zero_wall_faces(vel, fd, axis);
            continue;
        }
        vel.par_chunks_mut(fd[0] * fd[1])
            .enumerate()
            .for_each(|(k, slab)| {
                for j in 0..fd[1] {
                    for i in 0..fd[0] {
                        if is_solid_face(grid, cell_type, axis, [i, j, k]) {
                            slab[i + fd[0] * j] = 0.0;
                        }
                    }
                }
            });
    }
}

/// Zeroes the faces of component `axis` (lattice `fd`) that lie on the two domain walls normal to it.
fn zero_wall_faces(vel: &mut [f32], fd: [usize; 3], axis: usize) {
    let last = fd[axis] - 1;
    match axis {
        0 => vel.chunks_mut(fd[0]).for_each(|row| {
            row[0] = 0.0;
            row[last] = 0.0;
        }),
        1 => vel.chunks_mut(fd[0] * fd[1]).for_each(|slab| {
            slab[..fd[0]].fill(0.0);
            slab[last * fd[0]..].fill(0.0);
        }),
        _ => {
            let slab = fd[0] * fd[1];
            vel[..slab].fill(0.0);
            vel[last * slab..].fill(0.0);
        }
    }
}
