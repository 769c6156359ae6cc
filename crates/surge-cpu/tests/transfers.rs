//! Contracts of the individual passes on awkward grid sizes (13×7×5, particle counts that are not
//! multiples of anything): what each pass must reproduce exactly, so that the GPU twins can be held to
//! the same outputs.

use glam::{Mat3, Vec3};
use surge_core::{CellType, FluidBox, Grid, Kernel, PressureSolver, Scene, Transfer};
use surge_cpu::bin::{CellBins, bin_particles};
use surge_cpu::field::face_arrays;
use surge_cpu::g2p::{G2pSettings, grid_to_particles};
use surge_cpu::p2g::{P2gParticles, particles_to_grid};

fn scene_13x7x5() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [1.3, 0.7, 0.5];
    s.domain.cell_size = 0.1;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [1.3, 0.7, 0.5],
    }];
    s.solver.particles_per_cell = 5; // not a cube: uniformly jittered
    s
}

/// An affine velocity field u(x) = a + B x.
fn affine_field() -> (Vec3, Mat3) {
    (
        Vec3::new(0.3, -0.2, 0.1),
        Mat3::from_cols(
            Vec3::new(0.5, -1.0, 0.25),
            Vec3::new(2.0, 0.1, -0.7),
            Vec3::new(-0.3, 0.9, 0.4),
        ),
    )
}

fn face_position(grid: &Grid, axis: usize, f: usize) -> Vec3 {
    let d = grid.face_dims(axis);
    let (i, j, k) = (f % d[0], (f / d[0]) % d[1], f / (d[0] * d[1]));
    let o = Grid::face_offset(axis);
    Vec3::new(i as f32 + o[0], j as f32 + o[1], k as f32 + o[2]) * grid.dx
}

/// APIC P2G carries an affine field exactly: u_p + c_p·(x_f − x_p) = a + B x_f at every face the
/// particles reach, whatever their positions, for both kernels.
#[test]
fn apic_p2g_reproduces_affine_fields_exactly() {
    let scene = scene_13x7x5();
    let grid = scene.grid();
    let positions = surge_cpu::seed::seed_particles(&scene);
    assert_eq!(positions.len(), 13 * 7 * 5 * 5);
    let (a, b) = affine_field();
    let velocities: Vec<Vec3> = positions.iter().map(|&x| a + b * x).collect();
    // c for component `axis` is the gradient of that component: row `axis` of B.
    let affine = [0, 1, 2].map(|axis| vec![b.row(axis); positions.len()]);
    let mut bins = CellBins::default();
    bin_particles(&grid, &positions, &mut bins);
    for kernel in [Kernel::Linear, Kernel::Quadratic] {
        let mut vel = face_arrays(&grid);
        let mut w = face_arrays(&grid);
        let particles = P2gParticles {
            positions: &positions,
            velocities: &velocities,
            affine: Some(&affine),
        };
        particles_to_grid(&grid, kernel, particles, &bins, &mut vel, &mut w);
        for axis in 0..3 {
            for f in 0..grid.face_count(axis) {
                assert!(w[axis][f] > 0.0, "{kernel:?}: face {f} of {axis} unreached");
                let exact = (a + b * face_position(&grid, axis, f))[axis];
                let err = (vel[axis][f] - exact).abs();
                assert!(
                    err < 2e-5,
                    "{kernel:?} axis {axis} face {f}: {} vs {exact}",
                    vel[axis][f]
                );
            }
        }
    }
}

