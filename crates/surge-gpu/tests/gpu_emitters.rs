//! Emitters and sinks on the GPU backend (`passes::emit`): the emitted volume against rate × time,
//! sinks removing exactly the particles inside them (in order), agreement with the CPU backend
//! frame by frame (counts exactly, particles one by one), and the typed error of a full capacity.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_emitters`.

use glam::Vec3;
use surge_core::emitter::{Emitter, Region, Sink};
use surge_core::{FluidBox, Scene, Transfer};
use surge_cpu::CpuSimulation;
use surge_cpu::emit::inside;
use surge_gpu::testing::test_context;
use surge_gpu::{GpuError, GpuSimulation};

/// A 0.16 × 0.12 × 0.06 m tank of 1 cm cells at 30 fps, no liquid.
fn tank() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.16, 0.12, 0.06];
    s.domain.cell_size = 0.01;
    s.time.fps = 30.0;
    s.time.frames = 3;
    s.fluid.clear();
    s
}

/// The tank with a 3 cm layer of water, a faucet and a drain (as the CPU's emitter tests).
fn faucet(transfer: Transfer) -> Scene {
    let mut s = tank();
    s.solver.transfer = transfer;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.16, 0.03, 0.06],
    }];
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

/// Emitted volume over three frames (0.1 s) on the GPU: within 2 % of Q·T, every emitted particle
/// live on the GPU (its count, its read-back particles), the CPU's count frame by frame.
#[test]
fn gpu_emitted_volume_is_rate_times_time_box_and_sphere() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let regions = [
        (
            Region::Box {
                min: [0.04, 0.06, 0.01],
                max: [0.08, 0.10, 0.05],
            },
            [0.3, -1.0, 0.0],
        ),
        (
            Region::Sphere {
                center: [0.08, 0.08, 0.03],
                radius: 0.025,
            },
            [0.0, -1.2, 0.4],
        ),
    ];
    for (region, velocity) in regions {
        let mut s = tank();
        s.emitter.push(Emitter {
            region,
            velocity,
            start: 0.0,
            stop: None,
        });
        let mut gpu = GpuSimulation::new(device, queue, &s).expect("GPU runs emitters");
        let mut cpu = CpuSimulation::new(&s).expect("valid scene");
        let mut emitted = 0;
        for frame in 1..=3 {
            let g = gpu.frame(device, queue, None).expect("GPU stable");
            let c = cpu.advance_frame().expect("CPU stable");
            assert_eq!(g.particles_emitted, c.particles_emitted, "frame {frame}");
            assert_eq!(g.particles, c.particles, "frame {frame}");
            emitted += g.particles_emitted;
            assert_eq!(g.particles, emitted, "frame {frame}: nothing removes");
        }
        let (x, _) = gpu.read_particles(device, queue).expect("readback");
        assert_eq!(x.len() as u64, emitted);
        let dx = s.domain.cell_size;
        let volume = emitted as f64 * dx * dx * dx / f64::from(s.solver.particles_per_cell);
        let want = s.emitter[0].volume_rate() * 0.1;
        eprintln!(
            "{:?}: emitted / (rate × time) = {:.5}",
            s.emitter[0].region,
            volume / want
        );
        assert!(
            (volume / want - 1.0).abs() < 0.02,
            "emitted {volume:.4e} m³ ({emitted} particles), rate × time {want:.4e} m³"
        );
    }
}

/// Water at rest without gravity, a box and a sphere sink inside it: after one frame exactly the
/// particles that were inside are gone, the others kept in order where they were.
#[test]
fn gpu_sinks_remove_only_the_particles_inside_and_keep_the_order() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut s = tank();
    s.physics.gravity = [0.0; 3];
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.16, 0.06, 0.06],
    }];
    let sinks = [
        Region::Box {
            min: [0.013, 0.017, 0.021],
            max: [0.047, 0.043, 0.039],
        },
        Region::Sphere {
            center: [0.11, 0.03, 0.03],
            radius: 0.0173,
        },
    ];
    for region in &sinks {
        s.sink.push(Sink {
            region: region.clone(),
            start: 0.0,
            stop: None,
        });
    }
    let mut gpu = GpuSimulation::new(device, queue, &s).expect("GPU runs sinks");
    let (x0, _) = gpu.read_particles(device, queue).expect("readback");
    let kept: Vec<Vec3> = x0
        .iter()
        .copied()
        .filter(|&x| !sinks.iter().any(|r| inside(r, x)))
        .collect();
    assert!(kept.len() + 100 < x0.len(), "the sinks hold particles");
    let stats = gpu.frame(device, queue, None).expect("GPU stable");
    let (x1, _) = gpu.read_particles(device, queue).expect("readback");
    assert_eq!(stats.particles_removed, (x0.len() - kept.len()) as u64);
    assert_eq!(stats.particles, kept.len() as u64);
    assert_eq!(x1.len(), kept.len());
    let worst = x1
        .iter()
        .zip(&kept)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0f32, f32::max);
    // At rest: the survivors stay put (the spurious speed of liquid at rest is below 1e-5 m/s).
    assert!(
        worst < 1e-6,
        "a survivor moved {worst} m (or the order changed)"
    );
    assert!(!x1.iter().any(|&x| sinks.iter().any(|r| inside(r, x))));
}

