//! The validation cases (docs/NUMERICS.md, "Validation cases") as scenes, initial particles and the
//! analysis that turns a run into the figure theory predicts. Both backends' test suites run these
//! same cases with the same thresholds; `surge bench` and users reproducing the validation can too.

use glam::Vec3;

use crate::{FluidBox, Scene};

/// Standard gravity, m/s².
pub const G: f64 = 9.81;

/// A box domain of `size` (m) with `dx` (m) cells and one liquid box from the origin to `fluid_max`,
/// the other settings as in the default dam break.
pub fn tank(size: [f64; 3], dx: f64, fluid_max: [f64; 3]) -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = size;
    s.domain.cell_size = dx;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: fluid_max,
    }];
    s
}

/// A still pool pierced by an obstacle: 24 × 12 × 8 cells of 1 cm, the liquid 6 cells deep, around
/// a sphere of radius 2 cm whose centre lies a cell below the surface, under the ghost-fluid
/// surface, 30 fps. The case of the level set beside a solid that breaks the surface
/// (docs/NUMERICS.md, "The free surface boundary"), on both backends.
pub fn piercing_sphere_pool() -> Scene {
    let mut scene = tank([0.24, 0.12, 0.08], 0.01, [0.24, 0.06, 0.08]);
    scene.solver.free_surface = crate::FreeSurface::GhostFluid;
    scene.time.fps = 30.0;
    scene.obstacles = vec![crate::Obstacle {
        shape: crate::ObstacleShape::Sphere { radius: 0.02 },
        center: [0.08, 0.05, 0.04],
        rotation: [0.0; 3],
        keyframes: vec![],
    }];
    scene
}

/// The obstacles of the still pools [`piercing_sphere_pool`]'s tank holds besides its sphere, by
/// name (each replaces the sphere): boxes piercing the surface (axis-aligned, turned 30° about the
/// vertical, tilted), a box's level top one and half a cell under the surface (and one 18 cells
/// long), a vertical
/// cylinder 2 cells from the side walls and a sphere beside a wall. Each failed a measure of the
/// ghost-fluid level set beside solids before it was taken (docs/NUMERICS.md, "The free surface
/// boundary").
pub fn still_pool_obstacles() -> Vec<(&'static str, crate::Obstacle)> {
    let solid = |shape, center, rotation| crate::Obstacle {
        shape,
        center,
        rotation,
        keyframes: vec![],
    };
    let block =
        |center, size, rotation| solid(crate::ObstacleShape::Box { size }, center, rotation);
    vec![
        (
            "box",
            block([0.08, 0.05, 0.04], [0.04, 0.06, 0.04], [0.0; 3]),
        ),
        (
            "box turned 30° about the vertical",
            block([0.08, 0.05, 0.04], [0.04, 0.06, 0.04], [0.0, 30.0, 0.0]),
        ),
        (
            "tilted box",
            block([0.08, 0.05, 0.04], [0.04, 0.06, 0.04], [20.0, 0.0, 10.0]),
        ),
        (
            "box top a cell under",
            block([0.08, 0.025, 0.04], [0.06, 0.05, 0.04], [0.0; 3]),
        ),
        (
            "box top a cell under, 18 cells long",
            block([0.12, 0.025, 0.04], [0.18, 0.05, 0.04], [0.0; 3]),
        ),
        (
            "box top half a cell under",
            block([0.08, 0.0275, 0.04], [0.06, 0.055, 0.04], [0.0; 3]),
        ),
        (
            "vertical cylinder",
            solid(
                crate::ObstacleShape::Cylinder {
                    radius: 0.02,
                    height: 0.1,
                    axis: crate::Axis::Y,
                },
                [0.1, 0.05, 0.04],
                [0.0; 3],
            ),
        ),
        (
            "sphere beside a wall",
            solid(
                crate::ObstacleShape::Sphere { radius: 0.025 },
                [0.1, 0.055, 0.033],
                [0.0; 3],
            ),
        ),
    ]
}

