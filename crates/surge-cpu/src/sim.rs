//! The simulation driver: the three variable sets, the substep as one straight-line function, and
//! CFL-limited substepping that lands every frame exactly on `k / fps`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use surge_core::{CellType, FrameStats, FreeSurface, Grid, Scene, Transfer};

use crate::advect::advect_particles_from;
use crate::bin::bin_particles;
use crate::boundary::enforce_solid_boundary;
use crate::classify::classify_cells;
use crate::divergence::{max_divergence, pressure_rhs};
use crate::extrapolate::extrapolate_velocity;
use crate::field::{FieldBuffers, ScratchBuffers};
use crate::forces::apply_gravity;
use crate::g2p::{G2pSettings, grid_to_particles_sampling, samples_trilinear};
use crate::ghost::Interface;
use crate::p2g::{P2gParticles, particles_to_grid};
use crate::pressure::{SolveParams, solve};
use crate::project::subtract_pressure_gradient_ghost;
use crate::reorder::ParticleOrder;
use crate::seed::seed_particles;
use crate::solid::SolidField;
use crate::viscosity::{ViscositySettings, apply_viscosity};

mod state;

/// Errors of the CPU backend.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CpuError {
    /// The scene did not validate.
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    /// The simulation blew up: a NaN/Inf appeared.
    #[error("simulation unstable at frame {frame}, substep {substep}, after pass `{pass}`: {what}")]
    Unstable {
        /// Frame being computed.
        frame: u32,
        /// Substep within that frame (0-based).
        substep: u32,
        /// The pass after which it was detected.
        pass: &'static str,
        /// What was seen.
        what: String,
    },
    /// [`CpuSimulation::move_obstacle`] was given an obstacle the scene does not have.
    #[error("cannot move obstacle {index}: the scene has {count} obstacles")]
    NoObstacle {
        /// The index asked for.
        index: usize,
        /// Obstacles in the scene.
        count: usize,
    },
    /// The flag of [`CpuSimulation::set_interrupt`] was raised: the frame stopped between two of
    /// its substeps. The simulation is consistent at `time` (the next frame runs on from there to
    /// the frame's end, as after [`CpuSimulation::step`]).
    #[error(
        "interrupted in frame {frame} after {substep} of its {substeps} substeps, at t = {time:.6} s"
    )]
    Interrupted {
        /// The frame being computed.
        frame: u32,
        /// Substeps of it done.
        substep: u32,
        /// Substeps it was planned with.
        substeps: u32,
        /// Simulated time reached, seconds.
        time: f64,
    },
    /// [`CpuSimulation::add_particles`] was given particles it cannot add (the message says why).
    #[error("cannot add particles: {0}")]
    InvalidParticles(String),
    /// A checkpoint's state does not fit the scene (see [`CpuSimulation::restore`]).
    #[error("the checkpoint state does not fit the scene: {0}")]
    BadState(String),
    /// The emitters would take the particles beyond `solver.max_particles`.
    #[error(
        "solver.max_particles = {max} is full at frame {frame}, t = {time:.6} s: the emitters would make {needed} particles; raise solver.max_particles"
    )]
    ParticlesFull {
        /// The capacity ([`CpuSimulation::max_particles`]).
        max: u64,
        /// Frame being computed.
        frame: u32,
        /// Simulated time at the end of the substep that overflowed, seconds.
        time: f64,
        /// Particles there would have been.
        needed: u64,
    },
}

/// Figures of one substep.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SubstepStats {
    /// Time step, seconds.
    pub dt: f64,
    /// Pressure iterations.
    pub pressure_iterations: u32,
    /// Final relative pressure residual.
    pub pressure_residual: f64,
    /// Whether the pressure solve ended without meeting the tolerance (at `solver.max_iterations`
    /// or on a breakdown).
    pub pressure_unconverged: bool,
    /// Largest |∇·u| over fluid cells before projection, 1/s.
    pub divergence_before: f64,
    /// Largest |∇·u| over fluid cells after projection, 1/s.
    pub max_divergence: f64,
    /// Particles inside an obstacle or outside the domain at the end of the substep (must be 0).
    pub particles_in_solid: u64,
    /// Particles the emitters added at the end of the substep.
    pub particles_emitted: u64,
    /// Particles the sinks removed at the end of the substep.
    pub particles_removed: u64,
    /// Viscosity CG iterations (summed over the three components; 0 when inviscid).
    pub viscosity_iterations: u32,
    /// Largest final relative residual of the viscosity solves (0 when inviscid).
    pub viscosity_residual: f64,
    /// Whether some viscosity solve (of the three components) ended without meeting the
    /// tolerance (false when inviscid).
    pub viscosity_unconverged: bool,
}

