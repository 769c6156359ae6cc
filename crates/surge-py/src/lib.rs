//! Python bindings of Surge: the `surge` Python module (README.md, "Python"; the stubs in
//! `surge.pyi` beside this crate's Cargo.toml document every name).
//!
//! A `Simulation` drives the same [`Backend`] as `surge run`, and `Simulation.bake` runs the
//! command line's own loop ([`surge::bake::bake`]), so a bake from Python writes the same files,
//! byte for byte, as `surge run` of the same scene on the same backend. The GIL is released while
//! simulating; Ctrl-C stops a bake between substeps on the CPU backend, between frames on the GPU
//! backend (a frame is one submission there).

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::time::Duration;

use glam::Vec3;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{
    PyIndexError, PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use surge::bake::{self as surge_bake, Backend, BackendChoice, BakeOptions, Failure};
use surge::{checkpoint, limits, mesh};
use surge_core::{FrameStats, Scene};
use surge_io::{OutputDir, read_ply, stats_row};

create_exception!(
    surge,
    SceneError,
    PyValueError,
    "A scene that cannot be used: every problem, one a line, as `surge check` prints them \
     (`FILE:LINE:COL: key: message`)."
);

/// How often a bake asks Python for pending signals (Ctrl-C).
const SIGNAL_POLL: Duration = Duration::from_millis(20);

/// The exception of a run stopped by a signal: Ctrl-C is a `KeyboardInterrupt` saying where it
/// stopped (`message`); any other exception a signal handler raised goes up as it is.
fn interruption(py: Python<'_>, signal: Option<PyErr>, message: String) -> PyErr {
    match signal {
        Some(e) if !e.is_instance_of::<PyKeyboardInterrupt>(py) => e,
        _ => PyKeyboardInterrupt::new_err(message),
    }
}

/// A failure of the shared bake code as the Python exception that fits it.
fn py_failure(e: Failure) -> PyErr {
    match e {
        Failure::Usage(message) => PyValueError::new_err(message),
        Failure::Run(e) => PyRuntimeError::new_err(format!("{e:#}")),
        Failure::Interrupted(message) => PyKeyboardInterrupt::new_err(message),
    }
}

/// A validated scene (a scene file's contents, README.md "Scene file").
#[pyclass(name = "Scene", module = "surge", frozen)]
struct PyScene {
    scene: Scene,
}

#[pymethods]
impl PyScene {
    /// Reads and validates a scene file; raises `SceneError` with every problem found.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        match surge_bake::load(Some(&path), None) {
            Ok(scene) => Ok(Self { scene }),
            Err(Failure::Usage(message)) => Err(SceneError::new_err(message)),
            Err(e) => Err(py_failure(e)),
        }
    }

    /// Parses and validates scene text (TOML); messages name it `<scene>`. Raises `SceneError`.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        let budget = limits::host_budget(None, surge_bake::memory_budget());
        surge_core::parse_scene(text, Path::new("<scene>"), budget)
            .map(|scene| Self { scene })
            .map_err(|e| SceneError::new_err(e.to_string()))
    }

    /// The built-in dam break (what `surge run` runs without a scene file).
    #[staticmethod]
    fn dam_break() -> Self {
        Self {
            scene: Scene::dam_break(),
        }
    }

    /// Frames after frame 0 (`time.frames`).
    #[getter]
    fn frames(&self) -> u32 {
        self.scene.time.frames
    }

    /// Frames per simulated second (`time.fps`).
    #[getter]
    fn fps(&self) -> f64 {
        self.scene.time.fps
    }

    /// Grid cells along x, y and z.
    #[getter]
    fn cells(&self) -> (usize, usize, usize) {
        let [x, y, z] = self.scene.cells();
        (x, y, z)
    }

    /// Fluid density, kg/m³ (`physics.density`).
    #[getter]
    fn density(&self) -> f64 {
        self.scene.physics.density
    }

    /// Extent of the domain from the origin, metres (`domain.size`).
    #[getter]
    fn size(&self) -> (f64, f64, f64) {
        let [x, y, z] = self.scene.domain.size;
        (x, y, z)
    }

    /// Edge of the cubic cells, metres (`domain.cell_size`).
    #[getter]
    fn cell_size(&self) -> f64 {
        self.scene.domain.cell_size
    }

    /// Particles seeded in every liquid cell (`solver.particles_per_cell`).
    #[getter]
    fn particles_per_cell(&self) -> u32 {
        self.scene.solver.particles_per_cell
    }

    /// The mass each particle carries, kg: density × cell volume / particles per cell.
    #[getter]
    fn particle_mass(&self) -> f64 {
        self.scene.physics.density * self.scene.domain.cell_size.powi(3)
            / f64::from(self.scene.solver.particles_per_cell)
    }

    fn __repr__(&self) -> String {
        let [x, y, z] = self.scene.cells();
        format!(
            "<surge.Scene {x}x{y}x{z} cells, {} frames at {} fps>",
            self.scene.time.frames, self.scene.time.fps
        )
    }
}

