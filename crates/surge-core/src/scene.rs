//! The scene model: plain documented structs with defaults (docs/ARCHITECTURE.md, "Command line,
//! scene and output"), and their validation.
//!
//! Serde lives only at the file boundary ([`crate::scene_file`]); these types are what the solvers use.

use crate::Grid;
use crate::emitter::{Emitter, Sink};
use crate::obstacle::Obstacle;

/// Largest particle count a scene may ask for: particle indices are `u32` on the GPU and
/// `2^31` leaves head room for counters and emitters.
pub const MAX_PARTICLES: u64 = 1 << 31;
/// Largest cell count a scene may ask for (cell indices are `u32` on the GPU).
pub const MAX_CELLS: u64 = 1 << 31;

/// A complete scene: the box domain, time stepping, physics, solver settings and the initial liquid.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Scene {
    /// The simulation box and its cells.
    pub domain: Domain,
    /// Frame rate, frame count and CFL number.
    pub time: TimeSettings,
    /// Gravity and material constants.
    pub physics: Physics,
    /// Transfer scheme, kernel, pressure solver and seeding.
    pub solver: SolverSettings,
    /// Boxes of liquid at rest at time 0.
    pub fluid: Vec<FluidBox>,
    /// Solid obstacles inside the domain (`[[obstacle]]`), see [`crate::obstacle`].
    pub obstacles: Vec<Obstacle>,
    /// Sources of liquid (`[[emitter]]`), see [`crate::emitter`].
    pub emitter: Vec<Emitter>,
    /// Drains (`[[sink]]`), see [`crate::emitter`].
    pub sink: Vec<Sink>,
}

/// The simulation box `[0, size]`, whose walls are solid.
#[derive(Clone, Debug, PartialEq)]
pub struct Domain {
    /// Extent of the box from the origin, metres.
    pub size: [f64; 3],
    /// Edge of the cubic cells, metres; `size / cell_size` must be whole numbers.
    pub cell_size: f64,
}

impl Default for Domain {
    fn default() -> Self {
        Self {
            size: [1.0, 1.0, 1.0],
            cell_size: 1.0 / 32.0,
        }
    }
}

/// Frame output rate and time stepping.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeSettings {
    /// Frames written per simulated second.
    pub fps: f64,
    /// Frames simulated after frame 0 (the initial state).
    pub frames: u32,
    /// The most cells a particle may cross in one substep.
    pub cfl: f64,
}

impl Default for TimeSettings {
    fn default() -> Self {
        Self {
            fps: 60.0,
            frames: 60,
            cfl: 1.0,
        }
    }
}

/// The default `physics.volume_correction` κ: the smallest that keeps the 10 s sloshing tank
/// within its < 1 % volume target with margin (−0.38 % at 0.01) while leaving the sloshing period
/// as it was (larger κ move so many particles per substep that the fine 96-cell wave is damped).
pub const DEFAULT_VOLUME_CORRECTION: f64 = 0.01;

/// Body force and material.
#[derive(Clone, Debug, PartialEq)]
pub struct Physics {
    /// Gravitational acceleration, m/s².
    pub gravity: [f64; 3],
    /// Liquid density, kg/m³ (scales the pressure, in Pa).
    pub density: f64,
    /// Kinematic viscosity, m²/s (0 = inviscid). Solved implicitly (backward Euler), so any value is
    /// stable at the CFL time step.
    pub viscosity: f64,
    /// How viscous liquid meets the domain walls and solid cells (ignored when `viscosity` is 0).
    pub viscous_walls: WallSlip,
    /// Volume correction stiffness κ in [0, 1] (0 = off; default [`DEFAULT_VOLUME_CORRECTION`]):
    /// each substep, just before G2P, the particle counts of the liquid's cells are evened out by
    /// the fraction κ of their excess over `solver.particles_per_cell` (or, inside the liquid, of
    /// their deficit), by a second pressure-like solve whose gradient moves positions, not
    /// velocities (docs/NUMERICS.md, "Volume correction"; `surge_cpu::volume`), so FLIP keeps its
    /// volume.
    pub volume_correction: f64,
    /// Surface tension coefficient σ, N/m (0 = none; water against air is 0.072): the liquid's
    /// pressure jumps by σκ across its surface, κ the surface's mean curvature (twice it for a
    /// sphere: 2/R), placed at the surface by the ghost-fluid boundary, so it needs
    /// `solver.free_surface = "ghost_fluid"`; the substeps also keep below the capillary limit
    /// √(ρΔx³/(2πσ)) (docs/NUMERICS.md, "Surface tension"; `surge_cpu::tension`).
    pub surface_tension: f64,
}