pub use surge_core::timestep::{MAX_SUBSTEPS_PER_FRAME, RUNAWAY_CELLS, runaway_speed};

/// Runs `f` on a worker thread of the current rayon pool (at once when already on one), so that the
/// parallel loops inside it fork and join among the workers instead of each handing its work over
/// from outside the pool and sleeping until it is done (two thread wake-ups per loop, dozens of
/// loops a substep).
fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() {
        f()
    } else {
        rayon::scope(|_| f())
    }
}

/// Names of the timed passes, in step order (docs/ARCHITECTURE.md, "The step"; binning is pass 2,
/// classification 4 …).
pub const PASSES: [&str; 13] = [
    "advect",
    "bin",
    "p2g",
    "classify",
    "save",
    "gravity",
    "viscosity",
    "boundary",
    "divergence",
    "pressure",
    "project",
    "extrapolate",
    "g2p",
];

/// Particle variables: positions in world metres, velocities in m/s, APIC affine vectors in 1/s.
#[derive(Clone, Debug, Default)]
pub struct ParticleBuffers {
    /// Positions, world metres.
    pub positions: Vec<Vec3>,
    /// Velocities, m/s.
    pub velocities: Vec<Vec3>,
    /// APIC affine vectors, one per velocity component (empty unless the transfer is APIC).
    pub affine: [Vec<Vec3>; 3],
}

/// A running simulation on the CPU.
pub struct CpuSimulation {
    scene: Scene,
    grid: Grid,
    particles: ParticleBuffers,
    field: FieldBuffers,
    scratch: ScratchBuffers,
    frame: u32,
    time: f64,
    substeps_total: u64,
    pass_ms: [f64; PASSES.len()],
    /// The obstacles on the grid; `None` without obstacles (every pass runs unweighted).
    solids: Option<SolidField>,
    /// The particle capacity, fixed at the start (see [`Self::max_particles`]).
    max_particles: u64,
    /// A test-only fault: (frame, substep, particle) whose velocity G2P "makes" NaN.
    poison: Option<(u32, u32, usize, Vec3)>,
    /// The particles' order in memory ([`crate::reorder`]): sorted by cell inside a frame, the
    /// original order whenever the particles are seen from outside.
    order: ParticleOrder,
    /// Whether binning sorts the particle arrays by cell (always, but for the tests that compare
    /// with the unsorted step).
    sort_particles: bool,
    /// Asked between substeps: once it reads true, the frame stops ([`CpuError::Interrupted`]).
    interrupt: Option<Arc<AtomicBool>>,
}

impl CpuSimulation {
    /// Seeds the scene's liquid at rest and prepares the grid.
    pub fn new(scene: &Scene) -> Result<Self, CpuError> {
        let positions = {
            Self::check(scene)?;
            seed_particles(scene)
        };
        let velocities = vec![Vec3::ZERO; positions.len()];
        Self::from_particles(scene, positions, velocities)
    }

    /// Starts from given particles (world metres, m/s): for tests and tools that set an initial
    /// velocity field or a shape other than boxes. Positions are clamped into the domain.
    pub fn from_particles(
        scene: &Scene,
        positions: Vec<Vec3>,
        velocities: Vec<Vec3>,
    ) -> Result<Self, CpuError> {
        // Validation, clamping into the domain and the capacity, as on the GPU backend.
        let surge_core::start::Start {
            positions,
            velocities,
            max_particles,
        } = surge_core::start::prepare(scene, positions, velocities)
            .map_err(CpuError::InvalidScene)?;
        let grid = scene.grid();
        let n = positions.len();
        let affine = if scene.solver.transfer == Transfer::Apic {
            [0, 1, 2].map(|_| vec![Vec3::ZERO; n])
        } else {
            Default::default()
        };
        let mut sim = Self {
            scene: scene.clone(),
            grid,
            particles: ParticleBuffers {
                positions,
                velocities,
                affine,
            },
            field: FieldBuffers::new(&grid),
            scratch: ScratchBuffers::default(),
            frame: 0,
            time: 0.0,
            substeps_total: 0,
            pass_ms: [0.0; PASSES.len()],
            solids: SolidField::new(scene, &grid),
            max_particles,
            poison: None,
            order: ParticleOrder::default(),
            sort_particles: true,
            interrupt: None,
        };
        if let Some(s) = &mut sim.solids {
            s.update(&grid, 0.0, 0.0);
        }
        sim.prime_grid();
        Ok(sim)
    }

