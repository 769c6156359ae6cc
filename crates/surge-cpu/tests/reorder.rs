//! The sort of the particles by cell (`surge_cpu::reorder`) changes where they sit in memory, never
//! the results: the sorted step gives the unsorted step's frames bit for bit, particle `i` of every
//! frame is still particle `i`, on one thread and two, with every transfer, with obstacles, and
//! with emitters and sinks (which add and remove particles in the original order).

use glam::Vec3;
use surge_core::emitter::{Emitter, Region, Sink};
use surge_core::{FluidBox, Kernel, Obstacle, ObstacleShape, Scene, Transfer};
use surge_cpu::CpuSimulation;

/// A small dam break: 24 × 12 × 8 cells of 1 cm, a column of 6 × 9 × 8 cells, CFL 3 (several
/// substeps a frame, so the arrays stay sorted from substep to substep), the default volume
/// correction on.
fn dam_break() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.24, 0.12, 0.08];
    s.domain.cell_size = 0.01;
    s.time.cfl = 3.0;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.06, 0.09, 0.08],
    }];
    s
}

/// Positions, velocities (and APIC vectors) after each of `frames` frames, with or without the
/// sort, on `threads` rayon threads.
/// Each frame's rows: per particle its position and velocity, then each APIC vector (as a pair of
/// copies); the particle count.
type Frame = (Vec<[Vec3; 2]>, usize);

fn frames(scene: &Scene, frames: u32, sort: bool, threads: usize) -> Vec<Frame> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    pool.install(|| {
        let mut sim = CpuSimulation::new(scene).expect("valid scene");
        sim.set_sort_particles(sort);
        (0..frames)
            .map(|f| {
                sim.advance_frame()
                    .unwrap_or_else(|e| panic!("frame {f}: {e}"));
                let p = sim.particles();
                let mut rows: Vec<[Vec3; 2]> = p
                    .positions
                    .iter()
                    .zip(&p.velocities)
                    .map(|(&x, &v)| [x, v])
                    .collect();
                for a in &p.affine {
                    rows.extend(a.iter().map(|&c| [c, c]));
                }
                (rows, p.positions.len())
            })
            .collect()
    })
}

/// Bit patterns, so that −0.0 and NaN compare as the bytes a frame file would hold.
fn bits(rows: &[[Vec3; 2]]) -> Vec<[u32; 6]> {
    rows.iter()
        .map(|[x, v]| [x.x, x.y, x.z, v.x, v.y, v.z].map(f32::to_bits))
        .collect()
}

fn assert_sort_changes_nothing(scene: &Scene, n_frames: u32) {
    let plain = frames(scene, n_frames, false, 1);
    for threads in [1, 2] {
        let sorted = frames(scene, n_frames, true, threads);
        for (f, ((a, _), (b, _))) in plain.iter().zip(&sorted).enumerate() {
            assert_eq!(
                a.len(),
                b.len(),
                "frame {f}, {threads} threads: particle count"
            );
            let (a, b) = (bits(a), bits(b));
            if let Some(i) = (0..a.len()).find(|&i| a[i] != b[i]) {
                panic!(
                    "frame {}, {threads} threads: row {i} differs: unsorted {:?}, sorted {:?}",
                    f + 1,
                    a[i],
                    b[i]
                );
            }
        }
    }
    // The particles really moved (the comparison is not of a liquid at rest) and stay in order:
    // particle i of the last frame is near particle i of the one before (it moves at most a few
    // cells a frame), which a shuffled order would break.
    let rows = |f: &Frame| f.0[..f.1].to_vec();
    let (first, last) = (rows(&plain[0]), rows(&plain[plain.len() - 1]));
    let moved = first
        .iter()
        .zip(&last)
        .filter(|(a, b)| (a[0] - b[0]).length() > 0.01)
        .count();
    assert!(moved > first.len() / 10, "only {moved} particles moved");
    let cell = scene.domain.cell_size as f32;
    let prev = rows(&plain[plain.len() - 2]);
    let near = prev
        .iter()
        .zip(&last)
        .filter(|(a, b)| (a[0] - b[0]).length() < 3.0 * scene.time.cfl as f32 * cell)
        .count();
    assert!(
        near == last.len().min(prev.len()) || !scene.emitter.is_empty(),
        "{near} of {} particles stayed near their previous position",
        last.len()
    );
}

#[test]
fn sorted_flip_step_gives_the_unsorted_frames_bit_for_bit() {
    assert_sort_changes_nothing(&dam_break(), 6);
}

#[test]
fn sorted_apic_quadratic_step_gives_the_unsorted_frames_bit_for_bit() {
    let mut s = dam_break();
    s.solver.transfer = Transfer::Apic;
    s.solver.kernel = Kernel::Quadratic;
    assert_sort_changes_nothing(&s, 5);
}

#[test]
fn sorted_step_with_an_obstacle_gives_the_unsorted_frames_bit_for_bit() {
    let mut s = dam_break();
    s.obstacles = vec![Obstacle {
        shape: ObstacleShape::Box {
            size: [0.03, 0.04, 0.04],
        },
        center: [0.12, 0.02, 0.04],
        rotation: [0.0, 20.0, 0.0],
        keyframes: vec![],
    }];
    assert_sort_changes_nothing(&s, 6);
}

#[test]
fn sorted_step_with_an_emitter_and_a_sink_gives_the_unsorted_frames_bit_for_bit() {
    let mut s = dam_break();
    s.emitter.push(Emitter {
        region: Region::Box {
            min: [0.15, 0.08, 0.02],
            max: [0.17, 0.10, 0.04],
        },
        velocity: [0.3, -0.8, 0.0],
        start: 0.0,
        stop: None,
    });
    s.sink.push(Sink {
        region: Region::Box {
            min: [0.2, 0.0, 0.0],
            max: [0.24, 0.03, 0.08],
        },
        start: 0.0,
        stop: None,
    });
    s.solver.max_particles = Some(40_000);
    assert_sort_changes_nothing(&s, 8);
}
