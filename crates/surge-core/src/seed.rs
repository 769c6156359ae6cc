//! Initial seeding, shared by both backends: `particles_per_cell` jittered particles in every cell
//! of the scene's liquid boxes (docs/NUMERICS.md, "Seeding").
//!
//! The jitter comes from a counter-based hash of (seed, cell, sample, axis), not a sequential RNG, so
//! the same bits come out in any order, on any thread count and on the GPU. Seeding works one z-layer
//! of cells at a time ([`Seeding::layer`]) and concatenates the layers in order; [`seed_particles`]
//! runs the layers on scoped threads, and the CPU backend runs the same layers on its rayon pool.

use glam::Vec3;

use crate::obstacle::PUSH_MARGIN;
use crate::{Grid, ObstacleSet, Scene};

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

/// Whether seeding may put a particle at `x` at time 0: clear of every solid of `set` by the
/// particle constraint's margin ([`PUSH_MARGIN`] cells of edge `dx`).
pub fn seed_clear(set: &ObstacleSet, dx: f32, x: Vec3) -> bool {
    set.state(0.0, 0.0).phi(x) >= PUSH_MARGIN * dx
}

/// The seeding of one scene, ready to produce its z-layers of cells in any order and on any
/// thread ([`Self::layer`]); the particles are the layers concatenated in order.
#[derive(Debug)]
pub struct Seeding {
    grid: Grid,
    dx: f64,
    ppc: u32,
    /// Sub-cells per axis when `ppc` is a cube (else the samples are jittered in the whole cell).
    m: u32,
    stratified: bool,
    seed: u64,
    /// The liquid boxes, world metres (`[min, max)`).
    boxes: Vec<([f64; 3], [f64; 3])>,
    /// The obstacles at time 0, when the scene has any.
    solids: Option<ObstacleSet>,
}

impl Seeding {
    /// The seeding of `scene`'s liquid boxes (the scene is assumed valid).
    pub fn new(scene: &Scene) -> Self {
        let dx = scene.domain.cell_size;
        let ppc = scene.solver.particles_per_cell;
        let m = (f64::from(ppc).cbrt().round() as u32).max(1);
        Self {
            grid: scene.grid(),
            dx,
            ppc,
            m,
            stratified: m * m * m == ppc,
            seed: scene.solver.seed,
            boxes: scene.fluid.iter().map(|b| (b.min, b.max)).collect(),
            solids: (!scene.obstacles.is_empty()).then(|| ObstacleSet::new(&scene.obstacles, dx)),
        }
    }

    /// Number of z-layers of cells (the valid arguments of [`Self::layer`] are `0..layers()`).
    pub fn layers(&self) -> usize {
        self.grid.dims[2]
    }

    /// Whether the world point `p` lies inside any liquid box.
    fn inside(&self, p: [f64; 3]) -> bool {
        self.boxes
            .iter()
            .any(|(lo, hi)| (0..3).all(|a| p[a] >= lo[a] && p[a] < hi[a]))
    }

    /// Whether `x` is clear of the obstacles (or the scene has none). Candidates inside an
    /// obstacle, or within the push-out margin of one, are dropped.
    fn clear(&self, x: Vec3) -> bool {
        self.solids
            .as_ref()
            .is_none_or(|s| seed_clear(s, self.grid.dx, x))
    }

    /// The particles of cell layer `k`, in cell order (x fastest) and sample order within a cell.
    /// Each cell that overlaps a box gets `particles_per_cell` candidates (one per sub-cell when
    /// that count is a cube, e.g. 2×2×2 for 8, else uniformly jittered in the cell); a candidate
    /// is kept when it lies inside any box and clear of the obstacles.
    pub fn layer(&self, k: usize) -> Vec<Vec3> {
        let [nx, ny, _] = self.grid.dims;
        let (dx, ppc, m) = (self.dx, self.ppc, self.m);
        let mut out = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let cell = [i, j, k];
                let overlaps = self.boxes.iter().any(|(lo, hi)| {
                    (0..3).all(|a| {
                        let c0 = cell[a] as f64 * dx;
                        c0 < hi[a] && c0 + dx > lo[a]
                    })
                });
                if !overlaps {
                    continue;
                }
                let index = self.grid.cell_index(i, j, k) as u64;
                for s in 0..ppc {
                    let p: [f64; 3] = std::array::from_fn(|a| {
                        // Kept 1 % off the sub-cell faces so that f32 rounding of the position
                        // never moves a particle into the neighbouring cell.
                        let r = 0.01 + 0.98 * f64::from(jitter(self.seed, index, s, a as u32));
                        let frac = if self.stratified {
                            let sub = [s % m, (s / m) % m, s / (m * m)][a];
                            (f64::from(sub) + r) / f64::from(m)
                        } else {
                            r
                        };
                        (cell[a] as f64 + frac) * dx
                    });
                    let x = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
                    if self.inside(p) && self.clear(x) {
                        out.push(x);
                    }
                }
            }
        }
        out
    }
}

/// Seeds the scene's liquid boxes ([`Seeding::layer`] for every z-layer, concatenated in order):
/// particles come out in cell order (x fastest), at rest. The layers run on scoped threads, one
/// contiguous block of layers per available core, so the output does not depend on the thread
/// count.
pub fn seed_particles(scene: &Scene) -> Vec<Vec3> {
    let seeding = Seeding::new(scene);
    let layers = seeding.layers();
    let threads = std::thread::available_parallelism()
        .map_or(1, usize::from)
        .clamp(1, layers.max(1));
    if threads == 1 {
        return (0..layers).flat_map(|k| seeding.layer(k)).collect();
    }
    let per = layers.div_ceil(threads);
    let blocks: Vec<Vec<Vec3>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..layers)
            .step_by(per)
            .map(|first| {
                let seeding = &seeding;
                s.spawn(move || {
                    (first..(first + per).min(layers))
                        .flat_map(|k| seeding.layer(k))
                        .collect::<Vec<Vec3>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a seeding thread panicked"))
            .collect()
    });
    blocks.concat()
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
            let c = [x.x, x.y, x.z].map(|q| (q / grid.dx) as usize);
            count[grid.cell_index(c[0], c[1], c[2])] += 1;
        }
        assert!(count.iter().all(|&c| c == 0 || c == 8));
    }

    #[test]
    fn threads_give_the_serial_layers() {
        let scene = Scene::dam_break();
        let seeding = Seeding::new(&scene);
        let serial: Vec<Vec3> = (0..seeding.layers())
            .flat_map(|k| seeding.layer(k))
            .collect();
        let threaded = seed_particles(&scene);
        assert_eq!(
            serial
                .iter()
                .map(|x| x.to_array().map(f32::to_bits))
                .collect::<Vec<_>>(),
            threaded
                .iter()
                .map(|x| x.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        );
    }
}
