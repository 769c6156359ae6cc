//! Initial seeding on the CPU backend's thread pool. The seeding itself (the jittered lattice, the
//! counter-based hash, the obstacle clearance) is [`surge_core::seed`], shared with the GPU backend;
//! this module runs its z-layers on the current rayon pool, with the same bits on any thread count.

use glam::Vec3;
use rayon::prelude::*;
use surge_core::Scene;
pub use surge_core::seed::{Seeding, jitter, seed_clear, splitmix64};

/// [`surge_core::seed::seed_particles`] with one z-layer per rayon task: the layers are
/// concatenated in order, so the output is that of the core function, bit for bit.
pub fn seed_particles(scene: &Scene) -> Vec<Vec3> {
    let seeding = Seeding::new(scene);
    let layers: Vec<Vec<Vec3>> = (0..seeding.layers())
        .into_par_iter()
        .map(|k| seeding.layer(k))
        .collect();
    layers.concat()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rayon pool's seeding is the core's, bit for bit (the core tests what the seeding is).
    #[test]
    fn the_pool_gives_the_core_seeding() {
        let mut scene = Scene::dam_break();
        // A ball in the liquid, so the clearance test runs too.
        scene.obstacles = vec![surge_core::Obstacle {
            shape: surge_core::ObstacleShape::Sphere { radius: 0.1 },
            center: [0.12, 0.15, 0.1],
            rotation: [0.0; 3],
            keyframes: vec![],
        }];
        let bits = |p: &[Vec3]| -> Vec<[u32; 3]> {
            p.iter().map(|x| x.to_array().map(f32::to_bits)).collect()
        };
        let core = surge_core::seed::seed_particles(&scene);
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let cpu = pool.install(|| seed_particles(&scene));
            assert_eq!(bits(&cpu), bits(&core), "{threads} threads");
        }
    }
}
