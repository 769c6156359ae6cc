//! MAC grid geometry shared by both backends (docs/NUMERICS.md, "Grid").
//!
//! Cells `(i, j, k)` have centres at `((i+½)Δx, (j+½)Δx, (k+½)Δx)` in world metres. Face arrays are
//! staggered: `u` has `(nx+1)·ny·nz` entries at `(iΔx, (j+½)Δx, (k+½)Δx)`, `v` and `w` likewise.
//! Every array is flattened x fastest: `index = i + nx·(j + ny·k)`.

use glam::Vec3;

/// Fraction of a cell that keeps clamped particles off the walls, so every particle lies strictly
/// inside the domain (both backends clamp with it: advection, the obstacle constraint, emitters and
/// the particles a simulation starts from).
pub const WALL_MARGIN: f32 = 1e-3;

/// Geometry of a uniform MAC grid whose cell `(0, 0, 0)` touches the world origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    /// Number of cells along x, y and z.
    pub dims: [usize; 3],
    /// Edge length of a cubic cell, metres.
    pub dx: f32,
}

impl Grid {
    /// A grid of `dims` cells of edge `dx` metres.
    pub fn new(dims: [usize; 3], dx: f32) -> Self {
        Self { dims, dx }
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Flat index of cell `(i, j, k)`.
    #[inline]
    pub fn cell_index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Cell `(i, j, k)` of a flat cell index.
    #[inline]
    pub fn cell_coords(&self, index: usize) -> [usize; 3] {
        let [nx, ny, _] = self.dims;
        [index % nx, (index / nx) % ny, index / (nx * ny)]
    }

    /// Dimensions of the face array of velocity component `axis` (0 = u, 1 = v, 2 = w): one more
    /// entry along its own axis.
    #[inline]
    pub fn face_dims(&self, axis: usize) -> [usize; 3] {
        let mut d = self.dims;
        d[axis] += 1;
        d
    }

    /// Number of faces of component `axis`.
    pub fn face_count(&self, axis: usize) -> usize {
        let d = self.face_dims(axis);
        d[0] * d[1] * d[2]
    }

    /// Flat index of face `(i, j, k)` of component `axis`.
    #[inline]
    pub fn face_index(&self, axis: usize, i: usize, j: usize, k: usize) -> usize {
        let d = self.face_dims(axis);
        i + d[0] * (j + d[1] * k)
    }

    /// Offset, in cells, of the sample points of component `axis` from integer grid coordinates:
    /// 0 along its own axis, ½ along the other two.
    #[inline]
    pub fn face_offset(axis: usize) -> [f32; 3] {
        let mut o = [0.5; 3];
        o[axis] = 0.0;
        o
    }

    /// Extent of the domain in metres.
    pub fn extent(&self) -> [f32; 3] {
        [
            self.dims[0] as f32 * self.dx,
            self.dims[1] as f32 * self.dx,
            self.dims[2] as f32 * self.dx,
        ]
    }

    /// The box particles are clamped into, world metres: the domain less [`WALL_MARGIN`] cells
    /// on every side, as (lower, upper) corners.
    pub fn particle_bounds(&self) -> (Vec3, Vec3) {
        let margin = WALL_MARGIN * self.dx;
        let ext = self.extent();
        (
            Vec3::splat(margin),
            Vec3::new(ext[0], ext[1], ext[2]) - Vec3::splat(margin),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_round_trip_x_fastest() {
        let g = Grid::new([13, 7, 5], 0.1);
        for idx in 0..g.cell_count() {
            let [i, j, k] = g.cell_coords(idx);
            assert_eq!(g.cell_index(i, j, k), idx);
        }
        assert_eq!(g.cell_index(1, 0, 0), 1);
        assert_eq!(g.cell_index(0, 1, 0), 13);
        assert_eq!(g.face_count(0), 14 * 7 * 5);
        assert_eq!(g.face_count(1), 13 * 8 * 5);
        assert_eq!(g.face_count(2), 13 * 7 * 6);
        assert_eq!(g.face_index(1, 0, 1, 0), 13);
    }
}

/// What a cell holds (docs/NUMERICS.md, "Grid"). Stored as one byte per cell; the numeric
/// values are the ones the shaders use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum CellType {
    /// No liquid: pressure 0 (free surface).
    #[default]
    Air = 0,
    /// Holds at least one particle: a pressure unknown.
    Fluid = 1,
    /// Obstacle; the domain walls outside the grid count as solid too.
    Solid = 2,
}
