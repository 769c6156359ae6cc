//! Particle order in memory: within a frame the particle arrays are kept sorted by cell, so that
//! P2G, G2P, the volume correction and advection stream through memory instead of jumping across
//! it; at every boundary where the particles are seen from outside (the end of a frame or of a
//! [`crate::CpuSimulation::step`], the emitters and sinks, an error) they are put back into their
//! original order.
//!
//! The order is canonical: after each binning the arrays hold the particles by cell (x fastest) and,
//! within a cell, by original index. That is exactly the order in which the unsorted step's bins
//! list them (a stable counting sort by cell of the original order), so every sum the step makes
//! (P2G's per-face sums in bin order; every other pass is per particle or per cell) adds the same
//! terms in the same order, and the sorted step gives the unsorted step's results bit for bit,
//! whatever the order the arrays were in before (a resumed run starts from the original order, an
//! uninterrupted one from the last substep's sorted order: both give the same bits).
//!
//! Within a frame the arrays stay sorted from one substep to the next; the next binning (a stable
//! counting sort of the current slots by cell) then lists each cell's particles by old slot, which is
//! by (old cell, index): each cell's short list is re-sorted by original index (an insertion sort of
//! a few nearly sorted runs) before the arrays are gathered.

use glam::Vec3;
use rayon::prelude::*;

use crate::ParticleBuffers;
use crate::bin::{CellBins, cell_runs};

/// Where each slot's particle came from, and the work arrays of the gathers.
#[derive(Clone, Debug, Default)]
pub struct ParticleOrder {
    /// Original index of the particle in each slot; empty while the arrays are in original order.
    ids: Vec<u32>,
    /// Gather target for the `Vec3` arrays (swapped in).
    spare: Vec<Vec3>,
    /// Gather target for `ids`, and the inverse permutation of [`Self::restore`].
    spare_ids: Vec<u32>,
}

/// `out[s] = src[from[s]]` for every slot, in parallel (each slot is written once: deterministic).
fn gather<T: Copy + Send + Sync>(src: &[T], from: &[u32], out: &mut Vec<T>, fill: T) {
    // Every entry is overwritten: only a length change fills.
    out.resize(from.len(), fill);
    out.par_iter_mut()
        .zip(from.par_iter())
        .with_min_len(4096)
        .for_each(|(o, &f)| *o = src[f as usize]);
}

/// Replaces `v` by its gather through `from`, using `spare` as the target.
fn permute(v: &mut Vec<Vec3>, from: &[u32], spare: &mut Vec<Vec3>) {
    if v.len() != from.len() {
        return;
    }
    gather(v, from, spare, Vec3::ZERO);
    std::mem::swap(v, spare);
}

impl ParticleOrder {
    /// Whether the arrays are currently permuted (not in original order).
    pub fn is_sorted(&self) -> bool {
        !self.ids.is_empty()
    }

    /// Original index of the particle in slot `slot`.
    #[inline]
    pub fn id(&self, slot: usize) -> usize {
        self.ids.get(slot).map_or(slot, |&i| i as usize)
    }

    /// Slot holding original particle `id`, if there is one.
    pub fn slot(&self, id: usize) -> Option<usize> {
        if self.ids.is_empty() {
            return Some(id);
        }
        self.ids.iter().position(|&i| i as usize == id)
    }

    /// Sorts the particles by cell after `bins` was built from their current slots: each cell's list
    /// is put in original-index order (module docs), the particle arrays are gathered into that
    /// order, and `bins` is rewritten to describe the sorted slots (its `indices` become `0..n`;
    /// its `cell_of`, the sort's scratch, is left describing the old slots).
    pub fn sort(&mut self, bins: &mut CellBins, particles: &mut ParticleBuffers) {
        let n = particles.positions.len();
        if n == 0 {
            return;
        }
        if self.is_sorted() {
            // Per cell, by original index. Chunks of whole cells, each sorting its own slots.
            let ids = &self.ids;
            const CELLS_PER_TASK: usize = 2048;
            let tasks = cell_runs(&bins.offsets, CELLS_PER_TASK, &mut bins.indices);
            let offsets = &bins.offsets;
            tasks.into_par_iter().for_each(|(range, slots, base)| {
                for c in range {
                    let a = offsets[c] as usize - base;
                    let b = offsets[c + 1] as usize - base;
                    insertion_sort_by_id(&mut slots[a..b], ids);
                }
            });
            gather(&self.ids, &bins.indices, &mut self.spare_ids, 0);
            std::mem::swap(&mut self.ids, &mut self.spare_ids);
        } else {
            // From original order the stable counting sort already lists each cell by index.
            self.ids.clone_from(&bins.indices);
        }
        let from = &bins.indices;
        permute(&mut particles.positions, from, &mut self.spare);
        permute(&mut particles.velocities, from, &mut self.spare);
        for a in &mut particles.affine {
            permute(a, from, &mut self.spare);
        }
        bins.indices
            .par_iter_mut()
            .enumerate()
            .with_min_len(4096)
            .for_each(|(s, i)| *i = s as u32);
        bins.contiguous = true;
    }

