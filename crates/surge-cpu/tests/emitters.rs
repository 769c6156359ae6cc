//! Emitters, sinks and the particle capacity on the CPU backend: the emitted volume against the
//! rate × time of its definition, exact independence from the substep split and the thread count,
//! sinks removing exactly the particles inside them, and the typed error when the capacity is full.

use glam::Vec3;
use surge_core::emitter::{Emitter, Region, Sink};
use surge_core::{FluidBox, Scene, Transfer};
use surge_cpu::emit::{apply_sinks, emit_batch, inside};
use surge_cpu::{CpuError, CpuSimulation, ParticleBuffers};

/// A 0.32 × 0.16 × 0.16 m box of 1 cm cells, no liquid, no emitters yet.
fn empty_tank() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.32, 0.16, 0.16];
    s.domain.cell_size = 0.01;
    s.fluid.clear();
    s
}

/// Particles emitter 0 adds over `(0, end]` split at `cuts` (ascending, inside `(0, end)`).
fn emitted(scene: &Scene, cuts: &[f64], end: f64) -> (Vec<Vec3>, Vec<(f64, f64, usize)>) {
    let mut times = vec![0.0];
    times.extend_from_slice(cuts);
    times.push(end);
    let (mut x, mut v) = (Vec::new(), Vec::new());
    let mut batches = Vec::new();
    for w in times.windows(2) {
        let n = emit_batch(scene, 0, w[0], w[1], &mut x, &mut v);
        batches.push((w[0], w[1], n));
    }
    assert!(
        v.iter()
            .all(|&u| u == Vec3::from_array(scene.emitter[0].velocity.map(|c| c as f32)))
    );
    (x, batches)
}

/// Substep boundaries of uneven length (0.3 to 1.7 × 1/240 s), as frames with varying n give.
fn uneven_cuts(end: f64) -> Vec<f64> {
    let mut cuts = Vec::new();
    let mut t = 0.0;
    let mut n = 0u32;
    loop {
        t += (0.3 + 1.4 * f64::from(n * 7 % 11) / 10.0) / 240.0;
        n += 1;
        if t >= end {
            return cuts;
        }
        cuts.push(t);
    }
}

fn check_volume(scene: &Scene, start: f64, stop: f64, end: f64) {
    let e = &scene.emitter[0];
    let dx = scene.domain.cell_size;
    let per_particle = dx * dx * dx / f64::from(scene.solver.particles_per_cell);
    let cuts = uneven_cuts(end);
    let (x, batches) = emitted(scene, &cuts, end);
    let volume = x.len() as f64 * per_particle;
    let want = e.volume_rate() * (stop - start);
    eprintln!("emitted / (rate × time) = {:.5}", volume / want);
    assert!(
        (volume / want - 1.0).abs() < 0.02,
        "emitted {volume:.4e} m³ ({} particles), rate × time {want:.4e} m³",
        x.len()
    );
    // The default capacity's bound holds.
    let bound = e.capacity_bound(dx, scene.solver.particles_per_cell, end);
    assert!(x.len() as f64 <= bound, "{} > {bound}", x.len());
    // Nothing outside the active window.
    for &(t0, t1, n) in &batches {
        if t1 <= start || t0 >= stop {
            assert_eq!(n, 0, "batch ({t0}, {t1}] outside ({start}, {stop}]");
        }
    }
    // Every lattice point enters once: the split of time into substeps changes nothing.
    let (whole, _) = emitted(scene, &[], end);
    assert_eq!(whole.len(), x.len(), "one batch against {}", batches.len());
    let (halves, _) = emitted(scene, &[0.5 * (start + stop)], end);
    assert_eq!(halves.len(), x.len());
}

#[test]
fn box_emitter_volume_is_rate_times_time() {
    let mut s = empty_tank();
    let (start, stop) = (0.05, 0.35);
    s.emitter.push(Emitter {
        region: Region::Box {
            min: [0.02, 0.04, 0.05],
            max: [0.06, 0.10, 0.11],
        },
        // Oblique: the shadow is 0.06 × 0.06 across x and 0.04 × 0.06 across z.
        velocity: [0.7, 0.0, 0.2],
        start,
        stop: Some(stop),
    });
    let q = 0.06 * 0.06 * 0.7 + 0.04 * 0.06 * 0.2;
    assert!((s.emitter[0].volume_rate() - q).abs() < 1e-12);
    check_volume(&s, start, stop, 0.5);
}

#[test]
fn sphere_emitter_volume_is_rate_times_time() {
    let mut s = empty_tank();
    let (start, stop) = (0.1, 0.3);
    s.emitter.push(Emitter {
        region: Region::Sphere {
            center: [0.16, 0.1, 0.08],
            radius: 0.04,
        },
        velocity: [0.3, -1.5, 0.0],
        start,
        stop: Some(stop),
    });
    check_volume(&s, start, stop, 0.4);
    // A count that is not a cube jitters uniformly in the cell: the rate holds too.
    s.solver.particles_per_cell = 5;
    check_volume(&s, start, stop, 0.4);
}

/// A small tank with a layer of water, a faucet and a drain, or just the faucet when `water` is
/// false.
fn faucet(water: bool, transfer: Transfer) -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.16, 0.12, 0.06];
    s.domain.cell_size = 0.01;
    s.time.fps = 30.0;
    s.time.frames = 3;
    s.solver.transfer = transfer;
    s.fluid = if water {
        vec![FluidBox {
            min: [0.0; 3],
            max: [0.16, 0.03, 0.06],
        }]
    } else {
        Vec::new()
    };
    s.emitter.push(Emitter {
        region: Region::Box {
            min: [0.02, 0.09, 0.02],
            max: [0.04, 0.11, 0.04],
        },
        velocity: [0.2, -1.0, 0.0],
        start: 0.0,
        stop: None,
    });
    s.sink.push(Sink {
        region: Region::Box {
            min: [0.12, 0.0, 0.0],
            max: [0.16, 0.02, 0.06],
        },
        start: 0.0,
        stop: None,
    });
    s
}