/// The faucet with its drain, three frames, on both backends: the same emitted, removed and live
/// counts at every frame, and particle i of the GPU's frame is particle i of the CPU's, within a
/// fraction of a cell (the backends' float round-off differs; FLIP and APIC alike); two GPU runs
/// give the same bits.
#[test]
fn gpu_faucet_agrees_with_cpu_particle_by_particle() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    for transfer in [Transfer::Flip, Transfer::Apic] {
        let s = faucet(transfer);
        let mut gpu = GpuSimulation::new(device, queue, &s).expect("GPU runs the faucet");
        // A second GPU run in lockstep: the same frames to the bit (determinism).
        let mut again = GpuSimulation::new(device, queue, &s).expect("GPU runs the faucet");
        let mut cpu = CpuSimulation::new(&s).expect("valid scene");
        for frame in 1..=3 {
            let g = gpu.frame(device, queue, None).expect("GPU stable");
            again.frame(device, queue, None).expect("GPU stable");
            let bits = |sim: &GpuSimulation| -> Vec<u32> {
                let (x, v) = sim.read_particles(device, queue).expect("readback");
                x.iter()
                    .chain(&v)
                    .flat_map(|a| a.to_array().map(f32::to_bits))
                    .collect()
            };
            assert_eq!(
                bits(&gpu),
                bits(&again),
                "{transfer:?} frame {frame}: GPU runs differ"
            );
            let c = cpu.advance_frame().expect("CPU stable");
            assert_eq!(g.substeps, c.substeps, "{transfer:?} frame {frame}");
            assert_eq!(
                (g.particles, g.particles_emitted, g.particles_removed),
                (c.particles, c.particles_emitted, c.particles_removed),
                "{transfer:?} frame {frame}: particles, emitted, removed"
            );
            let (x, _) = gpu.read_particles(device, queue).expect("readback");
            assert_eq!(x.len(), cpu.positions().len());
            let worst = x
                .iter()
                .zip(cpu.positions())
                .map(|(a, b)| (*a - *b).abs().max_element())
                .fold(0.0f32, f32::max);
            eprintln!(
                "{transfer:?} frame {frame}: {} particles (+{} −{}), worst |x_gpu − x_cpu| {worst:.2e} m",
                g.particles, g.particles_emitted, g.particles_removed
            );
            assert!(
                worst < 0.1 * s.domain.cell_size as f32,
                "{transfer:?} frame {frame}: a particle differs by {worst} m"
            );
        }
        assert!(cpu.positions().len() as u64 > 0);
    }
}

/// A capacity the faucet fills in its first frame: the GPU fails with the CPU's typed error (the
/// same capacity, frame, time and count needed).
#[test]
fn gpu_full_capacity_is_the_cpus_typed_error() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut s = faucet(Transfer::Flip);
    s.sink.clear();
    let seeded = CpuSimulation::new(&s)
        .expect("valid scene")
        .positions()
        .len() as u64;
    s.solver.max_particles = Some(seeded + 40);
    let mut gpu = GpuSimulation::new(device, queue, &s).expect("valid scene");
    let mut cpu = CpuSimulation::new(&s).expect("valid scene");
    let c = cpu.advance_frame().expect_err("the CPU fills up");
    let g = gpu
        .frame(device, queue, None)
        .expect_err("the GPU fills up");
    let (
        surge_cpu::CpuError::ParticlesFull {
            max,
            frame,
            time,
            needed,
        },
        GpuError::ParticlesFull {
            max: gmax,
            frame: gframe,
            time: gtime,
            needed: gneeded,
        },
    ) = (&c, &g)
    else {
        panic!("expected ParticlesFull on both, got CPU {c} / GPU {g}");
    };
    assert_eq!((max, frame, needed), (gmax, gframe, gneeded));
    assert_eq!(time, gtime);
    assert!(needed > max);
    assert_eq!(c.to_string(), g.to_string());
}