/// The tangential boundary condition of viscous flow at solids. The normal velocity at a solid is
/// the solid's either way; this only decides whether the wall drags the liquid along it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum WallSlip {
    /// No slip: the liquid's velocity at the wall is the wall's (0), so walls drag on it (honey
    /// sticks to the floor).
    #[default]
    NoSlip,
    /// Free slip: no shear stress at the wall; the tangential velocity slides freely.
    FreeSlip,
}

impl Default for Physics {
    fn default() -> Self {
        Self {
            gravity: [0.0, -9.81, 0.0],
            density: 1000.0,
            viscosity: 0.0,
            viscous_walls: WallSlip::NoSlip,
            volume_correction: DEFAULT_VOLUME_CORRECTION,
            surface_tension: 0.0,
        }
    }
}

/// Particle ↔ grid transfer scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Transfer {
    /// Particle-in-cell: particles take the grid velocity (stable, dissipative).
    Pic,
    /// FLIP blended with PIC by `flip_ratio`.
    #[default]
    Flip,
    /// Affine particle-in-cell (Jiang et al. 2015).
    Apic,
}

/// Interpolation kernel of the transfers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Kernel {
    /// Trilinear hat function, support of one cell each side.
    #[default]
    Linear,
    /// Quadratic B-spline, support of 1.5 cells each side.
    Quadratic,
}

/// Pressure Poisson solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PressureSolver {
    /// Plain Jacobi iteration.
    Jacobi,
    /// Red-black Gauss–Seidel with successive over-relaxation.
    Rbgs,
    /// Conjugate gradient preconditioned by modified incomplete Cholesky, MIC(0) (the GPU
    /// backend preconditions with the diagonal instead).
    Pcg,
    /// Conjugate gradient preconditioned by one geometric multigrid V-cycle per iteration
    /// (McAdams, Sifakis & Teran 2010).
    Mgpcg,
    /// The faster of `pcg` and `mgpcg` for the backend and problem (the default): `mgpcg` on the
    /// GPU; on the CPU, per solve, `pcg` for systems of fewer than [`AUTO_MGPCG_UNKNOWNS`]
    /// unknowns and `mgpcg` from there up. Both stop at the same tolerance.
    #[default]
    Auto,
}

/// Unknowns (fluid cells) from which [`PressureSolver::Auto`] picks `mgpcg` on the CPU backend.
///
/// Measured on dam-break states (one thread, best of 15 solves to 1e-5, 2-core VM): 15,457
/// unknowns, MIC(0)-PCG 3.5 ms vs MGPCG 4.6 ms; 30,131 unknowns, 9.8 vs 8.4 ms; 121,724 unknowns,
/// 82 vs 52 ms. Below the crossover a V-cycle over the whole grid costs more than the extra CG
/// iterations over the liquid's cells alone.
pub const AUTO_MGPCG_UNKNOWNS: usize = 22_000;

impl PressureSolver {
    /// The solver the GPU backend runs for this setting: `Auto` is `mgpcg` (on a GPU its V-cycle
    /// costs a few dozen dispatches, against hundreds of Jacobi-preconditioned CG iterations).
    pub fn on_gpu(self) -> Self {
        match self {
            Self::Auto => Self::Mgpcg,
            other => other,
        }
    }

