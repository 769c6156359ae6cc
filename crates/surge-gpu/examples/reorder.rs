//! Reordering on vs off on one scene, measured in one run: `cargo run --release -p surge-gpu
//! --example reorder -- [default | shuffled] [FRAMES] [ROUNDS] [NX NY NZ]`.
//!
//! Two simulations of the default dam break (NX NY NZ: the same column on that many cells;
//! `shuffled`: its seeded particles in a random order, the order a long run drifts towards) step
//! in lockstep, one with reordering on, one off. Their
//! states stay identical to the bit (reordering moves data, never changes results), so every
//! comparison is of the same work on memory in a different order. First FRAMES frames each with
//! [`GpuSimulation::frame`] (one submission a frame, timed alternately on then off), then ROUNDS
//! profiled frames each ([`GpuSimulation::profile_frame`]: one submission per pass, so each pass
//! includes one round trip), with per-pass milliseconds per substep as min–max (median) over the rounds, the two modes
//! taking turns to go first.
//! Last, the copy-back alone (the live buffers copied into the spare set, the bytes the reorder
//! copies back each substep), timed on its own. `SURGE_MAX_ITERATIONS` caps the pressure
//! iterations (the pressure solve dominates on lavapipe and does not depend on particle order).

use std::time::Instant;

use glam::Vec3;
use surge_core::{FluidBox, Scene};
use surge_gpu::{GPU_PASSES, GpuContext, GpuSimulation};

/// `min–max (median)` of `v`.
fn range(v: &[f64]) -> String {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let median = if s.is_empty() { 0.0 } else { s[s.len() / 2] };
    let (lo, hi) = (s.first().unwrap_or(&0.0), s.last().unwrap_or(&0.0));
    format!("{lo:8.2}–{hi:<8.2} ({median:8.2})")
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let shuffled = args.first().is_some_and(|a| a == "shuffled");
    let nums: Vec<u32> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let frames = *nums.first().unwrap_or(&3);
    let rounds = (*nums.get(1).unwrap_or(&3)).max(1);
    let mut scene = Scene::dam_break();
    if let [nx, ny, nz] = nums.get(2..5).unwrap_or(&[]) {
        let dims = [*nx, *ny, *nz].map(f64::from);
        let dx = 1.0 / dims[0];
        scene.domain.size = dims.map(|n| n * dx);
        scene.domain.cell_size = dx;
        scene.fluid = vec![FluidBox {
            min: [0.0; 3],
            max: [
                scene.domain.size[0] / 4.0,
                scene.domain.size[1] * 0.75,
                scene.domain.size[2],
            ],
        }];
    }
    if let Ok(it) = std::env::var("SURGE_MAX_ITERATIONS") {
        scene.solver.max_iterations = it.parse()?;
    }
    let ctx = GpuContext::headless()?;
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mut x = surge_core::seed::seed_particles(&scene);
    if shuffled {
        let mut key: Vec<(u32, usize)> = (0..x.len())
            .map(|i| (surge_core::seed::jitter(7, i as u64, 0, 0).to_bits(), i))
            .collect();
        key.sort_unstable();
        x = key.iter().map(|&(_, i)| x[i]).collect();
    }
    let v = vec![Vec3::ZERO; x.len()];
    let mut on = GpuSimulation::from_particles(device, queue, &scene, &x, &v)?;
    let mut off = GpuSimulation::from_particles(device, queue, &scene, &x, &v)?;
    off.set_reorder(false);
    let [nx, ny, nz] = scene.cells();
    println!(
        "scene {nx}x{ny}x{nz} ({}), {} particles, GPU: {}, max_iterations {}, reorders: on {} off {}",
        if shuffled { "shuffled" } else { "seeded order" },
        on.particle_count(),
        ctx.describe(),
        scene.solver.max_iterations,
        on.reorders(),
        off.reorders()
    );

    let (mut ms_on, mut ms_off, mut substeps) = (Vec::new(), Vec::new(), 0);
    for f in 0..frames {
        let mut order = [(&mut on, &mut ms_on), (&mut off, &mut ms_off)];
        if f % 2 == 1 {
            order.reverse();
        }
        let mut speeds = Vec::new();
        for (sim, ms) in order {
            let t = Instant::now();
            let s = sim.frame(device, queue, None)?;
            ms.push(t.elapsed().as_secs_f64() * 1e3 / f64::from(s.substeps));
            speeds.push(s.max_speed.to_bits());
            substeps += s.substeps;
        }
        assert_eq!(
            speeds[0], speeds[1],
            "the same state with and without reordering"
        );
    }
    substeps /= 2;
    if frames > 0 {
        println!(
            "{frames} frames ({substeps} substeps), ms per substep (one submission a frame): on {} off {}",
            range(&ms_on),
            range(&ms_off)
        );
    }

    // Per pass, ms per substep, one list per pass and per mode.
    let mut per = vec![[Vec::new(), Vec::new()]; GPU_PASSES.len() + 2];
    for round in 0..rounds {
        // Alternate which mode goes first, so that a change in the machine's load hits both.
        let mut order = [(0, &mut on), (1, &mut off)];
        if round % 2 == 1 {
            order.reverse();
        }
        for (mode, sim) in order {
            let s = sim.profile_frame(device, queue)?;
            let n = f64::from(s.substeps);
            let mut total = 0.0;
            let mut particle = 0.0;
            for (i, (name, ms)) in s.pass_ms.iter().enumerate() {
                per[i][mode].push(ms / n);
                total += ms / n;
                if matches!(*name, "advect" | "bin" | "reorder" | "p2g" | "g2p") {
                    particle += ms / n;
                }
            }
            per[GPU_PASSES.len()][mode].push(particle);
            per[GPU_PASSES.len() + 1][mode].push(total);
        }
    }
    println!("per-pass ms per substep over {rounds} profiled frames each, min–max (median):");
    println!("  {:16} {:>28} {:>28}", "pass", "reorder on", "reorder off");
    let names = GPU_PASSES
        .iter()
        .copied()
        .chain(["particle passes", "total"]);
    for (name, [a, b]) in names.zip(&per) {
        println!("  {name:16} {} {}", range(a), range(b));
    }

    // The copy-back alone: the same bytes, live → spare (the spare set is scratch between uses).
    let chunk = &on.particles()[0];
    if let Some(spare) = on.particle_buffers().spare.as_ref() {
        let mut times = Vec::new();
        for _ in 0..5 {
            let mut e = device.create_command_encoder(&Default::default());
            let n = u64::from(chunk.count);
            e.copy_buffer_to_buffer(&chunk.positions, 0, &spare.positions, 0, 16 * n);
            e.copy_buffer_to_buffer(&chunk.velocities, 0, &spare.velocities, 0, 16 * n);
            e.copy_buffer_to_buffer(on.ids(), 0, &spare.ids, 0, 4 * n);
            if scene.solver.transfer == surge_core::Transfer::Apic {
                e.copy_buffer_to_buffer(&chunk.affine, 0, &spare.affine, 0, 48 * n);
            }
            let t = Instant::now();
            let index = queue.submit([e.finish()]);
            device.poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: None,
            })?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        println!(
            "copy-back alone ({:?}), ms: {} (one submission each)",
            scene.solver.transfer,
            range(&times)
        );
    }
    Ok(())
}