    fn check(scene: &Scene) -> Result<(), CpuError> {
        match scene.validate(None).first() {
            Some(p) => Err(CpuError::InvalidScene(p.to_string())),
            None => Ok(()),
        }
    }

    /// Fills the grid from the initial particles (P2G, classification, extrapolation) so that the
    /// first substep's advection moves particles that start with a velocity.
    fn prime_grid(&mut self) {
        let g = self.grid;
        bin_particles(&g, &self.particles.positions, &mut self.scratch.bins);
        self.p2g();
        self.classify();
        for a in 0..3 {
            for (ok, &w) in self.field.valid[a].iter_mut().zip(&self.field.weight[a]) {
                *ok = u8::from(w > 0.0);
            }
        }
        self.enforce_boundary();
        self.extrapolate();
    }

    /// Pass 4, with the obstacles' rule when there are any.
    fn classify(&mut self) {
        match &self.solids {
            Some(s) => s.classify(&self.grid, &self.scratch.bins, &mut self.field.cell_type),
            None => classify_cells(&self.scratch.bins, &mut self.field.cell_type),
        }
    }

    /// The ghost-fluid surface (`crate::ghost`): the level set at the cell centres into
    /// `scratch.ghost_phi` and the pressure system with the ghost diagonal into
    /// `scratch.ghost_system` (a copy of the first-order `scratch.system`, built first).
    fn ghost_system(&mut self) {
        let sc = &mut self.scratch;
        crate::ghost::cell_phi_with_solids(
            &self.grid,
            &self.field.cell_type,
            &self.particles.positions,
            &sc.bins,
            self.scene.solver.particles_per_cell,
            self.solids.as_ref().map(|s| &s.node_phi[..]),
            glam::DVec3::from(self.scene.physics.gravity)
                .normalize_or_zero()
                .as_vec3(),
            &mut sc.ghost_phi,
        );
        sc.ghost_system.clone_from(&sc.system);
        crate::ghost::add_ghost_diagonal(
            &mut sc.ghost_system,
            &self.grid,
            &self.field.cell_type,
            &sc.ghost_phi,
            self.solids.as_ref().map(|s| &s.open),
        );
    }

    /// Pass 7, with the obstacles' velocities when there are any.
    fn enforce_boundary(&mut self) {
        match &self.solids {
            Some(s) => s.enforce_boundary(&mut self.field.velocity),
            None => {
                enforce_solid_boundary(&self.grid, &self.field.cell_type, &mut self.field.velocity)
            }
        }
    }

    /// Largest speed of an obstacle during `[t0, t1]`, m/s (0 without obstacles).
    pub fn solid_speed(&self, t0: f64, t1: f64) -> f64 {
        self.solids.as_ref().map_or(0.0, |s| s.max_speed(t0, t1))
    }

    fn p2g(&mut self) {
        let affine =
            (self.scene.solver.transfer == Transfer::Apic).then_some(&self.particles.affine);
        particles_to_grid(
            &self.grid,
            self.scene.solver.kernel,
            P2gParticles {
                positions: &self.particles.positions,
                velocities: &self.particles.velocities,
                affine,
            },
            &self.scratch.bins,
            &mut self.field.velocity,
            &mut self.field.weight,
        );
    }

    fn extrapolate(&mut self) {
        let layers = self.scene.time.cfl.ceil() as u32 + 2;
        extrapolate_velocity(
            &self.grid,
            layers,
            &mut self.field.velocity,
            &mut self.field.valid,
            &mut self.scratch.extrapolate,
        );
    }

    /// The CFL time step, `cfl·Δx / (max|u_p| + √(5Δx|g|))` (docs/NUMERICS.md, "Time step"),
    /// seconds.
    pub fn cfl_dt(&self) -> f64 {
        let dx = f64::from(self.grid.dx);
        let g = self.scene.physics.gravity;
        let gmag = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        let speed = self.max_speed() + (5.0 * dx * gmag).sqrt();
        if speed > 0.0 {
            self.scene.time.cfl * dx / speed
        } else {
            f64::INFINITY
        }
    }

    /// Largest particle speed, m/s.
    pub fn max_speed(&self) -> f64 {
        f64::from(
            self.particles
                .velocities
                .par_iter()
                .map(|v| v.length())
                .reduce(|| 0.0, f32::max),
        )
    }