    /// The solver the CPU backend runs for a system of `unknowns` unknowns.
    pub fn on_cpu(self, unknowns: usize) -> Self {
        match self {
            Self::Auto if unknowns >= AUTO_MGPCG_UNKNOWNS => Self::Mgpcg,
            Self::Auto => Self::Pcg,
            other => other,
        }
    }

    /// The name used in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Jacobi => "jacobi",
            Self::Rbgs => "rbgs",
            Self::Pcg => "pcg",
            Self::Mgpcg => "mgpcg",
            Self::Auto => "auto",
        }
    }
}

/// Where the pressure solve puts the free surface's condition p = 0 (docs/NUMERICS.md, "The free
/// surface boundary").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FreeSurface {
    /// p = 0 at the centre of the first air cell (first order: the surface's position is known
    /// only to the cell, so a wave's restoring force changes only as particles cross cells).
    CellCentre,
    /// p = 0 at the liquid surface between a fluid and an air cell centre, at the fraction
    /// θ = φ_fluid/(φ_fluid − φ_air) of a particle level set sampled at the cell centres (the
    /// ghost-fluid method of Gibou et al. 2002 and Enright et al. 2003, second order). The
    /// default.
    #[default]
    GhostFluid,
}

impl FreeSurface {
    /// The name used in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Self::CellCentre => "cell_centre",
            Self::GhostFluid => "ghost_fluid",
        }
    }
}

/// Numerical settings of the solver.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverSettings {
    /// Transfer scheme.
    pub transfer: Transfer,
    /// FLIP share of the blend used by [`Transfer::Flip`]: 1 pure FLIP, 0 pure PIC.
    pub flip_ratio: f64,
    /// Interpolation kernel of P2G and G2P.
    pub kernel: Kernel,
    /// Pressure solver.
    pub pressure: PressureSolver,
    /// Relative residual at which the pressure solve stops: `‖r‖∞ ≤ tolerance·‖b‖∞`.
    pub tolerance: f64,
    /// Iteration cap of the pressure solve.
    pub max_iterations: u32,
    /// Over-relaxation factor of `rbgs`; `None` picks `2/(1 + sin(π/n))` for the largest dimension n.
    pub sor_omega: Option<f64>,
    /// Where the free surface's p = 0 sits: the first air cell's centre or (ghost fluid) the
    /// level set's zero between the cell centres.
    pub free_surface: FreeSurface,
    /// Particles seeded in every liquid cell (a cube such as 8 or 27 gives a stratified pattern).
    pub particles_per_cell: u32,
    /// Whether seeding jitters the particles near the liquid's free surface too. `false` (the
    /// default) puts those within [`crate::seed::surface_band_cells`] cells of it at their
    /// sub-cell centres, so that a level surface seeds a level level set and still water stays
    /// still; deeper particles are jittered either way (`crate::seed`).
    pub jitter_surface: bool,
    /// Seed of the counter-based hash that jitters the particles.
    pub seed: u64,
    /// Most particles alive at once; `None`: [`Scene::max_particles`] picks a bound that emitters
    /// never reach.
    pub max_particles: Option<u64>,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            transfer: Transfer::Flip,
            flip_ratio: 0.97,
            kernel: Kernel::Linear,
            pressure: PressureSolver::Auto,
            tolerance: 1e-5,
            max_iterations: 1000,
            sor_omega: None,
            free_surface: FreeSurface::GhostFluid,
            particles_per_cell: 8,
            jitter_surface: false,
            seed: 1,
            max_particles: None,
        }
    }
}

/// An axis-aligned box of liquid at rest, world metres.
#[derive(Clone, Debug, PartialEq)]
pub struct FluidBox {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
}

/// One problem found by [`Scene::validate`], named by its key path (`domain.cell_size`, `fluid[1].max`).
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Dotted key path, the way it is written in the scene file.
    pub key: String,
    /// What is wrong, with the offending value.
    pub message: String,
}

