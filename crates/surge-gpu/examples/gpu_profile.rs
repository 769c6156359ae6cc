//! GPU vs CPU on one scene, measured in one run: `cargo run --release -p surge-gpu --example gpu_profile
//! -- [default | NX NY NZ] [FRAMES]`. Runs FRAMES frames on each backend (substeps/s), then one more
//! frame on each with per-pass times (GPU: timestamp queries where the adapter has them, else one
//! submission per pass, so each includes a round trip; the output says which).

use std::time::Instant;

use surge_core::{FluidBox, Scene};
use surge_cpu::CpuSimulation;
use surge_gpu::{GpuContext, GpuSimulation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let nums: Vec<usize> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let (mut scene, frames) = if args.first().is_some_and(|a| a == "default") || nums.len() < 3 {
        (Scene::dam_break(), *nums.first().unwrap_or(&3) as u32)
    } else {
        let dims = [nums[0], nums[1], nums[2]];
        let dx = 1.0 / dims[0] as f64;
        let mut s = Scene::dam_break();
        s.domain.size = dims.map(|n| n as f64 * dx);
        s.domain.cell_size = dx;
        s.fluid = vec![FluidBox {
            min: [0.0; 3],
            max: [
                s.domain.size[0] / 4.0,
                s.domain.size[1] * 0.75,
                s.domain.size[2],
            ],
        }];
        (s, *nums.get(3).unwrap_or(&2) as u32)
    };
    if let Ok(it) = std::env::var("SURGE_MAX_ITERATIONS") {
        scene.solver.max_iterations = it.parse()?;
    }
    let [nx, ny, nz] = scene.cells();
    let ctx = GpuContext::headless()?.with_features(surge_gpu::timestamps::TIMESTAMP_FEATURES)?;
    println!(
        "scene {nx}x{ny}x{nz}, GPU: {}, CPU: {} threads",
        ctx.describe(),
        rayon::current_num_threads()
    );

    let mut gpu = GpuSimulation::new(&ctx.device, &ctx.queue, &scene)?;
    let mut cpu = CpuSimulation::new(&scene)?;
    println!(
        "{} particles, max_iterations {}",
        gpu.particle_count(),
        scene.solver.max_iterations
    );

    for (name, run) in [("gpu", 0), ("cpu", 1)] {
        let t0 = Instant::now();
        let (mut substeps, mut iterations) = (0u64, 0u64);
        for _ in 0..frames {
            let s = if run == 0 {
                gpu.frame(&ctx.device, &ctx.queue, None)?
            } else {
                cpu.advance_frame()?
            };
            substeps += u64::from(s.substeps);
            iterations += s.pressure_iterations;
        }
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "{name}: {frames} frames, {substeps} substeps in {secs:.2} s: {:.2} substeps/s, {:.1} ms/substep, {:.1} pressure iterations/substep",
            substeps as f64 / secs,
            1e3 * secs / substeps as f64,
            iterations as f64 / substeps as f64
        );
    }
    let g = gpu.profile_frame(&ctx.device, &ctx.queue)?;
    let c = cpu.advance_frame()?;
    println!(
        "per-pass ms per substep (one profiled frame; gpu {} substeps, cpu {}):",
        g.substeps, c.substeps
    );
    println!(
        "  gpu: {}",
        surge_gpu::timestamps::PassTiming::of(&ctx.device).describe()
    );
    println!("  {:12} {:>10} {:>10}", "pass", "gpu", "cpu");
    for (name, ms) in &g.pass_ms {
        let cpu_ms = c
            .pass_ms
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, m)| *m / f64::from(c.substeps));
        let cpu_text = cpu_ms.map_or_else(|| "-".to_owned(), |m| format!("{m:.3}"));
        println!(
            "  {name:12} {:>10.3} {cpu_text:>10}",
            ms / f64::from(g.substeps)
        );
    }
    Ok(())
}