    /// Statistics row of the current state without stepping (frame 0, the initial state).
    pub fn initial_stats(&self) -> FrameStats {
        FrameStats {
            frame: self.frame,
            time: self.time,
            particles: self.particles.positions.len() as u64,
            max_speed: self.max_speed(),
            ..Default::default()
        }
    }

    /// Runs the next frame: n equal substeps planned by [`surge_core::timestep::frame_substeps`]
    /// (the rule the GPU backend uses too), landing exactly on `(frame + 1) / fps`.
    pub fn advance_frame(&mut self) -> Result<FrameStats, CpuError> {
        let start = Instant::now();
        // The whole frame runs on a worker of the current pool, so that each parallel loop inside it
        // forks and joins there instead of handing its work over from outside the pool and sleeping
        // until it is done (two thread wake-ups per loop, some hundred loops a substep).
        let result = on_pool(|| {
            let result = self.advance_frame_sorted(start);
            self.restore_order();
            result
        });
        result.map(|mut stats| {
            stats.wall_ms = start.elapsed().as_secs_f64() * 1e3;
            stats
        })
    }

    /// Puts the particles back into their original order ([`crate::reorder`]), with G2P's cached
    /// samples.
    fn restore_order(&mut self) {
        self.order
            .restore(&mut self.particles, &mut self.scratch.sampled);
    }

    /// [`Self::advance_frame`] with the particles left in their sorted order.
    fn advance_frame_sorted(&mut self, start: Instant) -> Result<FrameStats, CpuError> {
        let pass_before = self.pass_ms;
        let target = f64::from(self.frame + 1) / self.scene.time.fps;
        let mut stats = FrameStats {
            frame: self.frame + 1,
            ..Default::default()
        };
        // The CFL speed includes the obstacles' (a fast wall must not cross a cell per substep).
        let speed = self.max_speed().max(self.solid_speed(self.time, target));
        let n = surge_core::timestep::frame_substeps(&self.scene, speed);
        if n > f64::from(MAX_SUBSTEPS_PER_FRAME) {
            return Err(self.unstable(
                0,
                "cfl",
                format!(
                    "the CFL limit (max speed {:.3e} m/s) asks for {n:.0} substeps in this frame, \
                     beyond the cap of {MAX_SUBSTEPS_PER_FRAME}",
                    self.max_speed()
                ),
            ));
        }
        let n = n as u32;
        let dt = (target - self.time) / f64::from(n);
        for substep in 0..n {
            if substep > 0
                && self
                    .interrupt
                    .as_ref()
                    .is_some_and(|f| f.load(Ordering::Relaxed))
            {
                return Err(CpuError::Interrupted {
                    frame: self.frame + 1,
                    substep,
                    substeps: n,
                    time: self.time,
                });
            }
            let t1 = if substep + 1 == n {
                target
            } else {
                self.time + dt
            };
            let mut s = self.step_inner(dt, substep)?;
            self.end_substep(t1, &mut s)?;
            stats.particles_emitted += s.particles_emitted;
            stats.particles_removed += s.particles_removed;
            stats.pressure_iterations += u64::from(s.pressure_iterations);
            stats.pressure_residual = stats.pressure_residual.max(s.pressure_residual);
            stats.pressure_unconverged += u32::from(s.pressure_unconverged);
            stats.viscosity_iterations += u64::from(s.viscosity_iterations);
            stats.viscosity_residual = stats.viscosity_residual.max(s.viscosity_residual);
            stats.viscosity_unconverged += u32::from(s.viscosity_unconverged);
            stats.max_divergence = stats.max_divergence.max(s.max_divergence);
            stats.particles_in_solid = stats.particles_in_solid.max(s.particles_in_solid);
            self.time += dt;
        }
        // Land exactly on k / fps, whatever the rounding of the sum.
        self.time = target;
        let substep = n;
        self.frame += 1;
        stats.time = self.time;
        stats.substeps = substep;
        stats.particles = self.particles.positions.len() as u64;
        stats.max_speed = self.max_speed();
        stats.wall_ms = start.elapsed().as_secs_f64() * 1e3;
        stats.pass_ms = PASSES
            .iter()
            .zip(self.pass_ms.iter().zip(pass_before))
            .map(|(&name, (&now, before))| (name, now - before))
            .collect();
        Ok(stats)
    }

    /// Runs one substep of `dt` seconds outside the frame clock (for tests of single steps); the
    /// simulated time advances by `dt`.
    pub fn step(&mut self, dt: f64) -> Result<SubstepStats, CpuError> {
        let result = on_pool(|| {
            let result = self.step_inner(dt, 0).and_then(|mut s| {
                self.end_substep(self.time + dt, &mut s)?;
                Ok(s)
            });
            self.restore_order();
            result
        });
        if result.is_ok() {
            self.time += dt;
        }
        result
    }