impl Problem {
    pub(crate) fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

/// Relative tolerance within which `size / cell_size` must be a whole number.
const WHOLE_TOLERANCE: f64 = 1e-6;

impl Scene {
    /// The built-in default scene: a dam break, a column of water released in a thin tank.
    /// It is also shipped as `examples/scenes/dam_break.toml` and finishes in well under a minute.
    pub fn dam_break() -> Self {
        Self {
            domain: Domain {
                size: [0.8, 0.4, 0.2],
                cell_size: 0.01,
            },
            time: TimeSettings {
                fps: 30.0,
                frames: 60,
                cfl: 1.0,
            },
            physics: Physics::default(),
            solver: SolverSettings::default(),
            fluid: vec![FluidBox {
                min: [0.0, 0.0, 0.0],
                max: [0.25, 0.3, 0.2],
            }],
            obstacles: Vec::new(),
            emitter: Vec::new(),
            sink: Vec::new(),
        }
    }

    /// Cells along each axis, rounding `size / cell_size` (validated to be whole).
    pub fn cells(&self) -> [usize; 3] {
        self.domain
            .size
            .map(|s| (s / self.domain.cell_size).round().max(0.0) as usize)
    }

    /// The MAC grid of the domain.
    pub fn grid(&self) -> Grid {
        Grid::new(self.cells(), self.domain.cell_size as f32)
    }

    /// Upper bound of the particles that seeding creates: liquid cells (boxes clipped to the
    /// domain, overlaps counted twice) times `particles_per_cell`.
    pub fn estimated_particles(&self) -> u64 {
        let h = self.domain.cell_size;
        let cells: f64 = self
            .fluid
            .iter()
            .map(|b| {
                (0..3)
                    .map(|a| {
                        let lo = b.min[a].max(0.0);
                        let hi = b.max[a].min(self.domain.size[a]);
                        ((hi - lo) / h).ceil().max(0.0) + 1.0
                    })
                    .product::<f64>()
            })
            .sum();
        (cells * f64::from(self.solver.particles_per_cell)).min(u64::MAX as f64) as u64
    }

    /// Host memory the CPU backend needs for this scene, bytes: [`crate::memory::host_estimate`]
    /// at the particle capacity [`Self::max_particles`].
    pub fn estimated_host_bytes(&self) -> u64 {
        crate::memory::host_estimate(self, self.max_particles()).total()
    }