    /// Puts the particle arrays back into original order (nothing when they are in it); `extra`
    /// (one entry per particle, e.g. G2P's cached samples) is permuted with them when its length
    /// matches. Afterwards [`Self::is_sorted`] is false.
    pub fn restore(&mut self, particles: &mut ParticleBuffers, extra: &mut Vec<Vec3>) {
        if !self.is_sorted() {
            return;
        }
        let n = self.ids.len();
        debug_assert_eq!(particles.positions.len(), n);
        // inverse[id] = slot, then gathers.
        // Every entry is overwritten: only a length change fills.
        self.spare_ids.resize(n, 0);
        for (s, &id) in self.ids.iter().enumerate() {
            self.spare_ids[id as usize] = s as u32;
        }
        let from = &self.spare_ids;
        permute(&mut particles.positions, from, &mut self.spare);
        permute(&mut particles.velocities, from, &mut self.spare);
        for a in &mut particles.affine {
            permute(a, from, &mut self.spare);
        }
        permute(extra, from, &mut self.spare);
        self.ids.clear();
    }

    /// Forgets the permutation without moving anything (the arrays were replaced in original
    /// order, e.g. by a restore from a checkpoint).
    pub fn reset(&mut self) {
        self.ids.clear();
    }
}

/// Sorts a cell's slots by original index: the list is a few ascending runs (one per cell the
/// particles came from), so insertion sort is near linear.
#[inline]
fn insertion_sort_by_id(slots: &mut [u32], ids: &[u32]) {
    for i in 1..slots.len() {
        let s = slots[i];
        let key = ids[s as usize];
        let mut j = i;
        while j > 0 && ids[slots[j - 1] as usize] > key {
            slots[j] = slots[j - 1];
            j -= 1;
        }
        slots[j] = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bin::bin_particles;
    use surge_core::Grid;

    /// Positions that move from substep to substep, some across cells.
    fn positions(n: usize, t: u32) -> Vec<Vec3> {
        (0..n)
            .map(|p| {
                let f = |m: usize| {
                    let h = (p * 2654435761 + m * 40503 + t as usize * 97) % 10007;
                    h as f32 / 10007.0
                };
                Vec3::new(f(1) * 1.9, f(2) * 0.9, f(3) * 0.7)
            })
            .collect()
    }

    /// After any number of sorts, with positions changing in between, the bins of the sorted
    /// arrays list the same particles (by original index) in the same order as the bins of the
    /// original order, and `restore` gives back the original arrays exactly.
    #[test]
    fn sorted_bins_list_particles_as_the_original_order_does() {
        let grid = Grid::new([19, 9, 7], 0.1);
        let n = 3000;
        let mut order = ParticleOrder::default();
        let mut particles = ParticleBuffers {
            positions: positions(n, 0),
            velocities: (0..n).map(|p| Vec3::splat(p as f32)).collect(),
            affine: [0, 1, 2].map(|a| (0..n).map(|p| Vec3::splat((p * 3 + a) as f32)).collect()),
        };
        let mut sorted_bins = CellBins::default();
        let mut plain_bins = CellBins::default();
        for t in 0..4 {
            // Move the (sorted) particles to the positions of time t, by original index.
            let target = positions(n, t);
            for s in 0..n {
                particles.positions[s] = target[order.id(s)];
            }
            bin_particles(&grid, &particles.positions, &mut sorted_bins);
            order.sort(&mut sorted_bins, &mut particles);
            bin_particles(&grid, &target, &mut plain_bins);
            assert_eq!(sorted_bins.offsets, plain_bins.offsets);
            for c in 0..grid.cell_count() {
                let ids: Vec<u32> = sorted_bins
                    .cell(c)
                    .iter()
                    .map(|&s| order.id(s as usize) as u32)
                    .collect();
                assert_eq!(ids, plain_bins.cell(c), "cell {c} at t = {t}");
            }
            for s in 0..n {
                let id = order.id(s);
                assert_eq!(particles.positions[s], target[id]);
                assert_eq!(particles.velocities[s], Vec3::splat(id as f32));
                assert_eq!(particles.affine[2][s], Vec3::splat((id * 3 + 2) as f32));
                assert_eq!(order.slot(id), Some(s));
            }
        }
        let mut extra: Vec<Vec3> = (0..n).map(|s| Vec3::splat(order.id(s) as f32)).collect();
        order.restore(&mut particles, &mut extra);
        assert!(!order.is_sorted());
        assert_eq!(particles.positions, positions(n, 3));
        for (p, (v, e)) in particles.velocities.iter().zip(&extra).enumerate() {
            assert_eq!(*v, Vec3::splat(p as f32));
            assert_eq!(*e, Vec3::splat(p as f32));
        }
    }
}