/// A running simulation on the CPU or GPU backend.
#[pyclass(name = "Simulation", module = "surge")]
struct Simulation {
    scene: Scene,
    backend: Backend,
    /// The worker threads of the CPU backend when `threads` was given (else rayon's global pool).
    pool: Option<rayon::ThreadPool>,
}

impl Simulation {
    /// Runs `f` on this simulation's thread pool (or the global one).
    /// Runs `f` without the GIL on a worker thread (on the pool), handing it the stop flag: Python
    /// runs signal handlers on the main thread only, so that thread waits for the worker and asks
    /// for pending signals every [`SIGNAL_POLL`] meanwhile, raising the flag at the first (the CPU backend also
    /// reads it between substeps, [`surge::cpu::CpuSimulation::set_interrupt`]). Returns what `f`
    /// returned and the exception of the signal, if one came.
    fn interruptible<R: Send>(
        &mut self,
        py: Python<'_>,
        f: impl FnOnce(&mut Backend, &AtomicBool) -> R + Send,
    ) -> (R, Option<PyErr>) {
        let stop = Arc::new(AtomicBool::new(false));
        if let Backend::Cpu(sim) = &mut self.backend {
            sim.set_interrupt(Some(stop.clone()));
        }
        // The worker says when it is done, so a short call returns at once instead of at the
        // next poll.
        let (done, finished) = std::sync::mpsc::channel::<()>();
        let this = &mut *self;
        let (result, signal) = py.detach(move || {
            let mut signal: Option<PyErr> = None;
            let result = std::thread::scope(|s| {
                let worker = s.spawn(|| {
                    let result = this.on_pool(|backend, _| f(backend, &stop));
                    let _ = done.send(());
                    result
                });
                while let Err(RecvTimeoutError::Timeout) = finished.recv_timeout(SIGNAL_POLL) {
                    if worker.is_finished() {
                        // It panicked before saying so: join() below passes the panic on.
                        break;
                    }
                    if signal.is_none()
                        && let Err(e) = Python::attach(|py| py.check_signals())
                    {
                        signal = Some(e);
                        stop.store(true, Ordering::Relaxed);
                    }
                }
                worker
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            });
            (result, signal)
        });
        if let Backend::Cpu(sim) = &mut self.backend {
            sim.set_interrupt(None);
        }
        (result, signal)
    }

    fn on_pool<R: Send>(&mut self, f: impl FnOnce(&mut Backend, &Scene) -> R + Send) -> R {
        let Self {
            scene,
            backend,
            pool,
        } = self;
        match pool {
            Some(p) => p.install(|| f(backend, scene)),
            None => f(backend, scene),
        }
    }
}

/// A `float32` array of shape (N, 3): positions or velocities.
type Vectors<'py> = Bound<'py, PyArray2<f32>>;

