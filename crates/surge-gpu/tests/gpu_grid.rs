//! Grid passes against their CPU twins on awkward sizes (13×7×5), on the adapter wgpu finds.

use surge_core::{FluidBox, Scene};
use surge_gpu::passes::gravity::GravityPass;
use surge_gpu::testing::{params_uniform, read, test_context, upload};

fn scene_13x7x5() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [1.3, 0.7, 0.5];
    s.domain.cell_size = 0.1;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.6, 0.4, 0.5],
    }];
    s
}

/// Deterministic pseudo-random values in [-1, 1).
fn noise(n: usize, seed: u64) -> Vec<f32> {
    (0..n)
        .map(|i| surge_cpu::seed::jitter(seed, i as u64, 0, 0) * 2.0 - 1.0)
        .collect()
}

/// Gravity: exact agreement (one f32 add per face, same operands).
#[test]
fn gravity_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let scene = scene_13x7x5();
    let grid = scene.grid();
    let dt = 0.0123f32;
    let counts = [0, 1, 2].map(|a| grid.face_count(a));
    let total: usize = counts.iter().sum();
    let velocity = noise(total, 1);
    // Some faces uninformed (weight 0) so the mask matters.
    let weight: Vec<f32> = noise(total, 2).iter().map(|w| w.max(0.0)).collect();

    let params = params_uniform(
        &ctx.device,
        &ctx.queue,
        &surge_gpu::gpu_params(&scene, &grid, 0, dt),
    );
    let w_buf = upload(&ctx.device, &ctx.queue, "weight", &weight);
    let v_buf = upload(&ctx.device, &ctx.queue, "velocity", &velocity);
    let pass = GravityPass::new(&ctx.device);
    let bg = pass.bind(&ctx.device, &params, &w_buf, &v_buf);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    pass.record(&mut encoder, &bg, total as u32);
    ctx.queue.submit([encoder.finish()]);
    let gpu: Vec<f32> = read(&ctx.device, &ctx.queue, &v_buf, total).expect("readback");

    let split = |v: &[f32]| {
        let (u, rest) = v.split_at(counts[0]);
        let (vv, w) = rest.split_at(counts[1]);
        [u.to_vec(), vv.to_vec(), w.to_vec()]
    };
    let mut cpu = split(&velocity);
    let g = scene.physics.gravity.map(|x| x as f32);
    surge_cpu::forces::apply_gravity(g, dt, &split(&weight), &mut cpu);
    assert_eq!(gpu, cpu.concat(), "gravity differs from the CPU twin");
}
