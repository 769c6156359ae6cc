//! Long runs: a 10,000-substep soak on a tiny closed box, and the sloshing tank's volume
//! drift over 10 s simulated, both with the default volume correction (`physics.volume_correction`,
//! `surge_cpu::volume`) and, for the record, without it.

use glam::Vec3;
use surge_core::reference::{Sloshing, tank};
use surge_cpu::CpuSimulation;

/// Liquid volume from the particles, m³: Σ over cells of min(1, particles / particles_per_cell)·Δx³
/// (a cell as full as the seeding made it counts once; sparser cells count in proportion).
fn particle_volume(sim: &CpuSimulation) -> f64 {
    let g = sim.grid();
    let ppc = f64::from(sim.scene().solver.particles_per_cell);
    let mut counts = vec![0u32; g.cell_count()];
    for x in sim.positions() {
        let c = [x.x, x.y, x.z].map(|v| (v / g.dx) as usize);
        let [nx, ny, _] = g.dims;
        counts[c[0] + nx * (c[1] + ny * c[2])] += 1;
    }
    let cell = f64::from(g.dx).powi(3);
    counts
        .iter()
        .map(|&n| (f64::from(n) / ppc).min(1.0) * cell)
        .sum()
}

#[test]
fn ten_thousand_substeps_in_a_closed_box_stay_finite_and_keep_every_particle() {
    // 8 × 8 × 8 cells of 1 cm, a column of liquid 3 × 6 × 8 cells collapsing and sloshing.
    let mut scene = tank([0.08, 0.08, 0.08], 0.01, [0.03, 0.06, 0.08]);
    scene.time.fps = 400.0;
    let mut sim = CpuSimulation::new(&scene).expect("valid scene");
    let n0 = sim.positions().len();
    assert_eq!(n0, 3 * 6 * 8 * 8);
    let v0 = particle_volume(&sim);
    let mut frames = 0;
    while sim.substeps() < 10_000 {
        let stats = sim.advance_frame().expect("stable");
        frames += 1;
        assert_eq!(stats.particles as usize, n0, "frame {frames}");
    }
    let ext = sim.grid().extent();
    let hi = Vec3::new(ext[0], ext[1], ext[2]);
    for (x, v) in sim.positions().iter().zip(sim.velocities()) {
        assert!(x.is_finite() && v.is_finite(), "{x} {v}");
        assert!(
            x.cmpgt(Vec3::ZERO).all() && x.cmplt(hi).all(),
            "{x} outside the box"
        );
    }
    let drift = particle_volume(&sim) / v0 - 1.0;
    eprintln!(
        "soak: {} substeps, {frames} frames, {:.2} s simulated, volume drift {:+.3} %",
        sim.substeps(),
        sim.time(),
        drift * 100.0
    );
    // Measured on the default ghost-fluid surface: −5.99 % with the default correction, by the
    // surface mesh +0.18 % (the cell-centre surface: −4.34 %, by the mesh −2.34 %; the one-sided
    // correction of before read −0.000 %, by inflating the liquid). The count reads less than the
    // liquid holds once FLIP has disordered it (docs/NUMERICS.md, "Volume correction"). Without
    // the correction the ghost-fluid liquid really shrinks here, by the mesh 8.67 % and still
    // going at the end (the cell-centre one 2.25 %, settled): `surge-io/tests/surface.rs`,
    // `soak_volume_report_by_surface`.
    assert!(drift.abs() < 0.06, "volume drift {:.2} %", drift * 100.0);
}

/// Runs the 32-cell sloshing tank for 10 s under the cell-centre surface with volume correction
/// `kappa`; returns the drift at the end and the worst during the run (fractions). The cell-centre
/// surface because the figures below are its own: under the default ghost-fluid surface the count
/// reads −6.31 % at the end at κ = 0.01 (worst 6.95 %; uncorrected −8.41 %, worst 9.31 %), and
/// there the liquid really shrinks, by the mesh 1.55 % over the ten seconds uncorrected (the
/// cell-centre surface 0.09 %), 0.48 % at κ = 0.01 (`surge-io/tests/surface.rs`,
/// `sloshing_volume_report_by_surface`).
fn sloshing_ten_seconds(kappa: f64) -> (f64, f64) {
    let mut case = Sloshing::new(32, 0.005);
    case.scene.solver.free_surface = surge_core::FreeSurface::CellCentre;
    case.scene.physics.volume_correction = kappa;
    let velocities = vec![Vec3::ZERO; case.positions.len()];
    let mut sim = CpuSimulation::from_particles(&case.scene, case.positions.clone(), velocities)
        .expect("valid");
    let v0 = particle_volume(&sim);
    let mut worst: f64 = 0.0;
    while sim.time() < 10.0 {
        sim.advance_frame().expect("stable");
        worst = worst.max((particle_volume(&sim) / v0 - 1.0).abs());
    }
    let drift = particle_volume(&sim) / v0 - 1.0;
    eprintln!(
        "sloshing 10 s, volume_correction = {kappa}: {} substeps, volume drift {:+.3} % at the end, worst {:.3} %",
        sim.substeps(),
        drift * 100.0,
        worst * 100.0
    );
    (drift, worst)
}

#[test]
fn sloshing_tank_particle_count_over_ten_seconds() {
    // Measured with the default κ = 0.01: −5.09 % at the end, worst 8.25 % (uncorrected −6.37 %,
    // worst 8.30 %; the one-sided correction of before: +0.000 % at the end, by inflating the
    // liquid, +11.7 % by its mesh in the first second). The count is not the volume: the mesh
    // volume of the same run stays within 0.33 % (`surge-io/tests/surface.rs`,
    // `sloshing_volumes_over(0.01, 10.0, 1.0)`; docs/NUMERICS.md, "Volume correction"),
    // while disorder leaves some cells over and some under the rest count and `min(1, n/ppc)`
    // counts the surplus of the first as nothing.
    let (drift, worst) = sloshing_ten_seconds(surge_core::DEFAULT_VOLUME_CORRECTION);
    assert!(drift.abs() < 0.06, "volume drift {:.3} %", drift * 100.0);
    assert!(worst < 0.09, "worst volume drift {:.3} %", worst * 100.0);
}

/// For the record (`-- --ignored --nocapture`): the drift without the correction and with a stiff
/// one.
#[test]
#[ignore = "report, run by hand (20 s)"]
fn sloshing_tank_volume_drift_report() {
    let (off, _) = sloshing_ten_seconds(0.0);
    let (stiff, _) = sloshing_ten_seconds(0.5);
    // Measured: −6.37 % uncorrected, −4.41 % at κ = 0.5 (the particle count: see above).
    assert!(off < -0.05, "uncorrected drift {off}");
    assert!(stiff.abs() < 0.05, "κ = 0.5 drift {stiff}");
}