/// Vectors as a `float32` array of shape (N, 3).
fn array<'py>(py: Python<'py>, v: &[Vec3]) -> PyResult<Vectors<'py>> {
    let flat: Vec<f32> = v.iter().flat_map(|p| p.to_array()).collect();
    PyArray1::from_vec(py, flat).reshape([v.len(), 3])
}

/// A frame's statistics as the dict of its `stats.jsonl` row (same keys, same order).
fn stats_dict<'py>(py: Python<'py>, stats: &FrameStats) -> PyResult<Bound<'py, PyAny>> {
    let row = stats_row(stats).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (row,))
}

/// An (N, 3) array-like of numbers as vectors (`float32`, as the particles are stored); a
/// `ValueError` naming `what` for any other shape.
fn vectors(py: Python<'_>, what: &str, value: &Bound<'_, PyAny>) -> PyResult<Vec<Vec3>> {
    let numpy = py.import("numpy")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", numpy.getattr("float32")?)?;
    let a = numpy.call_method("ascontiguousarray", (value,), Some(&kwargs))?;
    let shape: Vec<usize> = a.getattr("shape")?.extract()?;
    if shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (N, 3), not {shape:?}"
        )));
    }
    let a = a.cast_into::<PyArray2<f32>>()?;
    let flat = a.readonly();
    let flat = flat.as_slice()?;
    Ok(flat
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect())
}

/// The GPU's statistics of one substep off the frame clock as the CPU's substep figures.
fn gpu_substep(dt: f64, f: &FrameStats) -> surge::cpu::SubstepStats {
    surge::cpu::SubstepStats {
        dt,
        pressure_iterations: f.pressure_iterations as u32,
        pressure_residual: f.pressure_residual,
        pressure_unconverged: f.pressure_unconverged > 0,
        max_divergence: f.max_divergence,
        particles_in_solid: f.particles_in_solid,
        particles_emitted: f.particles_emitted,
        particles_removed: f.particles_removed,
        viscosity_iterations: f.viscosity_iterations as u32,
        viscosity_residual: f.viscosity_residual,
        viscosity_unconverged: f.viscosity_unconverged > 0,
        ..Default::default()
    }
}

/// The particles on the host, in their original order.
fn particles(backend: &Backend) -> PyResult<(Vec<Vec3>, Vec<Vec3>)> {
    match backend {
        Backend::Cpu(sim) => Ok((sim.positions().to_vec(), sim.velocities().to_vec())),
        Backend::Gpu { ctx, sim, .. } => sim
            .read_particles(&ctx.device, &ctx.queue)
            .map_err(|e| PyRuntimeError::new_err(e.to_string())),
    }
}