    /// Every problem of the scene, in key order; empty when it is valid.
    ///
    /// `memory_budget` (bytes), when given, refuses scenes whose estimated host memory exceeds it.
    pub fn validate(&self, memory_budget: Option<u64>) -> Vec<Problem> {
        let mut p = Vec::new();
        let d = &self.domain;
        let size_ok =
            finite3(&mut p, "domain.size", d.size) && positive3(&mut p, "domain.size", d.size);
        let cell_ok = finite(&mut p, "domain.cell_size", d.cell_size)
            && positive(&mut p, "domain.cell_size", d.cell_size);
        if size_ok && cell_ok {
            for a in 0..3 {
                let n = d.size[a] / d.cell_size;
                if (n - n.round()).abs() > WHOLE_TOLERANCE * n.max(1.0) || n.round() < 1.0 {
                    p.push(Problem::new(
                        "domain.size",
                        format!(
                            "size[{a}] / cell_size = {} / {} = {n} is not a whole number of cells",
                            d.size[a], d.cell_size
                        ),
                    ));
                }
            }
            let cells: f64 = (0..3).map(|a| (d.size[a] / d.cell_size).round()).product();
            if cells > MAX_CELLS as f64 {
                p.push(Problem::new(
                    "domain.cell_size",
                    format!("{cells:.0} cells exceed the limit of {MAX_CELLS}"),
                ));
            }
        }

        let t = &self.time;
        if finite(&mut p, "time.fps", t.fps) {
            positive(&mut p, "time.fps", t.fps);
        }
        if finite(&mut p, "time.cfl", t.cfl) {
            positive(&mut p, "time.cfl", t.cfl);
        }

        let ph = &self.physics;
        finite3(&mut p, "physics.gravity", ph.gravity);
        if finite(&mut p, "physics.density", ph.density) {
            positive(&mut p, "physics.density", ph.density);
        }
        if finite(&mut p, "physics.viscosity", ph.viscosity) && ph.viscosity < 0.0 {
            p.push(Problem::new(
                "physics.viscosity",
                format!("must not be negative, got {}", ph.viscosity),
            ));
        }
        if finite(&mut p, "physics.volume_correction", ph.volume_correction)
            && !(0.0..=1.0).contains(&ph.volume_correction)
        {
            p.push(Problem::new(
                "physics.volume_correction",
                format!("must lie in [0, 1], got {}", ph.volume_correction),
            ));
        }
        if finite(&mut p, "physics.surface_tension", ph.surface_tension) {
            if ph.surface_tension < 0.0 {
                p.push(Problem::new(
                    "physics.surface_tension",
                    format!("must not be negative, got {}", ph.surface_tension),
                ));
            } else if ph.surface_tension > 0.0
                && self.solver.free_surface != FreeSurface::GhostFluid
            {
                p.push(Problem::new(
                    "physics.surface_tension",
                    format!(
                        "{} N/m needs the surface placed between the cells, which solver.free_surface = \"{}\" does not do: set solver.free_surface = \"ghost_fluid\" (the default) or remove the key",
                        ph.surface_tension,
                        self.solver.free_surface.name()
                    ),
                ));
            }
        }

        let s = &self.solver;
        if finite(&mut p, "solver.flip_ratio", s.flip_ratio) && !(0.0..=1.0).contains(&s.flip_ratio)
        {
            p.push(Problem::new(
                "solver.flip_ratio",
                format!("must lie in [0, 1], got {}", s.flip_ratio),
            ));
        }
        if finite(&mut p, "solver.tolerance", s.tolerance)
            && !(s.tolerance > 0.0 && s.tolerance < 1.0)
        {
            p.push(Problem::new(
                "solver.tolerance",
                format!("must lie in (0, 1), got {}", s.tolerance),
            ));
        }
        if s.max_iterations == 0 {
            p.push(Problem::new("solver.max_iterations", "must be at least 1"));
        }
        if let Some(w) = s.sor_omega
            && finite(&mut p, "solver.sor_omega", w)
            && !(w > 0.0 && w < 2.0)
        {
            p.push(Problem::new(
                "solver.sor_omega",
                format!("must lie in (0, 2) for SOR to converge, got {w}"),
            ));
        }
        if s.particles_per_cell == 0 || s.particles_per_cell > 64 {
            p.push(Problem::new(
                "solver.particles_per_cell",
                format!("must lie in 1..=64, got {}", s.particles_per_cell),
            ));
        }

        if self.fluid.is_empty() && self.emitter.is_empty() {
            p.push(Problem::new(
                "fluid",
                "the scene needs at least one [[fluid]] box or [[emitter]]",
            ));
        }
        for (n, b) in self.fluid.iter().enumerate() {
            let key = |k: &str| format!("fluid[{n}].{k}");
            let ok = finite3(&mut p, &key("min"), b.min) & finite3(&mut p, &key("max"), b.max);
            if !ok {
                continue;
            }
            if (0..3).any(|a| b.max[a] <= b.min[a]) {
                p.push(Problem::new(
                    key("max"),
                    format!(
                        "box is empty: max {:?} must exceed min {:?} on every axis",
                        b.max, b.min
                    ),
                ));
                continue;
            }
            if size_ok {
                let slack = 1e-9 * d.size.iter().cloned().fold(0.0, f64::max);
                if (0..3).any(|a| b.min[a] < -slack) {
                    p.push(Problem::new(
                        key("min"),
                        format!("{:?} lies outside the domain [0, {:?}]", b.min, d.size),
                    ));
                }
                if (0..3).any(|a| b.max[a] > d.size[a] + slack) {
                    p.push(Problem::new(
                        key("max"),
                        format!("{:?} lies outside the domain [0, {:?}]", b.max, d.size),
                    ));
                }
            }
        }

        crate::obstacle_file::validate(&self.obstacles, &mut p);
        crate::emitter::validate(self, size_ok, &mut p);

        if size_ok && cell_ok && p.is_empty() {
            let n = self.estimated_particles();
            let max = self.max_particles();
            if n > MAX_PARTICLES {
                p.push(Problem::new(
                    "solver.particles_per_cell",
                    format!("the scene seeds about {n} particles, more than the limit of {MAX_PARTICLES}"),
                ));
            } else if max > MAX_PARTICLES {
                p.push(Problem::new(
                    "solver.max_particles",
                    format!(
                        "the emitters can add up to {max} particles over the scene's frames, more than the limit of {MAX_PARTICLES}: declare a smaller solver.max_particles"
                    ),
                ));
            } else if let Some(budget) = memory_budget {
                let estimate = crate::memory::host_estimate(self, max);
                let need = estimate.total();
                if need > budget {
                    p.push(Problem::new(
                        "domain.cell_size",
                        format!(
                            "the scene needs about {} of memory ({} particles, {} cells: {}), more than the memory budget of {}",
                            human_bytes(need),
                            max,
                            self.cells().iter().product::<usize>(),
                            estimate.describe(),
                            human_bytes(budget)
                        ),
                    ));
                }
            }
        }
        p
    }
}

const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

/// `bytes` in GiB, MiB or KiB, whichever keeps the figure at least 1, so that a small budget and
/// an estimate just above it do not print as the same number.
pub fn human_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= GIB {
        format!("{:.2} GiB", b / GIB)
    } else if b >= 1024.0 * 1024.0 {
        format!("{:.1} MiB", b / (1024.0 * 1024.0))
    } else {
        format!("{:.1} KiB", b / 1024.0)
    }
}

