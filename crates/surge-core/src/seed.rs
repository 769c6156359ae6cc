//! Initial seeding, shared by both backends: `particles_per_cell` jittered particles in every cell
//! of the scene's liquid boxes (docs/NUMERICS.md, "Seeding").
//!
//! The jitter comes from a counter-based hash of (seed, cell, sample, axis), not a sequential RNG, so
//! the same bits come out in any order, on any thread count and on the GPU. Seeding works one z-layer
//! of cells at a time ([`Seeding::layer`]) and concatenates the layers in order; [`seed_particles`]
//! runs the layers on scoped threads, and the CPU backend runs the same layers on its rayon pool.
//!
//! # The surface band
//! The ghost-fluid free surface and surface tension read the liquid's surface from a level set of
//! the particles near it. Jittered there, a level surface seeds a level set whose zero wanders by
//! about a quarter of a cell from column to column, so the hydrostatic pressure differs between
//! columns and still water starts to move (by centimetres per second at 1 cm cells). So unless
//! `solver.jitter_surface` asks otherwise, the particles of the cells near the free surface sit
//! at their sub-cell centres (the stratified pattern unjittered) and only the deeper ones are
//! jittered, as FLIP codes commonly do. The band ([`surface_band_cells`]) covers every particle
//! that the level sets of the cells next to the surface gather: they lie within one cell of the
//! air and read the cells within one of theirs (the ghost-fluid level set,
//! `surface::GHOST_KERNEL_CELLS`) or, with surface tension, within two
//! (`surface::TENSION_KERNEL_CELLS`); so two cells, or three with surface tension. It is kept that
//! thin because a lattice moves as a lattice: the less of the liquid starts unjittered, the less
//! regular its motion (measured with a band of three cells: in a 4 × 9 × 2-cell column, nearly all
//! of it in the band, the particle count read 12.5 % below the volume after 2 s of sloshing instead
//! of 7.6 % jittered; in the dam break, 10.3 % against 9.7 % after 1 s). A cell is in the band when a cell within that many cells of it
//! in every axis (Chebyshev distance) is open air: inside the domain, its centre outside every
//! liquid box. The walls and the obstacles do not count as air (the liquid's boundary there is not
//! free), except that liquid against an obstacle is unjittered too, which only makes it more
//! regular. A count //! that is not a cube has no sub-cells and stays jittered everywhere.

use glam::Vec3;

use crate::obstacle::PUSH_MARGIN;
use crate::{Grid, ObstacleSet, Scene};

/// Depth of `scene`'s surface band (module docs), in cells: particles of cells within this many
/// cells (per axis) of an air cell are not jittered unless `solver.jitter_surface` is set. Two,
/// or three with surface tension, whose level set gathers a cell further.
pub fn surface_band_cells(scene: &Scene) -> usize {
    if scene.physics.surface_tension > 0.0 {
        3
    } else {
        2
    }
}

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
    /// Per cell, whether its particles sit at their sub-cell centres (the surface band, module
    /// docs); empty when every particle is jittered.
    unjittered: Vec<bool>,
}