/// docs/NUMERICS.md, "Validation cases", case 3: a standing wave in a tank of length `length`,
/// still depth `depth`, surface η = a cos(kx), k = π/L, released from rest.
#[derive(Clone, Debug)]
pub struct Sloshing {
    /// The tank (two cells deep, 1.5 × the depth high), frames at 400 fps.
    pub scene: Scene,
    /// Particles: 2×2×2 per cell at the sub-cell centres, below the surface.
    pub positions: Vec<Vec3>,
    /// Tank length L, m.
    pub length: f64,
    /// Still depth h, m.
    pub depth: f64,
}

impl Sloshing {
    /// The 0.1 m tank filled 0.05 m deep with `cells` cells across and amplitude `amplitude` (m).
    pub fn new(cells: usize, amplitude: f64) -> Self {
        let (length, depth) = (0.1f64, 0.05f64);
        let dx = length / cells as f64;
        let mut scene = tank(
            [length, 1.5 * depth, 2.0 * dx],
            dx,
            [length, depth, 2.0 * dx],
        );
        scene.time.fps = 400.0;
        let k = std::f64::consts::PI / length;
        let [nx, ny, nz] = scene.cells();
        let mut positions = Vec::new();
        for kz in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    for s in 0..8 {
                        let c =
                            |cell: usize, sub: usize| (cell as f64 + 0.25 + 0.5 * sub as f64) * dx;
                        let (x, y, z) = (c(i, s % 2), c(j, (s / 2) % 2), c(kz, s / 4));
                        if y < depth + amplitude * (k * x).cos() {
                            positions.push(Vec3::new(x as f32, y as f32, z as f32));
                        }
                    }
                }
            }
        }
        Self {
            scene,
            positions,
            length,
            depth,
        }
    }

    /// Linear theory's first-mode period, T = 2π/√(g k tanh(k h)), s.
    pub fn linear_period(&self) -> f64 {
        let k = std::f64::consts::PI / self.length;
        2.0 * std::f64::consts::PI / (G * k * (k * self.depth).tanh()).sqrt()
    }

    /// The centre of mass x of `positions` relative to the tank's middle, m: it oscillates with the
    /// first mode.
    pub fn signal(&self, positions: &[Vec3]) -> f64 {
        positions.iter().map(|x| f64::from(x.x)).sum::<f64>() / positions.len() as f64
            - self.length / 2.0
    }
}