#[pymethods]
impl Simulation {
    /// Starts `scene` on `backend` (`"auto"`, `"cpu"` or `"gpu"`, as `surge run --backend`);
    /// `threads` sizes the CPU backend's worker pool (default: one per core).
    #[new]
    #[pyo3(signature = (scene, backend = "auto", threads = None))]
    fn new(
        py: Python<'_>,
        scene: &PyScene,
        backend: &str,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        let choice = match backend {
            "auto" => BackendChoice::Auto,
            "cpu" => BackendChoice::Cpu,
            "gpu" => BackendChoice::Gpu,
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown backend {other:?}: expected \"auto\", \"cpu\" or \"gpu\""
                )));
            }
        };
        let pool = match threads {
            None => None,
            Some(n) => {
                let n = NonZeroUsize::new(n)
                    .ok_or_else(|| PyValueError::new_err("threads must be at least 1"))?;
                Some(
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(n.get())
                        .build()
                        .map_err(|e| {
                            PyRuntimeError::new_err(format!("cannot start {n} worker threads: {e}"))
                        })?,
                )
            }
        };
        let scene = scene.scene.clone();
        let host = limits::run_host_estimate(&scene, true, None);
        let backend = py
            .detach(|| surge_bake::start_backend(choice, &scene, true, (None, &host)))
            .map_err(py_failure)?;
        Ok(Self {
            scene,
            backend,
            pool,
        })
    }

    /// The scene this simulation runs.
    #[getter]
    fn scene(&self) -> PyScene {
        PyScene {
            scene: self.scene.clone(),
        }
    }

    /// `"cpu"` or `"gpu"`: the backend that runs (what `"auto"` chose).
    #[getter]
    fn backend(&self) -> &'static str {
        match self.backend {
            Backend::Cpu(_) => "cpu",
            Backend::Gpu { .. } => "gpu",
        }
    }

    /// The last frame simulated (0 before the first `advance_frame`).
    #[getter]
    fn frame(&self) -> u32 {
        match &self.backend {
            Backend::Cpu(sim) => sim.frame(),
            Backend::Gpu { sim, .. } => sim.frame_index(),
        }
    }

    /// Simulated time, seconds.
    #[getter]
    fn time(&self) -> f64 {
        match &self.backend {
            Backend::Cpu(sim) => sim.time(),
            Backend::Gpu { sim, .. } => sim.time(),
        }
    }

    /// Particles now.
    #[getter]
    fn particle_count(&self) -> u64 {
        self.backend.particles()
    }

    /// Particle positions, metres: a new `float32` array of shape (N, 3).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Vectors<'py>> {
        let (x, _) = particles(&self.backend)?;
        array(py, &x)
    }

    /// Particle velocities, m/s: a new `float32` array of shape (N, 3).
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Vectors<'py>> {
        let (_, v) = particles(&self.backend)?;
        array(py, &v)
    }

    /// Simulates one frame; returns its statistics as the dict of its `stats.jsonl` row. Ctrl-C
    /// stops it between substeps on the CPU backend with `KeyboardInterrupt` (the simulation
    /// stays at the substep reached; the next call finishes the frame).
    fn advance_frame<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (result, signal) = self.interruptible(py, |backend, _| {
            let (stats, _) = backend.advance()?;
            // The GPU's frame ring is emptied at once: the particles are read when asked.
            backend.drain()?;
            Ok::<_, anyhow::Error>(stats)
        });
        let stats = result.map_err(|e| {
            if matches!(
                e.downcast_ref(),
                Some(surge::cpu::CpuError::Interrupted { .. })
            ) {
                interruption(py, signal, e.to_string())
            } else {
                PyRuntimeError::new_err(format!("{e:#}"))
            }
        })?;
        stats_dict(py, &stats)
    }

    /// Moves obstacle `index` (scene order) from where it is now to `position` (x, y, z of its
    /// local origin, metres) and `rotation` (Euler angles about x, y, z, degrees, as in the scene
    /// file) over the next frame, and keeps it there. The solid pushes the liquid with the velocity
    /// of that motion, as keyframes in the scene do, and the time step sees its speed. Call it
    /// between frames; the scene's own keyframes of that obstacle after now are dropped.
    #[pyo3(signature = (index, position, rotation = (0.0, 0.0, 0.0)))]
    fn set_obstacle_pose(
        &mut self,
        index: usize,
        position: (f64, f64, f64),
        rotation: (f64, f64, f64),
    ) -> PyResult<()> {
        let p = [position.0, position.1, position.2];
        let r = [rotation.0, rotation.1, rotation.2];
        if !p.iter().chain(&r).all(|v| v.is_finite()) {
            return Err(PyValueError::new_err(
                "the position and rotation must be finite numbers",
            ));
        }
        // The backends name a missing obstacle; that is an IndexError, anything else a failure.
        match &mut self.backend {
            Backend::Cpu(sim) => sim.move_obstacle(index, p, r).map_err(|e| match e {
                surge::cpu::CpuError::NoObstacle { .. } => PyIndexError::new_err(e.to_string()),
                e => PyRuntimeError::new_err(e.to_string()),
            }),
            Backend::Gpu { ctx, sim, .. } => {
                sim.move_obstacle(&ctx.device, index, p, r)
                    .map_err(|e| match e {
                        surge::gpu::GpuError::NoObstacle { .. } => {
                            PyIndexError::new_err(e.to_string())
                        }
                        e => PyRuntimeError::new_err(e.to_string()),
                    })
            }
        }
    }

    /// Adds particles between frames: `positions` (metres) and `velocities` (m/s, default zero)
    /// as arrays of shape (N, 3), converted to `float32`. They are clamped into the domain as the
    /// starting particles are and appended after the others (an emitter's batch does the same);
    /// the next frame moves and counts them. Raises `ValueError` for a wrong shape, a non-finite
    /// value, or a total beyond the scene's declared `solver.max_particles`.
    #[pyo3(signature = (positions, velocities = None))]
    fn add_particles(
        &mut self,
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        velocities: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let x = vectors(py, "positions", positions)?;
        let v = match velocities {
            Some(v) => vectors(py, "velocities", v)?,
            None => vec![Vec3::ZERO; x.len()],
        };
        // A particle the backends refuse is the caller's mistake (ValueError); anything else a
        // failure of the run.
        py.detach(|| match &mut self.backend {
            Backend::Cpu(sim) => sim.add_particles(x, v).map_err(|e| match e {
                surge::cpu::CpuError::InvalidParticles(_) => PyValueError::new_err(e.to_string()),
                e => PyRuntimeError::new_err(e.to_string()),
            }),
            Backend::Gpu { ctx, sim, .. } => sim
                .add_particles(&ctx.device, &ctx.queue, x, v)
                .map_err(|e| match e {
                    surge::gpu::GpuError::InvalidParticles(_) => {
                        PyValueError::new_err(e.to_string())
                    }
                    e => PyRuntimeError::new_err(e.to_string()),
                }),
        })
    }

    /// One substep of `dt` seconds outside the frame clock, on either backend
    /// (`CpuSimulation::step`, `GpuSimulation::step_by`): the time advances by `dt`, the frame
    /// index does not, and the next `advance_frame` runs to the end of the frame. Returns the
    /// substep's figures (`divergence_before` is `None` on the GPU, which does not measure it).
    fn step<'py>(&mut self, py: Python<'py>, dt: f64) -> PyResult<Bound<'py, PyDict>> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PyValueError::new_err(format!(
                "dt must be a positive number of seconds, not {dt}"
            )));
        }
        let s = py
            .detach(|| {
                self.on_pool(|backend, _| match backend {
                    Backend::Cpu(sim) => sim.step(dt).map(|s| (s, true)).map_err(|e| e.to_string()),
                    Backend::Gpu { ctx, sim, .. } => sim
                        .step_by(&ctx.device, &ctx.queue, dt)
                        .map(|f| (gpu_substep(dt, &f), false))
                        .map_err(|e| e.to_string()),
                })
            })
            .map_err(PyRuntimeError::new_err)?;
        let (s, cpu) = s;
        let d = PyDict::new(py);
        d.set_item("dt", s.dt)?;
        d.set_item("pressure_iterations", s.pressure_iterations)?;
        d.set_item("pressure_residual", s.pressure_residual)?;
        d.set_item("pressure_unconverged", s.pressure_unconverged)?;
        d.set_item("divergence_before", cpu.then_some(s.divergence_before))?;
        d.set_item("max_divergence", s.max_divergence)?;
        d.set_item("particles_in_solid", s.particles_in_solid)?;
        d.set_item("particles_emitted", s.particles_emitted)?;
        d.set_item("particles_removed", s.particles_removed)?;
        d.set_item("viscosity_iterations", s.viscosity_iterations)?;
        d.set_item("viscosity_residual", s.viscosity_residual)?;
        d.set_item("viscosity_unconverged", s.viscosity_unconverged)?;
        Ok(d)
    }

    /// Bakes into the directory `out` what `surge run` writes: frame 0 (when nothing was simulated
    /// yet), then every frame up to `frames` (default: the scene's `time.frames`, as `--frames`),
    /// `stats.jsonl`, a surface mesh per frame with `mesh=True` (`--mesh`, default settings) and a
    /// checkpoint every `checkpoint_every` frames (`--checkpoint-every`, the newest 2 kept).
    /// Ctrl-C stops it with `KeyboardInterrupt`, the frames written so far intact: between
    /// substeps on the CPU backend, between frames on the GPU backend.
    /// Returns `{"substeps": int, "simulating_s": float}`.
    #[pyo3(signature = (out, frames = None, mesh = false, checkpoint_every = None, progress = true))]
    fn bake<'py>(
        &mut self,
        py: Python<'py>,
        out: PathBuf,
        frames: Option<u32>,
        mesh: bool,
        checkpoint_every: Option<u32>,
        progress: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mut scene = self.scene.clone();
        if let Some(f) = frames {
            scene.time.frames = f;
        }
        let dir = OutputDir::create(&out).map_err(|e| PyOSError::new_err(e.to_string()))?;
        let stats_rows = dir.stats_writer();
        let first = self.frame();
        let surface = mesh::SurfaceArgs::default();
        let options = BakeOptions {
            frames: true,
            mesh: mesh.then_some(&surface),
            plan: checkpoint::Plan {
                every: checkpoint_every.unwrap_or(0),
                keep: 2,
            },
            quiet: !progress,
        };
        let (result, signal) = self.interruptible(py, |backend, stop| {
            let mut interrupted = || stop.load(Ordering::Relaxed);
            surge_bake::bake(
                backend,
                &scene,
                dir,
                stats_rows,
                first,
                &options,
                &mut interrupted,
            )
        });
        let summary = match result {
            Ok(s) => s,
            Err(Failure::Interrupted(message)) => return Err(interruption(py, signal, message)),
            Err(e) => return Err(py_failure(e)),
        };
        let d = PyDict::new(py);
        d.set_item("substeps", summary.substeps)?;
        d.set_item("simulating_s", summary.simulating_ms * 1e-3)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "<surge.Simulation {} frame {} time {} s, {} particles>",
            self.backend(),
            self.frame(),
            self.time(),
            self.particle_count()
        )
    }
}