    /// One substep, every pass of docs/ARCHITECTURE.md, "The step", in order. The only reductions
    /// are the CFL speed (before the step), the pressure solver's norms and the divergence/NaN
    /// checks.
    fn step_inner(&mut self, dt: f64, substep: u32) -> Result<SubstepStats, CpuError> {
        let g = self.grid;
        let dtf = dt as f32;
        let mut clock = Instant::now();
        let mut lap = |pass_ms: &mut [f64; PASSES.len()], pass: usize| {
            let now = Instant::now();
            pass_ms[pass] += (now - clock).as_secs_f64() * 1e3;
            clock = now;
        };
        let mut stats = SubstepStats {
            dt,
            ..Default::default()
        };

        // The first RK2 stage is the last G2P's trilinear sample of this same field at these same
        // positions when that G2P took the trilinear path (then bit-identical to sampling again).
        let start = self
            .scratch
            .sampled_valid
            .then_some(&self.scratch.sampled[..]);
        if let Some(s) = &mut self.solids {
            s.previous.clone_from(&self.particles.positions);
        }
        advect_particles_from(
            &g,
            &self.field.velocity,
            dtf,
            &mut self.particles.positions,
            start,
        );
        self.scratch.sampled_valid = false;
        if let Some(s) = &mut self.solids {
            // Every grid pass of this substep sees the solid at its end.
            let (t0, t1) = (self.time, self.time + dt);
            s.update(&g, t0, t1);
            stats.particles_in_solid =
                s.constrain_particles(&g, t0, t1, &mut self.particles.positions);
        }
        lap(&mut self.pass_ms, 0);
        bin_particles(&g, &self.particles.positions, &mut self.scratch.bins);
        if self.sort_particles {
            self.order.sort(&mut self.scratch.bins, &mut self.particles);
        }
        lap(&mut self.pass_ms, 1);
        self.p2g();
        lap(&mut self.pass_ms, 2);
        self.classify();
        lap(&mut self.pass_ms, 3);
        for a in 0..3 {
            self.field.velocity_old[a].clone_from(&self.field.velocity[a]);
        }
        lap(&mut self.pass_ms, 4);
        let gravity = self.scene.physics.gravity.map(|x| x as f32);
        apply_gravity(gravity, dtf, &self.field.weight, &mut self.field.velocity);
        lap(&mut self.pass_ms, 5);
        self.viscosity(dt, substep, &mut stats)?;
        lap(&mut self.pass_ms, 6);
        self.enforce_boundary();
        lap(&mut self.pass_ms, 7);
        let density = self.scene.physics.density;
        let f = &self.field;
        stats.divergence_before = match &self.solids {
            Some(s) => s.pressure_rhs(
                &g,
                &f.velocity,
                &f.cell_type,
                density,
                dt,
                &mut self.scratch.rhs,
            ),
            None => pressure_rhs(
                &g,
                &f.velocity,
                &f.cell_type,
                density,
                dt,
                &mut self.scratch.rhs,
            ),
        };
        lap(&mut self.pass_ms, 8);
        match &self.solids {
            Some(s) => s.rebuild_system(&g, &self.field.cell_type, &mut self.scratch.system),
            None => self.scratch.system.rebuild(&g, &self.field.cell_type),
        }
        let ghost = self.scene.solver.free_surface == FreeSurface::GhostFluid;
        if ghost {
            self.ghost_system();
        }
        let sigma = self.scene.physics.surface_tension;
        if sigma > 0.0 {
            // Validation admits σ > 0 only with the ghost-fluid surface.
            let sc = &mut self.scratch;
            crate::tension::surface_jump(
                &g,
                &self.field.cell_type,
                &self.particles.positions,
                &sc.bins,
                sigma,
                &mut sc.tension,
            );
            let interface = Interface {
                phi: ghost.then_some(&sc.ghost_phi[..]),
                jump: Some(&sc.tension.jump[..]),
            };
            crate::tension::add_jump(
                &g,
                &self.field.cell_type,
                &interface,
                self.solids.as_ref().map(|s| &s.open),
                &mut sc.rhs,
            );
        }
        let s = self.scene.solver.clone();
        // The volume correction's solve needs only the binning, the cell types and this system,
        // so it runs beside the pressure solve (each solve's PCG is mostly serial); its
        // displacement comes after the projection, just before G2P. Both are timed as pressure.
        let kappa = self.scene.physics.volume_correction;
        let sc = &mut self.scratch;
        let (report, volume) = rayon::join(
            || {
                solve(
                    if ghost { &sc.ghost_system } else { &sc.system },
                    &sc.rhs,
                    &mut self.field.pressure,
                    &SolveParams {
                        method: s.pressure,
                        tolerance: s.tolerance,
                        max_iterations: s.max_iterations,
                        sor_omega: s.sor_omega,
                    },
                    &mut sc.solver,
                )
            },
            || {
                crate::volume::solve_correction(
                    &g,
                    &sc.bins,
                    &self.field.cell_type,
                    [kappa, f64::from(s.particles_per_cell)],
                    if ghost { &sc.ghost_system } else { &sc.system },
                    &SolveParams {
                        method: s.pressure,
                        tolerance: s.tolerance.max(crate::volume::SOLVE_TOLERANCE),
                        max_iterations: s.max_iterations,
                        sor_omega: s.sor_omega,
                    },
                    self.solids.as_ref().map(|o| &o.node_phi[..]),
                    (&mut sc.volume, &mut sc.volume_solver),
                )
            },
        );
        stats.pressure_iterations = report.iterations;
        stats.pressure_residual = report.residual;
        stats.pressure_unconverged = !report.converged;
        if !report.residual.is_finite() {
            return Err(self.unstable(
                substep,
                "pressure",
                "the pressure solve diverged (NaN)".into(),
            ));
        }
        lap(&mut self.pass_ms, 9);
        let f = &mut self.field;
        let interface = Interface {
            phi: ghost.then_some(&self.scratch.ghost_phi[..]),
            jump: (sigma > 0.0).then_some(&self.scratch.tension.jump[..]),
        };
        match &self.solids {
            Some(s) => {
                s.project_ghost(
                    &g,
                    &f.cell_type,
                    &f.pressure,
                    &interface,
                    dt,
                    density,
                    &mut f.velocity,
                    &mut f.valid,
                );
                stats.max_divergence = s.max_divergence(&g, &f.velocity, &f.cell_type);
            }
            None => {
                subtract_pressure_gradient_ghost(
                    &g,
                    &f.cell_type,
                    &f.pressure,
                    &interface,
                    dt,
                    density,
                    &mut f.velocity,
                    &mut f.valid,
                );
                stats.max_divergence = max_divergence(&g, &f.velocity, &f.cell_type);
            }
        }
        lap(&mut self.pass_ms, 10);
        self.extrapolate();
        lap(&mut self.pass_ms, 11);
        // The volume correction moves the particles before G2P samples the grid, so that G2P's
        // sample is taken where the particles end the substep and serves as the next
        // advection's first stage.
        crate::volume::apply_correction(
            &g,
            &self.scratch.bins,
            &self.field.cell_type,
            volume,
            self.solids.as_ref().map(|o| &o.node_phi[..]),
            &mut self.scratch.volume,
            &mut self.particles.positions,
        );
        let affine = (s.transfer == Transfer::Apic).then_some(&mut self.particles.affine);
        let settings = G2pSettings {
            transfer: s.transfer,
            flip_ratio: s.flip_ratio as f32,
            kernel: s.kernel,
        };
        let sampled = &mut self.scratch.sampled;
        let keep = samples_trilinear(settings);
        if keep {
            sampled.resize(self.particles.positions.len(), Vec3::ZERO);
        }
        grid_to_particles_sampling(
            &g,
            settings,
            &self.field.velocity,
            &self.field.velocity_old,
            &self.particles.positions,
            &mut self.particles.velocities,
            affine,
            keep.then_some(&mut sampled[..]),
        );
        self.scratch.sampled_valid = keep;
        lap(&mut self.pass_ms, 12);
        self.substeps_total += 1;
        if let Some(p) = self
            .poison
            .filter(|&(f, s, _, _)| f == self.frame + 1 && s == substep)
        {
            // The test-only fault of `poison_velocity_with`: as if G2P had produced that velocity.
            if let Some(v) = self
                .order
                .slot(p.2)
                .and_then(|s| self.particles.velocities.get_mut(s))
            {
                *v = p.3;
            }
        }
        let bound = runaway_speed(&self.scene, dt);
        // The lowest original index among the runaway particles (the one an unsorted scan meets
        // first), with its slot.
        let order = &self.order;
        if let Some((p, slot)) = self
            .particles
            .velocities
            .par_iter()
            .enumerate()
            .filter(|(_, v)| !v.is_finite() || f64::from(v.length()) > bound)
            .map(|(s, _)| (order.id(s), s))
            .min()
        {
            let v = self.particles.velocities[slot];
            let what = if v.is_finite() {
                format!(
                    "particle {p} has speed {:.4e} m/s, beyond the runaway bound {bound:.4e} m/s \
                     ({RUNAWAY_CELLS} cells per substep)",
                    v.length()
                )
            } else {
                format!("particle {p} has velocity {v}")
            };
            return Err(self.unstable(substep, "g2p", what));
        }
        Ok(stats)
    }

