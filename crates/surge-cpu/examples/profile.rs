//! Per-pass profile of the CPU backend on a dam break: `cargo run --release -p surge-cpu --example
//! profile -- [NX NY NZ] [FRAMES] [PPC]` (default 128 64 64, 3 frames, 8 per cell). The liquid is the
//! quarter-length, three-quarter-height column of the default dam break (`Scene::dam_break`).

use std::time::Instant;

use surge_core::{FluidBox, Scene};
use surge_cpu::{CpuSimulation, PASSES};

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let dims = [
        *args.first().unwrap_or(&128),
        *args.get(1).unwrap_or(&64),
        *args.get(2).unwrap_or(&64),
    ];
    let frames = *args.get(3).unwrap_or(&3) as u32;
    let ppc = *args.get(4).unwrap_or(&8) as u32;
    let dx = 1.0 / dims[0] as f64;
    let mut scene = Scene::dam_break();
    scene.domain.size = dims.map(|n| n as f64 * dx);
    scene.domain.cell_size = dx;
    scene.solver.particles_per_cell = ppc;
    scene.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [
            scene.domain.size[0] / 4.0,
            scene.domain.size[1] * 0.75,
            scene.domain.size[2],
        ],
    }];
    let t0 = Instant::now();
    let mut sim = CpuSimulation::new(&scene).expect("valid scene");
    println!(
        "{}x{}x{} cells, {} particles, {} threads, setup {:.0} ms",
        dims[0],
        dims[1],
        dims[2],
        sim.positions().len(),
        rayon::current_num_threads(),
        t0.elapsed().as_secs_f64() * 1e3
    );
    let mut substeps = 0u64;
    let mut iterations = 0u64;
    let mut pass = vec![0.0; PASSES.len()];
    let mut wall = 0.0;
    for _ in 0..frames {
        let s = sim.advance_frame().expect("stable");
        substeps += u64::from(s.substeps);
        iterations += s.pressure_iterations;
        wall += s.wall_ms;
        for (n, (_, ms)) in s.pass_ms.iter().enumerate() {
            pass[n] += ms;
        }
        println!(
            "frame {}: {} substeps, {} PCG iterations, residual {:.2e}, max div {:.2e} 1/s, {:.0} ms",
            s.frame,
            s.substeps,
            s.pressure_iterations,
            s.pressure_residual,
            s.max_divergence,
            s.wall_ms
        );
    }
    let n = substeps as f64;
    println!(
        "{:.2} ms/substep, {:.1} substeps/s, {:.3e} particles/s, {:.1} pressure iterations/substep",
        wall / n,
        1e3 * n / wall,
        sim.positions().len() as f64 * 1e3 * n / wall,
        iterations as f64 / n
    );
    for (name, ms) in PASSES.iter().zip(&pass) {
        println!("  {name:12} {:8.3} ms/substep", ms / n);
    }
}
