//! Initial seeding: `particles_per_cell` jittered particles in every cell of the scene's liquid boxes
//! (docs/NUMERICS.md, "Seeding").
//!
//! The jitter comes from a counter-based hash of (seed, cell, sample, axis), not a sequential RNG, so
//! the same bits come out in any order, on any thread count and on the GPU.

use glam::Vec3;
use rayon::prelude::*;
use surge_core::Scene;

/// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mix.
#[inline]
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in [0, 1) from (seed, cell, sample, axis), 24 bits of it.
#[inline]
pub fn jitter(seed: u64, cell: u64, sample: u32, axis: u32) -> f32 {
    let h = splitmix64(
        splitmix64(seed ^ splitmix64(cell)) ^ (u64::from(sample) << 2 | u64::from(axis)),
    );
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Seeds the scene's liquid boxes. Each cell that overlaps a box gets `particles_per_cell` candidates
/// (one per sub-cell when that count is a cube, e.g. 2×2×2 for 8, else uniformly jittered in the cell);
/// a candidate is kept when it lies inside any box, so boxes need not be cell-aligned and overlaps are
/// not filled twice. Particles come out in cell order (x fastest), at rest.
pub fn seed_particles(scene: &Scene) -> Vec<Vec3> {
    let grid = scene.grid();
    let dx = scene.domain.cell_size;
    let ppc = scene.solver.particles_per_cell;
    let m = (f64::from(ppc).cbrt().round() as u32).max(1);
    let stratified = m * m * m == ppc;
    let boxes: Vec<([f64; 3], [f64; 3])> = scene.fluid.iter().map(|b| (b.min, b.max)).collect();
    let inside = |p: [f64; 3]| {
        boxes
            .iter()
            .any(|(lo, hi)| (0..3).all(|a| p[a] >= lo[a] && p[a] < hi[a]))
    };
    // Candidates inside an obstacle (or within the push-out margin of one) are dropped.
    let solids =
        (!scene.obstacles.is_empty()).then(|| surge_core::ObstacleSet::new(&scene.obstacles, dx));
    let clear = |x: Vec3| {
        solids
            .as_ref()
            .is_none_or(|s| crate::solid::SolidField::seed_clear(s, grid.dx, x))
    };
    let [nx, ny, nz] = grid.dims;
    // One z-slab per task; slabs are concatenated in order, so the output is thread-count independent.
    let slabs: Vec<Vec<Vec3>> = (0..nz)
        .into_par_iter()
        .map(|k| {
            let mut out = Vec::new();
            for j in 0..ny {
                for i in 0..nx {
                    let cell = [i, j, k];
                    let overlaps = boxes.iter().any(|(lo, hi)| {
                        (0..3).all(|a| {
                            let c0 = cell[a] as f64 * dx;
                            c0 < hi[a] && c0 + dx > lo[a]
                        })
                    });
                    if !overlaps {
                        continue;
                    }
                    let index = grid.cell_index(i, j, k) as u64;
                    for s in 0..ppc {
                        let p: [f64; 3] = std::array::from_fn(|a| {
                            // Kept 1 % off the sub-cell faces so that f32 rounding of the position
                            // never moves a particle into the neighbouring cell.
                            let r = 0.01
                                + 0.98 * f64::from(jitter(scene.solver.seed, index, s, a as u32));
                            let frac = if stratified {
                                let sub = [s % m, (s / m) % m, s / (m * m)][a];
                                (f64::from(sub) + r) / f64::from(m)
                            } else {
                                r
                            };
                            (cell[a] as f64 + frac) * dx
                        });
                        let x = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
                        if inside(p) && clear(x) {
                            out.push(x);
                        }
                    }
                }
            }
            out
        })
        .collect();
    slabs.concat()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aligned_boxes_get_exactly_ppc_per_cell() {
        let scene = Scene::dam_break();
        let p = seed_particles(&scene);
        // 25 × 30 × 20 cells of liquid at 8 per cell.
        assert_eq!(p.len(), 25 * 30 * 20 * 8);
        let again = seed_particles(&scene);
        assert_eq!(p, again);
        let grid = scene.grid();
        let mut count = vec![0u32; grid.cell_count()];
        for x in &p {
            count[crate::bin::cell_of(&grid, *x)] += 1;
        }
        assert!(count.iter().all(|&c| c == 0 || c == 8));
    }
}