impl Seeding {
    /// The seeding of `scene`'s liquid boxes (the scene is assumed valid).
    pub fn new(scene: &Scene) -> Self {
        let dx = scene.domain.cell_size;
        let ppc = scene.solver.particles_per_cell;
        let m = (f64::from(ppc).cbrt().round() as u32).max(1);
        let stratified = m * m * m == ppc;
        let grid = scene.grid();
        let boxes: Vec<([f64; 3], [f64; 3])> = scene.fluid.iter().map(|b| (b.min, b.max)).collect();
        let unjittered = if stratified && !scene.solver.jitter_surface {
            surface_band(&grid, dx, &boxes, surface_band_cells(scene))
        } else {
            Vec::new()
        };
        Self {
            grid,
            dx,
            ppc,
            m,
            stratified,
            seed: scene.solver.seed,
            boxes,
            solids: (!scene.obstacles.is_empty()).then(|| ObstacleSet::new(&scene.obstacles, dx)),
            unjittered,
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
    /// that count is a cube, e.g. 2×2×2 for 8, else uniformly jittered in the cell; at the sub-cell
    /// centre in the surface band, module docs); a candidate is kept when it lies inside any box
    /// and clear of the obstacles.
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
                let centred = self.unjittered.get(index as usize) == Some(&true);
                for s in 0..ppc {
                    let p: [f64; 3] = std::array::from_fn(|a| {
                        // Kept 1 % off the sub-cell faces so that f32 rounding of the position
                        // never moves a particle into the neighbouring cell.
                        let r = if centred {
                            0.5
                        } else {
                            0.01 + 0.98 * f64::from(jitter(self.seed, index, s, a as u32))
                        };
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

/// Per cell of `grid` (edge `dx`), whether it lies in the surface band of the liquid `boxes`
/// (module docs): within `b` cells, per axis, of a cell inside the domain whose centre lies
/// outside every box. A separable dilation of the air cells, one axis at a time.
fn surface_band(grid: &Grid, dx: f64, boxes: &[([f64; 3], [f64; 3])], b: usize) -> Vec<bool> {
    let [nx, ny, nz] = grid.dims;
    let mut band: Vec<bool> = (0..grid.cell_count())
        .map(|c| {
            let q = grid.cell_coords(c);
            let x: [f64; 3] = std::array::from_fn(|a| (q[a] as f64 + 0.5) * dx);
            !boxes
                .iter()
                .any(|(lo, hi)| (0..3).all(|a| x[a] >= lo[a] && x[a] < hi[a]))
        })
        .collect();
    let mut line = Vec::new();
    for (len, stride) in [(nx, 1), (ny, nx), (nz, nx * ny)] {
        for start in 0..grid.cell_count() {
            // Each line along `axis` once, from the cell whose coordinate on it is 0.
            if (start / stride) % len != 0 {
                continue;
            }
            line.clear();
            line.extend((0..len).map(|n| band[start + n * stride]));
            for n in 0..len {
                let near = line[n.saturating_sub(b)..(n + b + 1).min(len)]
                    .iter()
                    .any(|&a| a);
                band[start + n * stride] = near;
            }
        }
    }
    band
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

    /// The surface band of the dam break's column (25 × 30 × 20 cells against the walls at
    /// x = 0, y = 0 and both z walls): cells within two of the column's top or its +x side (three
    /// with surface tension) sit on the sub-cell lattice, deeper ones are jittered; with
    /// `jitter_surface` every one is.
    #[test]
    fn the_surface_band_is_seeded_on_the_lattice() {
        for tension in [0.0, 0.07] {
            let mut scene = Scene::dam_break();
            scene.physics.surface_tension = tension;
            band_on_lattice(&mut scene);
        }
    }

    fn band_on_lattice(scene: &mut Scene) {
        let b = surface_band_cells(scene);
        let grid = scene.grid();
        let dx = grid.dx;
        let on_lattice = |x: &Vec3| {
            [x.x, x.y, x.z]
                .iter()
                .all(|&q| ((q / dx * 2.0).fract() - 0.5).abs() < 1e-3)
        };
        let sorted = |p: &[Vec3]| {
            let (mut band, mut deep) = (0, 0);
            for x in p {
                let [i, j, _] = [x.x, x.y, x.z].map(|q| (q / dx) as usize);
                let in_band = i + b >= 25 || j + b >= 30;
                match (in_band, on_lattice(x)) {
                    (true, true) => band += 1,
                    (false, false) => deep += 1,
                    (b, l) => panic!("particle {x} in band {b}, on the lattice {l}"),
                }
            }
            (band, deep)
        };
        let (band, deep) = sorted(&seed_particles(scene));
        assert_eq!(deep, (25 - b) * (30 - b) * 20 * 8);
        assert_eq!(band + deep, 25 * 30 * 20 * 8);
        scene.solver.jitter_surface = true;
        assert!(seed_particles(scene).iter().all(|x| !on_lattice(x)));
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
