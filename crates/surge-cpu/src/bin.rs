//! Pass 2: bin particles by cell with a stable counting sort (docs/ARCHITECTURE.md, "The step").
//!
//! Stability matters: P2G gathers each face's sum over the bins in bin order, so the order inside a
//! bin must not depend on scheduling, or the float sums would change from run to run.

use std::ops::Range;

use glam::Vec3;
use rayon::prelude::*;
use surge_core::Grid;

/// Particle indices grouped by the cell that holds them.
#[derive(Clone, Debug, Default)]
pub struct CellBins {
    /// `offsets[c]..offsets[c+1]` is cell c's range in `indices`; `cell_count + 1` entries.
    pub offsets: Vec<u32>,
    /// Particle indices, ascending within each cell.
    pub indices: Vec<u32>,
    /// Cell of each particle (scratch of the sort: after [`crate::reorder::ParticleOrder::sort`]
    /// it still describes the slots before the sort).
    pub cell_of: Vec<u32>,
    /// Whether `indices` is `0..n`: the particle arrays are sorted by cell
    /// ([`crate::reorder::ParticleOrder::sort`]), so each cell's particles are one contiguous
    /// range of slots, `offsets[c]..offsets[c + 1]`.
    pub contiguous: bool,
    /// Scratch of the scatter: one cursor per cell (kept, so a substep allocates nothing).
    pub cursor: Vec<u32>,
}

impl CellBins {
    /// Particle indices held by cell `c`.
    #[inline]
    pub fn cell(&self, c: usize) -> &[u32] {
        &self.indices[self.offsets[c] as usize..self.offsets[c + 1] as usize]
    }

    /// Number of particles in cell `c`.
    #[inline]
    pub fn count(&self, c: usize) -> u32 {
        self.offsets[c + 1] - self.offsets[c]
    }
}

/// Splits `slots` (one entry per binned particle, in bin order) into runs of whole cells,
/// `cells_per_task` cells a run (the last may hold fewer): per run its cells, its entries and the
/// index of its first entry, for parallel loops that each own a run of cells' particles.
pub fn cell_runs<'a, T>(
    offsets: &[u32],
    cells_per_task: usize,
    slots: &'a mut [T],
) -> Vec<(Range<usize>, &'a mut [T], usize)> {
    let cells = offsets.len().saturating_sub(1);
    let mut rest = slots;
    let mut done = 0usize;
    let mut runs = Vec::with_capacity(cells.div_ceil(cells_per_task.max(1)));
    for c0 in (0..cells).step_by(cells_per_task.max(1)) {
        let c1 = (c0 + cells_per_task).min(cells);
        let end = offsets[c1] as usize;
        let (head, tail) = rest.split_at_mut(end - done);
        runs.push((c0..c1, head, done));
        rest = tail;
        done = end;
    }
    runs
}

/// The cell holding world position `x` (clamped into the grid).
#[inline]
pub fn cell_of(grid: &Grid, x: Vec3) -> usize {
    let inv = 1.0 / grid.dx;
    // floor(v/Δx) clamped into the grid: for v·inv ≥ 0 the truncating cast is the floor, and
    // negative (truncated to 0 or below), NaN (cast to 0) and infinite coordinates clamp exactly
    // as floor-then-clamp would (without the libm call baseline x86-64 makes for `floor`). The
    // cast goes to i32, whose saturation costs a third of a cast to usize's.
    let c = |a: usize, v: f32| ((v * inv) as i32).clamp(0, grid.dims[a] as i32 - 1) as usize;
    grid.cell_index(c(0, x.x), c(1, x.y), c(2, x.z))
}

/// Bins `positions` (world metres) into `bins`, reusing its storage.
pub fn bin_particles(grid: &Grid, positions: &[Vec3], bins: &mut CellBins) {
    let cells = grid.cell_count();
    bins.cell_of.resize(positions.len(), 0);
    bins.cell_of
        .par_iter_mut()
        .zip(positions.par_iter())
        .for_each(|(c, &x)| *c = cell_of(grid, x) as u32);
    bins.offsets.clear();
    bins.offsets.resize(cells + 1, 0);
    for &c in &bins.cell_of {
        bins.offsets[c as usize + 1] += 1;
    }
    for c in 0..cells {
        bins.offsets[c + 1] += bins.offsets[c];
    }
    bins.indices.resize(positions.len(), 0);
    bins.contiguous = false;
    // Scatter in particle order, with a moving cursor per cell: stable.
    bins.cursor.clone_from(&bins.offsets);
    for (p, &c) in bins.cell_of.iter().enumerate() {
        let slot = &mut bins.cursor[c as usize];
        bins.indices[*slot as usize] = p as u32;
        *slot += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Coordinates outside the grid, NaN and infinities land in the cell that floor-then-clamp
    /// gives (NaN as the lowest).
    #[test]
    fn cell_of_clamps_like_floor_then_clamp() {
        let grid = Grid::new([5, 4, 3], 0.5);
        let reference = |v: f32, n: usize| {
            if v.is_nan() {
                0
            } else {
                (v / 0.5).floor().clamp(0.0, (n - 1) as f32) as usize
            }
        };
        let values = [
            -1e30,
            -3.0,
            -0.7,
            -0.2,
            -0.0,
            0.0,
            0.2,
            0.5,
            1.49,
            1.5,
            2.4999,
            2.5,
            9.0,
            1e30,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        for &v in &values {
            for (a, &n) in grid.dims.iter().enumerate() {
                let mut x = Vec3::splat(0.2);
                x[a] = v;
                let mut want = [0, 0, 0];
                want[a] = reference(v, n);
                assert_eq!(
                    cell_of(&grid, x),
                    grid.cell_index(want[0], want[1], want[2]),
                    "axis {a} at {v}"
                );
            }
        }
    }

    #[test]
    fn bins_are_stable_and_complete() {
        let grid = Grid::new([5, 4, 3], 0.5);
        let positions: Vec<Vec3> = (0..200)
            .map(|n| {
                let f = |m: u32| ((n * 7919 + m * 104729) % 1000) as f32 / 1000.0;
                Vec3::new(f(1) * 2.5, f(2) * 2.0, f(3) * 1.5)
            })
            .collect();
        let mut bins = CellBins::default();
        bin_particles(&grid, &positions, &mut bins);
        let mut seen = vec![false; positions.len()];
        for c in 0..grid.cell_count() {
            let members = bins.cell(c);
            assert!(
                members.windows(2).all(|w| w[0] < w[1]),
                "stable order in cell {c}"
            );
            for &p in members {
                assert_eq!(cell_of(&grid, positions[p as usize]), c);
                seen[p as usize] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
    }
}