/// G2P of an affine face field: PIC returns the field at the particle and APIC its gradient, exactly
/// (to f32 round-off), for particles whose stencil stays inside the grid; FLIP with an unchanged grid
/// leaves particle velocities as they were.
#[test]
fn g2p_interpolates_affine_fields_and_their_gradients() {
    let scene = scene_13x7x5();
    let grid = scene.grid();
    let positions = surge_cpu::seed::seed_particles(&scene);
    let (a, b) = affine_field();
    let mut field = face_arrays(&grid);
    for (axis, comp) in field.iter_mut().enumerate() {
        for (f, u) in comp.iter_mut().enumerate() {
            *u = (a + b * face_position(&grid, axis, f))[axis];
        }
    }
    for kernel in [Kernel::Linear, Kernel::Quadratic] {
        let margin = if kernel == Kernel::Linear { 0.5 } else { 1.0 } * grid.dx;
        let ext = grid.extent();
        let interior = |x: Vec3| {
            (0..3).all(|d| x[d] > margin + 0.5 * grid.dx && x[d] < ext[d] - margin - 0.5 * grid.dx)
        };
        let mut v = vec![Vec3::ZERO; positions.len()];
        let mut c = [0, 1, 2].map(|_| vec![Vec3::ZERO; positions.len()]);
        let settings = G2pSettings {
            transfer: Transfer::Apic,
            flip_ratio: 0.0,
            kernel,
        };
        grid_to_particles(
            &grid,
            settings,
            &field,
            &field,
            &positions,
            &mut v,
            Some(&mut c),
        );
        let mut checked = 0;
        for (p, &x) in positions.iter().enumerate() {
            if !interior(x) {
                continue;
            }
            checked += 1;
            let exact = a + b * x;
            assert!(
                (v[p] - exact).abs().max_element() < 2e-5,
                "{kernel:?} p{p}: {} vs {exact}",
                v[p]
            );
            for (axis, c) in c.iter().enumerate() {
                let err = (c[p] - b.row(axis)).abs().max_element();
                assert!(
                    err < 2e-3,
                    "{kernel:?} p{p} axis {axis}: {} vs {}",
                    c[p],
                    b.row(axis)
                );
            }
        }
        assert!(
            checked > 100,
            "{kernel:?}: only {checked} interior particles"
        );

        let before: Vec<Vec3> = (0..positions.len())
            .map(|p| Vec3::splat(p as f32 * 1e-3))
            .collect();
        let mut after = before.clone();
        let flip = G2pSettings {
            transfer: Transfer::Flip,
            flip_ratio: 1.0,
            kernel,
        };
        grid_to_particles(&grid, flip, &field, &field, &positions, &mut after, None);
        assert_eq!(
            before, after,
            "{kernel:?}: pure FLIP with an unchanged grid must not touch particles"
        );
    }
}

/// Extrapolation fills unknown faces near known ones with their average: a uniform known region
/// spreads its value exactly, `layers` faces deep and no further.
#[test]
fn extrapolation_spreads_known_values_layer_by_layer() {
    let grid = Grid::new([13, 7, 5], 0.1);
    let mut vel = face_arrays(&grid);
    let mut valid = [0, 1, 2].map(|a| vec![0u8; grid.face_count(a)]);
    // Known: faces with i ≤ 2 (along x), value 1.5.
    for axis in 0..3 {
        let d = grid.face_dims(axis);
        for f in 0..grid.face_count(axis) {
            if f % d[0] <= 2 {
                vel[axis][f] = 1.5;
                valid[axis][f] = 1;
            } else {
                vel[axis][f] = -7.0; // stale garbage that must be overwritten or zeroed
            }
        }
    }
    let mut scratch = surge_cpu::extrapolate::ExtrapolateScratch::default();
    surge_cpu::extrapolate::extrapolate_velocity(&grid, 3, &mut vel, &mut valid, &mut scratch);
    for axis in 0..3 {
        let d = grid.face_dims(axis);
        for f in 0..grid.face_count(axis) {
            let i = f % d[0];
            let expected = if i <= 5 { 1.5 } else { 0.0 };
            assert_eq!(vel[axis][f], expected, "axis {axis} face {f} (i = {i})");
            assert_eq!(valid[axis][f], u8::from(i <= 5));
        }
    }
}