pub(crate) fn finite(p: &mut Vec<Problem>, key: &str, x: f64) -> bool {
    if x.is_finite() {
        true
    } else {
        p.push(Problem::new(
            key,
            format!("must be a finite number, got {x}"),
        ));
        false
    }
}

pub(crate) fn finite3(p: &mut Vec<Problem>, key: &str, x: [f64; 3]) -> bool {
    if x.iter().all(|v| v.is_finite()) {
        true
    } else {
        p.push(Problem::new(
            key,
            format!("must hold finite numbers, got {x:?}"),
        ));
        false
    }
}

fn positive(p: &mut Vec<Problem>, key: &str, x: f64) -> bool {
    if x > 0.0 {
        true
    } else {
        p.push(Problem::new(key, format!("must be positive, got {x}")));
        false
    }
}

fn positive3(p: &mut Vec<Problem>, key: &str, x: [f64; 3]) -> bool {
    if x.iter().all(|&v| v > 0.0) {
        true
    } else {
        p.push(Problem::new(
            key,
            format!("must be positive on every axis, got {x:?}"),
        ));
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scene_is_valid() {
        assert_eq!(Scene::dam_break().validate(None), vec![]);
        assert_eq!(Scene::dam_break().cells(), [80, 40, 20]);
    }

    #[test]
    fn problems_name_their_keys() {
        let mut s = Scene::dam_break();
        s.domain.cell_size = 0.03;
        s.solver.flip_ratio = 2.0;
        s.fluid[0].max[1] = 5.0;
        let keys: Vec<_> = s.validate(None).into_iter().map(|p| p.key).collect();
        assert_eq!(
            keys,
            [
                "domain.size",
                "domain.size",
                "domain.size",
                "solver.flip_ratio",
                "fluid[0].max"
            ]
        );
    }

    #[test]
    fn memory_budget_is_enforced() {
        let s = Scene::dam_break();
        assert!(s.validate(Some(1 << 40)).is_empty());
        let p = s.validate(Some(1024));
        assert_eq!(p.len(), 1);
        assert!(p[0].message.contains("memory"), "{}", p[0].message);
    }
}
