//! Surface tension against theory (docs/NUMERICS.md, "Surface tension"): the Laplace pressure of a
//! still droplet and the frequency of a capillary wave, both in zero gravity, with the ghost-fluid
//! surface.

use glam::Vec3;
use surge_core::{Scene, reference};
use surge_cpu::CpuSimulation;

/// Water against air, N/m.
const SIGMA: f64 = reference::WATER_SIGMA;

/// The zero-gravity box of the surface tension cases.
fn capillary_scene(cells: [usize; 3], dx: f64) -> Scene {
    reference::capillary_box(cells, dx, SIGMA)
}

/// The mean pressure of the fluid cells whose centres lie within `radius` of `centre`, Pa.
fn mean_pressure(sim: &CpuSimulation, centre: Vec3, radius: f32) -> f64 {
    let g = sim.grid();
    let f = sim.field();
    let (mut sum, mut n) = (0.0, 0usize);
    for c in 0..g.cell_count() {
        let [i, j, k] = g.cell_coords(c);
        let x = Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * g.dx;
        if f.cell_type[c] == surge_core::CellType::Fluid && (x - centre).length() < radius {
            sum += f.pressure[c];
            n += 1;
        }
    }
    assert!(n > 0, "no fluid cell within {radius} m of {centre}");
    sum / n as f64
}

/// A still spherical droplet of radius 8 cells (4 mm, water) in the middle of a 32-cell box in
/// zero gravity: its inside pressure after the first substep is the Laplace pressure 2σ/R of the
/// volume-equivalent radius within 5 % (measured +0.6 %), and stays so at 0.5 s (+1.2 %); the
/// spurious currents the discrete curvature drives are reported at 0.1 s and 0.5 s, and the drop
/// stays round: its outermost particle within 8.2 cells of the centre at 0.5 s (8.0 at the start).
/// With the jump carried out to the surface (docs/NUMERICS.md, "Surface tension") the currents
/// grew from 3e-2 to 1e-1 m/s and the drop burst at 0.45 s.
#[test]
fn droplet_holds_the_laplace_pressure() {
    let dx = 0.0005;
    let scene = capillary_scene([32; 3], dx);
    let centre = Vec3::splat(16.0 * dx as f32);
    let radius = 8.0 * dx as f32;
    let positions = reference::sub_cell_lattice(&scene, |x| (x - centre).length() < radius);
    // The liquid's volume is what the particles hold, (Δx/2)³ each; the sphere of that volume.
    let volume = positions.len() as f64 * (dx / 2.0).powi(3);
    let r_eff = (3.0 * volume / (4.0 * std::f64::consts::PI)).cbrt();
    let laplace = 2.0 * SIGMA / r_eff;
    let n = positions.len();
    let mut sim =
        CpuSimulation::from_particles(&scene, positions, vec![Vec3::ZERO; n]).expect("valid");
    let dt = surge_core::timestep::capillary_dt(&scene).expect("σ > 0");
    sim.step(dt).expect("stable");
    let first = mean_pressure(&sim, centre, radius / 2.0);
    let mut at_tenth = None;
    while sim.time() < 0.5 - 1e-9 {
        sim.advance_frame().expect("stable");
        if at_tenth.is_none() && sim.time() > 0.1 - 1e-9 {
            at_tenth = Some(sim.max_speed());
        }
    }
    let last = mean_pressure(&sim, centre, radius / 2.0);
    let speed = sim.max_speed();
    let outermost = sim
        .positions()
        .iter()
        .map(|x| (*x - centre).length())
        .fold(0.0f32, f32::max)
        / dx as f32;
    eprintln!(
        "droplet R = {r_eff:.6} m: 2σ/R = {laplace:.3} Pa, inside {first:.3} Pa after one substep \
         ({:+.2} %), {last:.3} Pa at 0.5 s ({:+.2} %); spurious currents {:.3e} m/s at 0.1 s, \
         {speed:.3e} m/s at 0.5 s; outermost particle {outermost:.2} cells from the centre",
        (first / laplace - 1.0) * 100.0,
        (last / laplace - 1.0) * 100.0,
        at_tenth.unwrap_or(f64::NAN),
    );
    assert!(
        (first / laplace - 1.0).abs() < 0.05,
        "inside pressure {first} Pa, Laplace {laplace} Pa"
    );
    assert!(
        (last / laplace - 1.0).abs() < 0.05,
        "inside pressure at 0.5 s {last} Pa, Laplace {laplace} Pa"
    );
    assert!(speed < 1e-2, "spurious currents {speed} m/s at 0.5 s");
    assert!(outermost < 8.5, "the drop spread to {outermost} cells");
}

/// A standing capillary wave in zero gravity (`surge_core::reference::CapillaryWave`): a 1 cm tank
/// (32 cells across, two deep) filled 1 cm deep, its surface raised to η = a·cos(kx), k = π/L,
/// a = 1.5 cells, released from rest, oscillates with linear theory's period 2π/ω,
/// ω² = (σk³/ρ)·tanh(kh) (the deep-water ω² = σk³/ρ to 0.4 % at this depth), within 5 %: the
/// period from the zero crossings of the centre of mass's x over three periods (measured +0.54 %,
/// the swing 9.7e-5 m at the start and 8.3e-5 m in the last period).
#[test]
fn capillary_wave_has_the_linear_period() {
    let case = reference::CapillaryWave::new(32);
    let theory = case.linear_period();
    let n = case.positions.len();
    let mut sim =
        CpuSimulation::from_particles(&case.scene, case.positions.clone(), vec![Vec3::ZERO; n])
            .expect("valid");
    let mut samples = vec![(0.0, case.signal(sim.positions()))];
    while sim.time() < 3.0 * theory {
        sim.advance_frame().expect("stable");
        samples.push((sim.time(), case.signal(sim.positions())));
    }
    let period = reference::period_from_zero_crossings(&samples).expect("crossings");
    let first = samples[0].1;
    let last_peak = samples
        .iter()
        .rev()
        .take(samples.len() / 3)
        .map(|s| s.1.abs())
        .fold(0.0, f64::max);
    eprintln!(
        "capillary wave: period {period:.5} s, linear theory {theory:.5} s ({:+.2} %); centre \
         of mass swing {first:.3e} m at the start, {last_peak:.3e} m in the last period; {} \
         substeps",
        (period / theory - 1.0) * 100.0,
        sim.substeps()
    );
    assert!(
        (period / theory - 1.0).abs() < 0.05,
        "period {period} s, theory {theory} s"
    );
}

/// A still tank in gravity with surface tension: its flat top has no curvature, walls included (the
/// indicator mirrors the particles across them), so the liquid stays at rest to 1e-6 m/s — the
/// ghost-fluid still-water bound — over ten frames.
#[test]
fn flat_still_water_feels_no_tension() {
    let dx = 0.0025;
    let mut scene = capillary_scene([16, 12, 4], dx);
    scene.physics.gravity = [0.0, -9.81, 0.0];
    let positions = reference::sub_cell_lattice(&scene, |x| f64::from(x.y) < 0.02);
    let n = positions.len();
    let mut sim =
        CpuSimulation::from_particles(&scene, positions, vec![Vec3::ZERO; n]).expect("valid");
    let mut worst = 0.0f64;
    for _ in 0..10 {
        worst = worst.max(sim.advance_frame().expect("stable").max_speed);
    }
    eprintln!("flat still water with σ = {SIGMA} N/m: max speed {worst:.3e} m/s over 10 frames");
    assert!(worst < 1e-6, "still water moved at {worst} m/s");
}