/// The whole projection on a random fluid/air pattern: after the solve and the gradient update the
/// divergence of every fluid cell is within the tolerance of the largest divergence before it.
#[test]
fn projection_removes_divergence_on_random_patterns() {
    let grid = Grid::new([13, 7, 5], 0.05);
    let mut state = 12345u64;
    let mut rand = || {
        state = surge_cpu::seed::splitmix64(state);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let cell_type: Vec<CellType> = (0..grid.cell_count())
        .map(|_| {
            if rand() < 0.7 {
                CellType::Fluid
            } else {
                CellType::Air
            }
        })
        .collect();
    let mut vel = face_arrays(&grid);
    for comp in &mut vel {
        for u in comp.iter_mut() {
            *u = rand() * 2.0 - 1.0;
        }
    }
    surge_cpu::boundary::enforce_solid_boundary(&grid, &cell_type, &mut vel);
    let (dt, rho) = (0.01, 1000.0);
    let mut rhs = Vec::new();
    let before = surge_cpu::divergence::pressure_rhs(&grid, &vel, &cell_type, rho, dt, &mut rhs);
    assert!(before > 1.0);
    for method in [
        PressureSolver::Pcg,
        PressureSolver::Rbgs,
        PressureSolver::Jacobi,
    ] {
        let system = surge_cpu::pressure::PoissonSystem::from_cell_types(&grid, &cell_type);
        let mut p = vec![0.0; grid.cell_count()];
        let params = surge_cpu::pressure::SolveParams {
            method,
            tolerance: 1e-6,
            max_iterations: 20_000,
            sor_omega: None,
        };
        let report =
            surge_cpu::pressure::solve(&system, &rhs, &mut p, &params, &mut Default::default());
        assert!(report.converged, "{method:?}: {report:?}");
        let mut v = vel.clone();
        let mut valid = [0, 1, 2].map(|a| vec![0u8; grid.face_count(a)]);
        surge_cpu::project::subtract_pressure_gradient(
            &grid, &cell_type, &p, dt, rho, &mut v, &mut valid,
        );
        let after = surge_cpu::divergence::max_divergence(&grid, &v, &cell_type);
        let roundoff = 8.0 * f64::from(f32::EPSILON) * 2.0 / f64::from(grid.dx);
        assert!(
            after <= 1e-6 * before + roundoff,
            "{method:?}: {after} vs before {before}"
        );
    }
}

/// G2P's trilinear fast path hands advection its first RK2 stage: the velocities it reports are the
/// field's trilinear samples at the particles, so advecting from them moves every particle to the
/// same bits as advecting from scratch (FLIP and PIC; the fast path covers the linear kernel only).
#[test]
fn g2p_sample_is_advections_first_stage_bit_for_bit() {
    use surge_cpu::advect::{advect_particles, advect_particles_from};
    use surge_cpu::g2p::{grid_to_particles_sampling, samples_trilinear};
    let scene = scene_13x7x5();
    let grid = scene.grid();
    // Particles everywhere, a few just inside the walls where the stencil clamps.
    let mut positions = surge_cpu::seed::seed_particles(&scene);
    positions.push(Vec3::new(1e-4, 1e-4, 1e-4));
    positions.push(Vec3::new(1.3 - 1e-4, 0.7 - 1e-4, 0.5 - 1e-4));
    let field: [Vec<f32>; 3] = [0, 1, 2].map(|a| {
        (0..grid.face_count(a))
            .map(|f| ((f * 7 + a * 3) as f32 * 0.61).sin())
            .collect()
    });
    let old: [Vec<f32>; 3] = [0, 1, 2].map(|a| field[a].iter().map(|v| 0.5 * v).collect());
    for transfer in [Transfer::Flip, Transfer::Pic] {
        let settings = G2pSettings {
            transfer,
            flip_ratio: 0.95,
            kernel: Kernel::Linear,
        };
        assert!(samples_trilinear(settings));
        let mut velocities = vec![Vec3::new(0.1, -0.2, 0.3); positions.len()];
        let mut sampled = vec![Vec3::NAN; positions.len()];
        grid_to_particles_sampling(
            &grid,
            settings,
            &field,
            &old,
            &positions,
            &mut velocities,
            None,
            Some(&mut sampled),
        );
        let (mut a, mut b) = (positions.clone(), positions.clone());
        advect_particles(&grid, &field, 0.05, &mut a);
        advect_particles_from(&grid, &field, 0.05, &mut b, Some(&sampled));
        let bits = |x: &[Vec3]| {
            x.iter()
                .map(|v| v.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(
            bits(&a),
            bits(&b),
            "{transfer:?}: reused first stage differs"
        );
        assert!(
            a.iter().zip(&positions).any(|(a, p)| a != p),
            "particles moved"
        );
    }
    assert!(!samples_trilinear(G2pSettings {
        transfer: Transfer::Apic,
        flip_ratio: 0.0,
        kernel: Kernel::Linear,
    }));
    assert!(!samples_trilinear(G2pSettings {
        transfer: Transfer::Flip,
        flip_ratio: 0.95,
        kernel: Kernel::Quadratic,
    }));
}
