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

/// Fewest particles per task of the binning's parallel sort: below this a task costs more to
/// fork than it saves.
const MIN_PARTICLES_PER_TASK: usize = 1 << 15;

/// Bins `positions` (world metres) into `bins`, reusing its storage.
///
/// A stable counting sort, parallel over ranges of cells: each task owns a run of whole cells
/// (its part of `offsets` and of `indices`), and scans every particle's cell, counting and then
/// placing only its own. A stable sort's result is unique, so it is the same bits for any number
/// of tasks. The cell ranges are cut where the particles' slots split evenly, which balances the
/// tasks when the particles are already nearly sorted by cell ([`crate::reorder`]).
pub fn bin_particles(grid: &Grid, positions: &[Vec3], bins: &mut CellBins) {
    let cells = grid.cell_count();
    let n = positions.len();
    bins.cell_of.resize(n, 0);
    bins.cell_of
        .par_iter_mut()
        .zip(positions.par_iter())
        .for_each(|(c, &x)| *c = cell_of(grid, x) as u32);
    bins.offsets.clear();
    bins.offsets.resize(cells + 1, 0);
    bins.indices.resize(n, 0);
    bins.contiguous = false;
    let cell_of = &bins.cell_of;

    // Cell ranges [bounds[k], bounds[k + 1]), one a task.
    let tasks = rayon::current_num_threads()
        .min(n / MIN_PARTICLES_PER_TASK)
        .max(1);
    let mut bounds = Vec::with_capacity(tasks + 1);
    bounds.push(0usize);
    for k in 1..tasks {
        let c = (cell_of[k * n / tasks] as usize).min(cells);
        let last = bounds[k - 1];
        bounds.push(c.max(last));
    }
    bounds.push(cells);

    // Counts: offsets[c + 1] = how many particles cell c holds, then the inclusive running sum
    // within each task's range.
    let ranges: Vec<Range<usize>> = bounds.windows(2).map(|w| w[0]..w[1]).collect();
    let mut counts = split_by(&mut bins.offsets[1..], &bounds);
    counts
        .par_iter_mut()
        .zip(ranges.par_iter())
        .for_each(|(counts, range)| count_cells(cell_of, range.clone(), counts));
    // Each range's base is the particles of the ranges before it.
    let mut bases = Vec::with_capacity(tasks);
    let mut total = 0u32;
    for counts in &counts {
        bases.push(total);
        total += counts.last().copied().unwrap_or(0);
    }
    counts
        .par_iter_mut()
        .zip(bases.par_iter())
        .for_each(|(counts, &base)| counts.iter_mut().for_each(|c| *c += base));
    drop(counts);

    // Placement: each task writes its cells' particles into its own part of `indices`.
    let offsets = &bins.offsets;
    bins.cursor.resize(cells, 0);
    let cursors = split_by(&mut bins.cursor, &bounds);
    let ends: Vec<usize> = bounds.iter().map(|&c| offsets[c] as usize).collect();
    let outs = split_by(&mut bins.indices, &ends);
    cursors
        .into_par_iter()
        .zip(outs)
        .zip(ranges)
        .for_each(|((cursor, out), range)| {
            let base = offsets[range.start];
            cursor.copy_from_slice(&offsets[range.clone()]);
            place(cell_of, range, cursor, out, base);
        });
}

/// Splits `v` at the ascending positions `bounds` (the first 0, the last `v.len()`).
fn split_by<'a, T>(v: &'a mut [T], bounds: &[usize]) -> Vec<&'a mut [T]> {
    let mut rest = v;
    let mut parts = Vec::with_capacity(bounds.len().saturating_sub(1));
    for w in bounds.windows(2) {
        let (head, tail) = rest.split_at_mut(w[1] - w[0]);
        parts.push(head);
        rest = tail;
    }
    parts
}

/// `counts[c - range.start]` = the inclusive running count of the particles in cells
/// `range.start..=c` (`counts` starts zeroed).
fn count_cells(cell_of: &[u32], range: Range<usize>, counts: &mut [u32]) {
    let len = range.len();
    for &c in cell_of {
        let d = (c as usize).wrapping_sub(range.start);
        if d < len {
            counts[d] += 1;
        }
    }
    let mut run = 0u32;
    for c in counts.iter_mut() {
        run += *c;
        *c = run;
    }
}

/// Writes, in particle order, each particle of the cells in `range` into `out` at its cell's
/// cursor (`cursor[c - range.start]`, the absolute slot; `out` starts at slot `base`).
fn place(cell_of: &[u32], range: Range<usize>, cursor: &mut [u32], out: &mut [u32], base: u32) {
    let len = range.len();
    for (p, &c) in cell_of.iter().enumerate() {
        let d = (c as usize).wrapping_sub(range.start);
        if d < len {
            let slot = &mut cursor[d];
            out[(*slot - base) as usize] = p as u32;
            *slot += 1;
        }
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

    /// With several tasks (a pool of 3 and of 4 threads, enough particles for each to get a
    /// range), the parallel sort gives exactly the stable sort by cell: on particles in random
    /// order and on particles already sorted by cell, where the ranges are cut by slot.
    #[test]
    fn parallel_sort_is_the_stable_sort() {
        let grid = Grid::new([23, 11, 9], 0.1);
        let n = 5 * MIN_PARTICLES_PER_TASK + 17;
        let mut positions: Vec<Vec3> = (0..n)
            .map(|p| {
                let f = |m: usize| ((p * 2654435761 + m * 40503) % 10007) as f32 / 10007.0;
                Vec3::new(f(1) * 2.3, f(2) * 1.1, f(3) * 0.9)
            })
            .collect();
        for sorted in [false, true] {
            if sorted {
                positions.sort_by_key(|&x| cell_of(&grid, x));
            }
            let mut want: Vec<u32> = (0..n as u32).collect();
            want.sort_by_key(|&p| cell_of(&grid, positions[p as usize]));
            for threads in [3, 4] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("thread pool");
                let mut bins = CellBins::default();
                pool.install(|| bin_particles(&grid, &positions, &mut bins));
                assert_eq!(
                    bins.indices, want,
                    "{threads} threads, sorted input {sorted}"
                );
                for c in 0..grid.cell_count() {
                    for &p in bins.cell(c) {
                        assert_eq!(cell_of(&grid, positions[p as usize]), c);
                    }
                }
                assert_eq!(bins.offsets[grid.cell_count()] as usize, n);
            }
        }
    }
}