/// The period of a signal sampled as (time, value) pairs, from its zero crossings (linearly
/// interpolated; successive crossings are half a period apart). `None` with fewer than four.
pub fn period_from_zero_crossings(samples: &[(f64, f64)]) -> Option<f64> {
    let mut crossings = Vec::new();
    for w in samples.windows(2) {
        let ((t0, x0), (t1, x1)) = (w[0], w[1]);
        if x0 != 0.0 && x0.signum() != x1.signum() {
            crossings.push(t0 + (t1 - t0) * x0 / (x0 - x1));
        }
    }
    (crossings.len() >= 4).then(|| {
        2.0 * (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
    })
}

/// docs/NUMERICS.md, "Validation cases", case 5: the 2D box mode u = U sin(kx)cos(ky), v = −U
/// cos(kx)sin(ky), k = π/L, on a 32×32-cell unit square one cell deep, without gravity.
#[derive(Clone, Debug)]
pub struct BoxMode {
    /// The domain, full of liquid, no gravity, pressure tolerance 1e-8.
    pub scene: Scene,
    /// Peak speed U, m/s.
    pub speed: f32,
    /// The time step that moves the peak particle 0.1 cell, s.
    pub dt: f64,
}

impl BoxMode {
    /// Steps the damping test runs.
    pub const STEPS: u32 = 100;
    /// Predicted kinetic energy left after [`Self::STEPS`] pure-PIC steps (sinc⁴ filter per axis).
    pub const PIC_ENERGY_LEFT: f64 = 0.526;

    /// The case.
    pub fn new() -> Self {
        let n = 32;
        let dx = 1.0 / f64::from(n);
        let mut scene = tank([1.0, 1.0, dx], dx, [1.0, 1.0, dx]);
        scene.physics.gravity = [0.0; 3];
        scene.solver.tolerance = 1e-8;
        let speed = 0.01f32;
        Self {
            scene,
            speed,
            dt: 0.1 * dx / f64::from(speed),
        }
    }

    /// The mode's velocity at `x`, m/s.
    pub fn velocity(&self, x: Vec3) -> Vec3 {
        let k = std::f32::consts::PI;
        let u = self.speed;
        Vec3::new(
            u * (k * x.x).sin() * (k * x.y).cos(),
            -u * (k * x.x).cos() * (k * x.y).sin(),
            0.0,
        )
    }

    /// Checks the energies left after [`Self::STEPS`] steps of PIC, FLIP 0.97 and APIC against
    /// docs/NUMERICS.md, "Validation cases", case 5: PIC's decay rate within 10 % of the
    /// prediction, FLIP and APIC losing less than a fifth of what PIC loses. Returns what failed.
    pub fn check(pic: f64, flip: f64, apic: f64) -> Result<(), String> {
        let predicted = Self::PIC_ENERGY_LEFT;
        let rate_err = (pic.ln() / predicted.ln() - 1.0).abs();
        if rate_err >= 0.10 {
            return Err(format!(
                "PIC kept {pic}, predicted {predicted} (rate off by {:.1} %)",
                rate_err * 100.0
            ));
        }
        if !(1.0 - flip < 0.2 * (1.0 - pic) && flip > 0.95 && flip < 1.0 + 1e-3) {
            return Err(format!("FLIP kept {flip} (PIC {pic})"));
        }
        if 1.0 - apic >= 0.2 * (1.0 - pic) {
            return Err(format!("APIC kept only {apic} (PIC {pic})"));
        }
        Ok(())
    }
}

impl Default for BoxMode {
    fn default() -> Self {
        Self::new()
    }
}

/// Kinetic energy per unit mass of particles with velocities `v`, J/kg summed.
pub fn kinetic_energy(v: &[Vec3]) -> f64 {
    v.iter().map(|v| 0.5 * f64::from(v.length_squared())).sum()
}

/// Water against air, N/m: the surface tension of the capillary cases.
pub const WATER_SIGMA: f64 = 0.072;

/// The zero-gravity box of the surface tension cases (docs/NUMERICS.md, "Surface tension"):
/// `cells` cells of `dx` m, all of it one liquid box (the cases seed their own particles), the
/// ghost-fluid surface, surface tension `sigma` (N/m) and no volume correction, so that nothing
/// but the flow moves the particles.
pub fn capillary_box(cells: [usize; 3], dx: f64, sigma: f64) -> Scene {
    let size = cells.map(|n| n as f64 * dx);
    let mut s = tank(size, dx, size);
    s.physics.gravity = [0.0; 3];
    s.physics.surface_tension = sigma;
    s.physics.volume_correction = 0.0;
    s.solver.free_surface = crate::FreeSurface::GhostFluid;
    s
}

/// Particles 2×2×2 a cell at the sub-cell centres of the grid of `scene` where `inside` holds.
pub fn sub_cell_lattice(scene: &Scene, inside: impl Fn(Vec3) -> bool) -> Vec<Vec3> {
    let [nx, ny, nz] = scene.cells();
    let dx = scene.domain.cell_size as f32;
    let mut out = Vec::new();
    for k in 0..2 * nz {
        for j in 0..2 * ny {
            for i in 0..2 * nx {
                let x = Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * (0.5 * dx);
                if inside(x) {
                    out.push(x);
                }
            }
        }
    }
    out
}

/// Particles 2 a cell along x and z at the sub-cell centres, in columns from the floor to the
/// surface height `eta(x)` (m), each column's particles spaced evenly so that its top particle lies
/// half a spacing below the surface: a smooth surface, where [`sub_cell_lattice`]'s layers would
/// leave a staircase of half-cell steps whose corners' curvature is far above a gentle wave's.
pub fn sub_cell_columns(scene: &Scene, eta: impl Fn(f32) -> f32) -> Vec<Vec3> {
    let [nx, _, nz] = scene.cells();
    let dx = scene.domain.cell_size as f32;
    let mut out = Vec::new();
    for k in 0..2 * nz {
        for i in 0..2 * nx {
            let (x, z) = ((i as f32 + 0.5) * 0.5 * dx, (k as f32 + 0.5) * 0.5 * dx);
            let h = eta(x);
            let layers = (h / (0.5 * dx)).round().max(1.0) as usize;
            let spacing = h / layers as f32;
            for m in 0..layers {
                out.push(Vec3::new(x, (m as f32 + 0.5) * spacing, z));
            }
        }
    }
    out
}

/// docs/NUMERICS.md, "Surface tension": a standing capillary wave in zero gravity, a 1 cm tank
/// `cells` cells across and two deep, filled 1 cm deep, its surface raised to η = a·cos(kx),
/// k = π/L, a = 1.5 cells, released from rest; frames at 400 fps.
#[derive(Clone, Debug)]
pub struct CapillaryWave {
    /// The tank (1.5 × the depth high).
    pub scene: Scene,
    /// Particles in columns under the surface ([`sub_cell_columns`]).
    pub positions: Vec<Vec3>,
    /// Tank length L, m.
    pub length: f64,
    /// Still depth h, m.
    pub depth: f64,
}

impl CapillaryWave {
    /// The case at `cells` cells across (a multiple of 2), water's surface tension.
    pub fn new(cells: usize) -> Self {
        let (length, depth) = (0.01f64, 0.01f64);
        let dx = length / cells as f64;
        let mut scene = capillary_box([cells, cells * 3 / 2, 2], dx, WATER_SIGMA);
        scene.time.fps = 400.0;
        let k = std::f64::consts::PI / length;
        let a = 1.5 * dx;
        let positions = sub_cell_columns(&scene, |x| (depth + a * (k * f64::from(x)).cos()) as f32);
        Self {
            scene,
            positions,
            length,
            depth,
        }
    }

    /// Linear theory's first-mode period, T = 2π/ω, ω² = (σk³/ρ)·tanh(kh), s.
    pub fn linear_period(&self) -> f64 {
        let k = std::f64::consts::PI / self.length;
        let p = &self.scene.physics;
        let omega = (p.surface_tension * k.powi(3) / p.density * (k * self.depth).tanh()).sqrt();
        2.0 * std::f64::consts::PI / omega
    }

    /// The centre of mass x of `positions` relative to the tank's middle, m: it oscillates with the
    /// first mode.
    pub fn signal(&self, positions: &[Vec3]) -> f64 {
        positions.iter().map(|x| f64::from(x.x)).sum::<f64>() / positions.len() as f64
            - self.length / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_figures() {
        let s = Sloshing::new(48, 0.005);
        assert!((s.linear_period() - 0.37372).abs() < 1e-4);
        let samples: Vec<(f64, f64)> = (0..400)
            .map(|n| {
                (
                    n as f64 * 0.01,
                    (n as f64 * 0.01 * 2.0 * std::f64::consts::PI / 0.5).cos(),
                )
            })
            .collect();
        let t = period_from_zero_crossings(&samples).expect("crossings");
        assert!((t - 0.5).abs() < 1e-3, "{t}");
        assert!(BoxMode::check(0.5225, 0.9749, 0.9882).is_ok());
        assert!(BoxMode::check(0.8, 0.9749, 0.9882).is_err());
    }
}