fn run_frames(scene: &Scene, frames: u32) -> (Vec<Vec3>, Vec<Vec3>, Vec<surge_core::FrameStats>) {
    let mut sim = CpuSimulation::new(scene).expect("valid scene");
    let stats = (0..frames)
        .map(|_| sim.advance_frame().expect("frame"))
        .collect();
    (sim.positions().to_vec(), sim.velocities().to_vec(), stats)
}

#[test]
fn emission_and_sinks_are_deterministic_and_thread_count_independent() {
    let scene = faucet(true, Transfer::Apic);
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("pool")
    };
    let one = pool(1).install(|| run_frames(&scene, 2));
    let two = pool(2).install(|| run_frames(&scene, 2));
    let again = pool(2).install(|| run_frames(&scene, 2));
    let bits = |r: &(Vec<Vec3>, Vec<Vec3>, _)| -> Vec<u32> {
        r.0.iter()
            .chain(&r.1)
            .flat_map(|v| v.to_array().map(f32::to_bits))
            .collect()
    };
    assert!(one.2.iter().map(|s| s.particles_emitted).sum::<u64>() > 0);
    assert!(one.2.iter().map(|s| s.particles_removed).sum::<u64>() > 0);
    assert_eq!(bits(&one), bits(&two));
    assert_eq!(bits(&two), bits(&again));
}

#[test]
fn frame_counts_balance_and_sinks_leave_nothing_inside() {
    for water in [true, false] {
        let scene = faucet(water, Transfer::Flip);
        let mut sim = CpuSimulation::new(&scene).expect("valid scene");
        let mut count = sim.positions().len() as u64;
        let (mut emitted, mut removed) = (0, 0);
        for _ in 0..scene.time.frames {
            let s = sim.advance_frame().expect("frame");
            assert_eq!(
                s.particles,
                count + s.particles_emitted - s.particles_removed
            );
            assert_eq!(s.particles, sim.positions().len() as u64);
            count = s.particles;
            emitted += s.particles_emitted;
            removed += s.particles_removed;
            // The sink ran at the end of the frame's last substep; the faucet is far from it.
            let sink = &scene.sink[0].region;
            assert!(!sim.positions().iter().any(|&x| inside(sink, x)));
            assert!(sim.velocities().iter().all(|v| v.is_finite()));
        }
        assert!(emitted > 0, "water {water}");
        assert_eq!(removed > 0, water, "only the water layer reaches the drain");
        assert!(count <= sim.max_particles());
    }
}

#[test]
fn sinks_remove_only_the_particles_inside_and_keep_the_order() {
    let mut scene = faucet(true, Transfer::Apic);
    scene.sink.push(Sink {
        region: Region::Sphere {
            center: [0.05, 0.02, 0.03],
            radius: 0.015,
        },
        start: 0.0,
        stop: None,
    });
    // A sink that is closed in the substep removes nothing.
    scene.sink.push(Sink {
        region: Region::Box {
            min: [0.0; 3],
            max: [0.16, 0.12, 0.06],
        },
        start: 1.0,
        stop: None,
    });
    let sim = CpuSimulation::new(&scene).expect("valid scene");
    let before = sim.positions().to_vec();
    let mut p = ParticleBuffers {
        positions: before.clone(),
        velocities: before.iter().map(|x| *x * 2.0).collect(),
        affine: [1.0, 3.0, 5.0].map(|f| before.iter().map(|x| *x * f).collect()),
    };
    let removed = apply_sinks(&scene, 0.0, 0.01, &mut p);
    let expect: Vec<Vec3> = before
        .iter()
        .copied()
        .filter(|&x| !scene.sink[..2].iter().any(|s| inside(&s.region, x)))
        .collect();
    assert!(removed > 0 && !expect.is_empty());
    assert_eq!(removed, before.len() - expect.len());
    assert_eq!(p.positions, expect);
    assert_eq!(
        p.velocities,
        expect.iter().map(|x| *x * 2.0).collect::<Vec<_>>()
    );
    for (a, f) in p.affine.iter().zip([1.0, 3.0, 5.0]) {
        assert_eq!(*a, expect.iter().map(|x| *x * f).collect::<Vec<_>>());
    }
}

#[test]
fn a_full_capacity_is_a_typed_error() {
    let mut scene = faucet(true, Transfer::Flip);
    scene.sink.clear();
    let initial = CpuSimulation::new(&scene).expect("valid").positions().len() as u64;
    scene.solver.max_particles = Some(initial + 10);
    let mut sim = CpuSimulation::new(&scene).expect("valid scene");
    match sim.advance_frame() {
        Err(CpuError::ParticlesFull {
            max,
            frame,
            time,
            needed,
        }) => {
            assert_eq!((max, frame), (initial + 10, 1));
            assert!(needed > max && time > 0.0 && time <= 1.0 / 30.0 + 1e-12);
            let msg = CpuError::ParticlesFull {
                max,
                frame,
                time,
                needed,
            }
            .to_string();
            assert!(
                msg.contains("solver.max_particles") && msg.contains(&max.to_string()),
                "{msg}"
            );
        }
        other => panic!("expected ParticlesFull, got {other:?}"),
    }
    scene.solver.max_particles = Some(initial - 1);
    match CpuSimulation::new(&scene) {
        Err(CpuError::InvalidScene(m)) => assert!(m.contains("solver.max_particles"), "{m}"),
        other => panic!("expected InvalidScene, got {:?}", other.map(|_| ())),
    }
}