/// Reads a PLY frame (`frame_NNNNNN.ply`): `(positions, velocities)`, `float32` arrays of shape
/// (N, 3); velocities are zeros for a file without them.
#[pyfunction]
fn read_frame<'py>(py: Python<'py>, path: PathBuf) -> PyResult<(Vectors<'py>, Vectors<'py>)> {
    let points = py
        .detach(|| read_ply(&path))
        .map_err(|e| PyOSError::new_err(e.to_string()))?;
    let velocities = points
        .velocities
        .unwrap_or_else(|| vec![Vec3::ZERO; points.positions.len()]);
    Ok((array(py, &points.positions)?, array(py, &velocities)?))
}

/// Reads `stats.jsonl` of an output directory: one dict per frame, in file order.
#[pyfunction]
fn read_stats<'py>(py: Python<'py>, dir: PathBuf) -> PyResult<Bound<'py, PyList>> {
    let path = dir.join("stats.jsonl");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
    let loads = py.import("json")?.getattr("loads")?;
    let rows = PyList::empty(py);
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        rows.append(loads.call1((line,))?)?;
    }
    Ok(rows)
}

/// The `surge` Python module.
#[pymodule(name = "surge")]
fn surge_py(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    m.add_class::<PyScene>()?;
    m.add_class::<Simulation>()?;
    m.add_function(wrap_pyfunction!(read_frame, m)?)?;
    m.add_function(wrap_pyfunction!(read_stats, m)?)?;
    Ok(())
}