    /// Sinks, emitters and nozzles at the end of the substep from `self.time` to `t1`
    /// ([`crate::emit::end_of_substep`]).
    fn end_substep(&mut self, t1: f64, stats: &mut SubstepStats) -> Result<(), CpuError> {
        if !self.scene.emitter.is_empty() || !self.scene.sink.is_empty() {
            // Sinks compact and emitters append in the original order.
            self.restore_order();
        }
        let done = crate::emit::end_of_substep(
            &self.scene,
            self.time,
            t1,
            self.max_particles,
            &mut self.particles,
        )
        .map_err(|needed| CpuError::ParticlesFull {
            max: self.max_particles,
            frame: self.frame + 1,
            time: t1,
            needed,
        })?;
        if done.removed + done.emitted > 0 {
            // G2P's samples belong to the old particle list.
            self.scratch.sampled_valid = false;
        }
        stats.particles_emitted = done.emitted as u64;
        stats.particles_removed = done.removed as u64;
        Ok(())
    }

    /// Test-only fault injection: at the end of G2P in substep `substep` (0-based) of frame `frame`,
    /// particle `particle`'s velocity becomes NaN, so that tests can check that instability is
    /// caught in the substep it appears in and reported with its frame, substep and pass.
    #[doc(hidden)]
    pub fn poison_velocity(&mut self, frame: u32, substep: u32, particle: usize) {
        self.poison_velocity_with(frame, substep, particle, Vec3::NAN);
    }

