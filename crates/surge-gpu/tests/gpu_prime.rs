//! The grid a GPU simulation starts from: primed from the initial particles with the GPU's own
//! passes (bin, P2G, classify, boundary, extrapolate), against the CPU backend's priming of the
//! same particles. Particles at rest give the CPU's field bit for bit (zero everywhere, with and
//! without a moving obstacle); moving particles give it within the P2G tolerance of
//! `gpu_particles.rs` (relative 1e-5, the only pass of the priming that is not bit-identical to
//! its twin), and the same bits on every build.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_prime -- --nocapture`.

use glam::Vec3;
use surge_core::reference::tank;
use surge_core::{Kernel, Keyframe, Obstacle, ObstacleShape, Scene, Transfer};
use surge_cpu::CpuSimulation;
use surge_gpu::GpuSimulation;
use surge_gpu::testing::test_context;

/// A small tank, 24×16×8 cells, two thirds full.
fn scene() -> Scene {
    tank([0.12, 0.08, 0.04], 0.005, [0.08, 0.05, 0.04])
}

/// A moving sphere in the liquid: keyframed from time 0, so its solid velocity would be nonzero
/// in any substep of nonzero length.
fn moving_sphere() -> Obstacle {
    Obstacle {
        shape: ObstacleShape::Sphere { radius: 0.015 },
        center: [0.04, 0.025, 0.02],
        rotation: [0.0; 3],
        keyframes: vec![
            Keyframe {
                time: 0.0,
                position: [0.04, 0.025, 0.02],
                rotation: [0.0; 3],
            },
            Keyframe {
                time: 0.5,
                position: [0.08, 0.025, 0.02],
                rotation: [0.0; 3],
            },
        ],
    }
}

/// A smooth swirl plus a drift, m/s: every component varies, so P2G and extrapolation have work.
fn swirl(x: Vec3) -> Vec3 {
    Vec3::new(
        0.3 * (20.0 * x.y).sin() + 0.1,
        -0.3 * (20.0 * x.x).sin(),
        0.2 * (30.0 * x.x).cos() * (20.0 * x.y).sin(),
    )
}

/// The primed face velocities of both backends for `scene` from its seeded particles moving at
/// `velocity`: (GPU, GPU again, CPU), u then v then w.
fn primed(
    ctx: &surge_gpu::GpuContext,
    scene: &Scene,
    velocity: impl Fn(Vec3) -> Vec3,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let positions = surge_core::seed::seed_particles(scene);
    let velocities: Vec<Vec3> = positions.iter().map(|&x| velocity(x)).collect();
    let (device, queue) = (&ctx.device, &ctx.queue);
    let gpu = || {
        let sim = GpuSimulation::from_particles(device, queue, scene, &positions, &velocities)
            .expect("valid scene");
        sim.state(device, queue)
            .expect("state")
            .face_velocity
            .concat()
    };
    let cpu = CpuSimulation::from_particles(scene, positions.clone(), velocities.clone())
        .expect("valid scene");
    (gpu(), gpu(), cpu.state().face_velocity.concat())
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn particles_at_rest_prime_the_cpu_field_bit_for_bit() {
    let Some(ctx) = test_context() else { return };
    let mut with_obstacle = scene();
    with_obstacle.obstacles = vec![moving_sphere()];
    for (name, scene) in [
        ("tank", scene()),
        ("tank with a moving sphere", with_obstacle),
    ] {
        let (gpu, again, cpu) = primed(&ctx, &scene, |_| Vec3::ZERO);
        assert_eq!(bits(&gpu), bits(&again), "{name}: not deterministic");
        assert_eq!(
            bits(&gpu),
            bits(&cpu),
            "{name}: differs from the CPU's priming"
        );
        assert!(cpu.iter().all(|&u| u.to_bits() == 0), "{name}: not zero");
    }
}

#[test]
fn moving_particles_prime_the_cpu_field_within_the_p2g_tolerance() {
    let Some(ctx) = test_context() else { return };
    let mut cases = Vec::new();
    for (kernel, transfer) in [
        (Kernel::Linear, Transfer::Flip),
        (Kernel::Linear, Transfer::Apic),
        (Kernel::Quadratic, Transfer::Flip),
        (Kernel::Quadratic, Transfer::Apic),
    ] {
        let mut s = scene();
        s.solver.kernel = kernel;
        s.solver.transfer = transfer;
        cases.push((format!("{kernel:?} {transfer:?}"), s));
    }
    let mut s = scene();
    s.obstacles = vec![moving_sphere()];
    cases.push(("Linear Flip, moving sphere".into(), s));
    for (name, scene) in &cases {
        let (gpu, again, cpu) = primed(&ctx, scene, swirl);
        assert_eq!(bits(&gpu), bits(&again), "{name}: not deterministic");
        let scale = cpu.iter().fold(0.0f32, |m, u| m.max(u.abs()));
        let err = gpu
            .iter()
            .zip(&cpu)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        let differ = gpu
            .iter()
            .zip(&cpu)
            .filter(|(a, b)| a.to_bits() != b.to_bits())
            .count();
        eprintln!(
            "{name}: max |du| {err:e} m/s of max |u| {scale:e} ({differ}/{} faces not bit-equal)",
            cpu.len()
        );
        assert!(scale > 0.1, "{name}: the priming left no velocity");
        assert!(err <= 1e-5 * scale, "{name}: max |du| {err:e} m/s");
    }
}