    /// [`Self::poison_velocity`] with a given velocity instead of NaN: a huge finite one tests
    /// the runaway bound ([`runaway_speed`]).
    #[doc(hidden)]
    pub fn poison_velocity_with(
        &mut self,
        frame: u32,
        substep: u32,
        particle: usize,
        velocity: Vec3,
    ) {
        self.poison = Some((frame, substep, particle, velocity));
    }

    /// A flag asked between the substeps of every frame (`None`: none): once it reads true,
    /// [`Self::advance_frame`] stops before its next substep with [`CpuError::Interrupted`], the
    /// state consistent at the substep reached. For stopping a long frame from another thread
    /// (Ctrl-C in the Python bindings); the flag stays raised until its owner lowers it.
    pub fn set_interrupt(&mut self, flag: Option<Arc<AtomicBool>>) {
        self.interrupt = flag;
    }

    /// Test-only: whether binning sorts the particle arrays by cell ([`crate::reorder`]; on by
    /// default). Either way the results are the same bits; the tests that check it turn it off.
    #[doc(hidden)]
    pub fn set_sort_particles(&mut self, sort: bool) {
        self.sort_particles = sort;
    }

    /// The particle capacity: `solver.max_particles` when declared, else the initial particles
    /// plus [`Scene::emission_bound`] (the seeding bound of [`Scene::max_particles`] is replaced by
    /// the exact initial count, which may come from [`Self::from_particles`]).
    pub fn max_particles(&self) -> u64 {
        self.max_particles
    }

    /// Pass 6b, implicit viscosity ([`crate::viscosity`]); nothing for an inviscid liquid.
    fn viscosity(
        &mut self,
        dt: f64,
        substep: u32,
        stats: &mut SubstepStats,
    ) -> Result<(), CpuError> {
        let ph = &self.scene.physics;
        if ph.viscosity <= 0.0 {
            return Ok(());
        }
        let settings = ViscositySettings {
            viscosity: ph.viscosity,
            dt,
            walls: ph.viscous_walls,
            tolerance: self.scene.solver.tolerance,
            max_iterations: self.scene.solver.max_iterations,
        };
        let report = apply_viscosity(
            &self.grid,
            &self.field.cell_type,
            &settings,
            &mut self.field.velocity,
            &mut self.scratch.viscosity,
        );
        stats.viscosity_iterations = report.iterations;
        stats.viscosity_residual = report.residual;
        stats.viscosity_unconverged = !report.converged;
        if !report.residual.is_finite() {
            return Err(self.unstable(
                substep,
                "viscosity",
                "the viscosity solve diverged (NaN)".into(),
            ));
        }
        Ok(())
    }

    fn unstable(&self, substep: u32, pass: &'static str, what: String) -> CpuError {
        CpuError::Unstable {
            frame: self.frame + 1,
            substep,
            pass,
            what,
        }
    }

    /// Particle positions, world metres.
    pub fn positions(&self) -> &[Vec3] {
        &self.particles.positions
    }

    /// Particle velocities, m/s.
    pub fn velocities(&self) -> &[Vec3] {
        &self.particles.velocities
    }

    /// All particle variables.
    pub fn particles(&self) -> &ParticleBuffers {
        &self.particles
    }

    /// The ghost-fluid surface's level set at the cell centres as of the last substep (m,
    /// negative in the liquid; `crate::ghost`), `None` under the cell-centre surface.
    pub fn ghost_phi(&self) -> Option<&[f32]> {
        (self.scene.solver.free_surface == FreeSurface::GhostFluid)
            .then_some(&self.scratch.ghost_phi[..])
    }

    /// The field variables (face velocities, cell types, pressure in Pa).
    pub fn field(&self) -> &FieldBuffers {
        &self.field
    }

    /// Number of fluid cells.
    pub fn fluid_cells(&self) -> usize {
        self.field
            .cell_type
            .iter()
            .filter(|&&t| t == CellType::Fluid)
            .count()
    }

    /// Frames completed (0 before the first `advance_frame`).
    pub fn frame(&self) -> u32 {
        self.frame
    }

    /// Simulated time, seconds.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Substeps run since the start.
    pub fn substeps(&self) -> u64 {
        self.substeps_total
    }

    /// The grid.
    pub fn grid(&self) -> Grid {
        self.grid
    }

    /// The scene being simulated.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The obstacles on the grid (`None` without obstacles).
    pub fn solids(&self) -> Option<&SolidField> {
        self.solids.as_ref()
    }

    /// Control from code between frames: obstacle `index` (scene order) moves from where it is now
    /// to `position` (world metres, its local origin) and `rotation` (Euler angles, degrees, as in
    /// the scene file) over the next frame, and stays there (`surge_core::ObstacleSet::move_to`:
    /// its motion becomes two keyframes, so the solid pushes the liquid with the velocity of that
    /// motion, and the time step sees its speed). The scene's own keyframes of it after now are
    /// dropped. A checkpoint holds the particles and grid, not this motion.
    pub fn move_obstacle(
        &mut self,
        index: usize,
        position: [f64; 3],
        rotation: [f64; 3],
    ) -> Result<(), CpuError> {
        let count = self.scene.obstacles.len();
        let frame = 1.0 / self.scene.time.fps;
        self.solids
            .as_mut()
            .and_then(|s| s.set.move_to(index, self.time, frame, position, rotation))
            .ok_or(CpuError::NoObstacle { index, count })
    }

    /// Control from code between frames: adds particles (world metres, m/s) after the existing
    /// ones, as an emitter appends its batch: checked and clamped into the domain as the starting
    /// particles are ([`surge_core::start::added`]: lengths equal, values finite, the total within
    /// `solver.max_particles` when the scene declares it; otherwise the capacity grows by them, so
    /// the emitters keep their room),
    /// with a zero APIC affine part. The next substep moves them through the grid velocity like the
    /// others, and its P2G counts them. Particles put inside an obstacle are pushed out by it, as
    /// any particle is. A checkpoint taken afterwards holds them.
    pub fn add_particles(
        &mut self,
        positions: Vec<Vec3>,
        velocities: Vec<Vec3>,
    ) -> Result<(), CpuError> {
        let (x, v) = surge_core::start::added(
            &self.scene,
            self.particles.positions.len(),
            positions,
            velocities,
        )
        .map_err(CpuError::InvalidParticles)?;
        if x.is_empty() {
            return Ok(());
        }
        // Between frames the particles are in their original order already; appending keeps it.
        self.restore_order();
        let n = x.len();
        self.particles.positions.extend(x);
        self.particles.velocities.extend(v);
        if self.scene.solver.transfer == Transfer::Apic {
            for a in &mut self.particles.affine {
                a.resize(a.len() + n, Vec3::ZERO);
            }
        }
        if self.scene.solver.max_particles.is_none() {
            // The emitters keep the room they had: the added particles bring their own.
            self.max_particles = self.max_particles.saturating_add(n as u64);
        }
        // G2P's cached sample belongs to the old particle list.
        self.scratch.sampled_valid = false;
        Ok(())
    }
}
