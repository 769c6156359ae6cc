//! One bake: starting a backend, simulating frame after frame and writing what `surge run`
//! writes (PLY frames, `stats.jsonl`, surface meshes, checkpoints). The `surge` command line and
//! the Python bindings (`crates/surge-py`) both drive a bake through [`bake`], so that they write
//! byte-identical output for the same scene and backend.

use std::collections::VecDeque;
use std::num::NonZeroUsize;
use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use clap::ValueEnum;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use surge_core::{FrameStats, Scene, SimState, load_scene, scene_hash};
use surge_cpu::{CpuError, CpuSimulation};
use surge_gpu::readback::{FrameData, FrameRing};
use surge_gpu::{GpuContext, GpuError, GpuSimulation};
use surge_io::checkpoint::Checkpoint;
use surge_io::{FrameRecord, FrameWriter, OutputDir, StatsWriter};

use crate::{checkpoint, limits, mesh};

/// Which backend simulates (`surge run --backend`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BackendChoice {
    /// The GPU backend when an adapter exists, else the CPU backend.
    Auto,
    /// The wgpu backend.
    Gpu,
    /// The CPU reference backend.
    Cpu,
}

/// How a command failed, which decides the exit code.
#[derive(Debug)]
pub enum Failure {
    /// Bad usage or an invalid scene: the message is printed as is, exit code 2.
    Usage(String),
    /// A failure while running: printed after `error: `, exit code 1.
    Run(anyhow::Error),
    /// The caller asked the bake to stop between frames (Ctrl-C in Python); every frame handed
    /// to the writer before was written completely. The message says which.
    Interrupted(String),
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Self::Run(e)
    }
}

impl From<surge_io::IoError> for Failure {
    fn from(e: surge_io::IoError) -> Self {
        // The message already ends with its I/O cause; `{:#}` would print that cause twice.
        Self::Run(anyhow::anyhow!("{e}"))
    }
}

/// The host memory a scene may use: MemAvailable of /proc/meminfo, where it can be read.
pub fn memory_budget() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line.split_whitespace().skip(1);
    let value: u64 = words.next()?.parse().ok()?;
    match words.next() {
        Some("kB") => value.checked_mul(1024),
        _ => None,
    }
}

/// Loads and validates the scene, or the built-in dam break when `path` is `None`; `max_memory`
/// (`--max-memory`) lowers the host budget below the available memory.
pub fn load(path: Option<&Path>, max_memory: Option<u64>) -> Result<Scene, Failure> {
    let budget = limits::host_budget(max_memory, memory_budget());
    match path {
        Some(p) => load_scene(p, budget).map_err(|e| Failure::Usage(e.to_string())),
        None => {
            let scene = Scene::dam_break();
            let problems = scene.validate(budget);
            if problems.is_empty() {
                Ok(scene)
            } else {
                let lines: Vec<String> = problems
                    .iter()
                    .map(|p| format!("built-in dam break scene: {p}"))
                    .collect();
                Err(Failure::Usage(lines.join("\n")))
            }
        }
    }
}

/// The simulation a run drives.
pub enum Backend {
    /// The CPU backend.
    Cpu(Box<CpuSimulation>),
    /// The GPU backend with its device.
    Gpu {
        /// The device.
        ctx: Box<GpuContext>,
        /// The simulation.
        sim: Box<GpuSimulation>,
        /// The staging ring; `None` with `--no-frames`.
        ring: Option<FrameRing>,
        /// Statistics of frames whose particles are still in the staging ring.
        waiting: VecDeque<FrameStats>,
    },
}

/// The GPU context `choice` asks for: `Ok(ctx)` to run on the GPU, or `Err(why)` when the CPU
/// backend runs instead (`why` is empty for `--backend cpu`, else says why `auto` fell back).
/// `auto` takes a hardware adapter (discrete, integrated or virtual GPU) and otherwise the CPU
/// backend: a software adapter such as lavapipe runs the same kernels several times slower than the
/// CPU backend, so it is used only when asked for with `--backend gpu`. `--backend gpu` without a
/// usable adapter fails (exit 1).
pub fn pick_gpu(choice: BackendChoice) -> Result<Result<GpuContext, String>, Failure> {
    pick_gpu_for(choice, None)
}

/// [`pick_gpu`] for `scene`: a scene feature the GPU backend lacks sends `auto` to the CPU backend
/// (saying why) and makes `gpu` a usage error (exit 2), before any adapter is looked for.
pub fn pick_gpu_for(
    choice: BackendChoice,
    scene: Option<&Scene>,
) -> Result<Result<GpuContext, String>, Failure> {
    if let Some(feature) = scene.and_then(surge_gpu::unsupported_feature) {
        match choice {
            BackendChoice::Auto => {
                return Ok(Err(format!(
                    " (auto: {feature} is not supported by the GPU backend yet)"
                )));
            }
            BackendChoice::Gpu => {
                return Err(Failure::Usage(GpuError::Unsupported(feature).to_string()));
            }
            BackendChoice::Cpu => {}
        }
    }
    match choice {
        BackendChoice::Cpu => Ok(Err(String::new())),
        BackendChoice::Gpu => GpuContext::headless()
            .map(Ok)
            .map_err(|e| Failure::Run(e.into())),
        BackendChoice::Auto => Ok(match GpuContext::headless() {
            Ok(ctx) if ctx.adapter.get_info().device_type != wgpu::DeviceType::Cpu => Ok(ctx),
            Ok(ctx) => Err(format!(
                " (auto: the only adapter, {}, is a software rasterizer; use --backend gpu to run on it)",
                ctx.describe()
            )),
            Err(_) => Err(" (auto: no GPU adapter found)".to_owned()),
        }),
    }
}

/// Sizes rayon's global pool for `--threads` (default: one thread per core).
pub fn set_threads(threads: Option<NonZeroUsize>) -> Result<(), Failure> {
    if let Some(n) = threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n.get())
            .build_global()
            .with_context(|| format!("cannot start {n} worker threads"))?;
    }
    Ok(())
}

/// Starts the backend `choice` picks (see [`pick_gpu`]), saying on stderr which it chose.
pub fn start_backend(
    choice: BackendChoice,
    scene: &Scene,
    frames: bool,
    memory: (Option<u64>, &surge_core::memory::MemoryEstimate),
) -> Result<Backend, Failure> {
    let ctx = match pick_gpu_for(choice, Some(scene))? {
        Ok(ctx) => ctx,
        Err(why) => {
            eprintln!("backend: cpu{why}");
            let sim = CpuSimulation::new(scene).map_err(|e| match e {
                CpuError::InvalidScene(_) => Failure::Usage(e.to_string()),
                e => Failure::Run(e.into()),
            })?;
            return Ok(Backend::Cpu(Box::new(sim)));
        }
    };
    eprintln!("backend: gpu on {}", ctx.describe());
    // Before anything is allocated on the device.
    let software = ctx.adapter.get_info().device_type == wgpu::DeviceType::Cpu;
    let slots = if frames { RING_SLOTS } else { 0 };
    limits::check_device(
        scene,
        &ctx.device.limits(),
        software,
        slots,
        memory.0,
        memory_budget(),
        memory.1,
    )
    .map_err(Failure::Usage)?;
    let sim = GpuSimulation::new(&ctx.device, &ctx.queue, scene).map_err(|e| match e {
        GpuError::InvalidScene(_) | GpuError::Limit { .. } | GpuError::Unsupported(_) => {
            Failure::Usage(e.to_string())
        }
        e => Failure::Run(e.into()),
    })?;
    let ring = frames.then(|| FrameRing::new(&ctx.device, sim.particles(), RING_SLOTS));
    Ok(Backend::Gpu {
        ctx: Box::new(ctx),
        sim: Box::new(sim),
        ring,
        waiting: VecDeque::new(),
    })
}

/// Staging buffers of the GPU frame ring.
pub const RING_SLOTS: usize = 3;

impl Backend {
    /// Frame 0: the particles as seeded, with their statistics row.
    pub fn initial(&self) -> Result<FrameRecord, Failure> {
        Ok(match self {
            Backend::Cpu(sim) => FrameRecord {
                positions: sim.positions().to_vec(),
                velocities: sim.velocities().to_vec(),
                stats: sim.initial_stats(),
            },
            Backend::Gpu { ctx, sim, .. } => {
                let (positions, velocities) = sim
                    .read_particles(&ctx.device, &ctx.queue)
                    .map_err(|e| Failure::Run(e.into()))?;
                FrameRecord {
                    positions,
                    velocities,
                    stats: sim.initial_stats(),
                }
            }
        })
    }

    /// Simulates the next frame; returns its statistics and every frame now ready for the writer.
    pub fn advance(&mut self) -> Result<(FrameStats, Vec<FrameRecord>), anyhow::Error> {
        match self {
            Backend::Cpu(sim) => {
                let stats = sim.advance_frame()?;
                let record = FrameRecord {
                    positions: sim.positions().to_vec(),
                    velocities: sim.velocities().to_vec(),
                    stats: stats.clone(),
                };
                Ok((stats, vec![record]))
            }
            Backend::Gpu {
                ctx,
                sim,
                ring,
                waiting,
            } => {
                let Some(ring) = ring else {
                    let stats = sim.frame(&ctx.device, &ctx.queue, None)?;
                    let record = FrameRecord {
                        positions: Vec::new(),
                        velocities: Vec::new(),
                        stats: stats.clone(),
                    };
                    return Ok((stats, vec![record]));
                };
                // A full ring (the writer fell behind) waits for its oldest frames first.
                let mut ready = if ring.is_full() {
                    ring.finish(&ctx.device)?
                } else {
                    Vec::new()
                };
                let stats = sim.frame(&ctx.device, &ctx.queue, Some(ring))?;
                waiting.push_back(stats.clone());
                ready.extend(ring.collect(&ctx.device)?);
                Ok((stats, pair(ready, waiting)))
            }
        }
    }

    /// Frames still in flight (GPU ring), waited for.
    pub fn drain(&mut self) -> Result<Vec<FrameRecord>, anyhow::Error> {
        match self {
            Backend::Cpu(_) => Ok(Vec::new()),
            Backend::Gpu {
                ctx, ring, waiting, ..
            } => match ring {
                Some(ring) => Ok(pair(ring.finish(&ctx.device)?, waiting)),
                None => Ok(Vec::new()),
            },
        }
    }

    /// The backend as a checkpoint names it (see [`checkpoint::identity`]).
    pub fn identity(&self) -> String {
        checkpoint::identity(&match self {
            Backend::Cpu(_) => "cpu".to_owned(),
            Backend::Gpu { ctx, .. } => format!("gpu {}", ctx.describe()),
        })
    }

    /// The complete simulation state at the last frame simulated (the GPU: every frame in
    /// flight must have been drained).
    pub fn state(&self) -> Result<SimState, anyhow::Error> {
        match self {
            Backend::Cpu(sim) => Ok(sim.state()),
            Backend::Gpu { ctx, sim, .. } => Ok(sim.state(&ctx.device, &ctx.queue)?),
        }
    }

    /// Continues from `state` (from a checkpoint of `scene` on this backend).
    pub fn restore(&mut self, scene: &Scene, state: SimState) -> Result<(), Failure> {
        match self {
            Backend::Cpu(sim) => {
                **sim = CpuSimulation::restore(scene, state)
                    .map_err(|e| Failure::Usage(format!("cannot resume: {e}")))?;
                Ok(())
            }
            Backend::Gpu { ctx, sim, .. } => {
                // The same device: the pipelines of the simulation it replaces serve it.
                let pipelines = sim.pipelines().clone();
                **sim = GpuSimulation::restore_with_pipelines(
                    &ctx.device,
                    &ctx.queue,
                    scene,
                    state,
                    &pipelines,
                )
                .map_err(|e| Failure::Usage(format!("cannot resume: {e}")))?;
                Ok(())
            }
        }
    }

    /// The GPU backend's device and simulation (for the GPU mesher), `None` on the CPU.
    pub fn gpu(&self) -> Option<(&GpuContext, &GpuSimulation)> {
        match self {
            Backend::Cpu(_) => None,
            Backend::Gpu { ctx, sim, .. } => Some((ctx, sim)),
        }
    }

    /// The particle count now.
    pub fn particles(&self) -> u64 {
        match self {
            Backend::Cpu(sim) => sim.positions().len() as u64,
            Backend::Gpu { sim, .. } => u64::from(sim.particle_count()),
        }
    }
}

/// Joins mapped GPU frames with their statistics rows (both in frame order).
fn pair(ready: Vec<FrameData>, waiting: &mut VecDeque<FrameStats>) -> Vec<FrameRecord> {
    ready
        .into_iter()
        .filter_map(|d| {
            let stats = waiting.pop_front()?;
            debug_assert_eq!(stats.frame, d.frame);
            Some(FrameRecord {
                positions: d.positions,
                velocities: d.velocities,
                stats,
            })
        })
        .collect()
}

/// How [`bake`] writes, besides the scene and the backend.
#[derive(Clone, Copy)]
pub struct BakeOptions<'a> {
    /// Write PLY frames (`false`: `surge run --no-frames`, only `stats.jsonl`).
    pub frames: bool,
    /// Mesh every frame's surface with these settings (`surge run --mesh`); `None`: no meshes.
    pub mesh: Option<&'a mesh::SurfaceArgs>,
    /// Checkpoints (`--checkpoint-every`, `--keep`).
    pub plan: checkpoint::Plan,
    /// No progress bar.
    pub quiet: bool,
}

/// What a finished [`bake`] measured.
#[derive(Clone, Copy, Debug, Default)]
pub struct BakeSummary {
    /// Substeps simulated.
    pub substeps: u64,
    /// Milliseconds spent simulating (the frames' `wall_ms`, summed).
    pub simulating_ms: f64,
}

/// Simulates `backend` from frame `first` (0, or the frame of a restored checkpoint) to the
/// scene's `time.frames`, writing into `out`: frame 0 when `first` is 0, then every frame, each
/// frame's `stats.jsonl` row through `stats_rows`, and meshes and checkpoints as `options` ask.
/// `interrupted` is asked before each frame; when it answers `true` the bake stops with
/// [`Failure::Interrupted`] once every frame handed to the writer is on disk.
pub fn bake(
    backend: &mut Backend,
    scene: &Scene,
    out: OutputDir,
    stats_rows: StatsWriter,
    first: u32,
    options: &BakeOptions<'_>,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<BakeSummary, Failure> {
    let out_path = out.path().to_owned();
    let frames = scene.time.frames;
    let plan = options.plan;
    let (hash, identity) = (scene_hash(scene), backend.identity());
    checkpoint::poison_from_env(backend);
    // The simulation never waits on disk: a writer thread writes each frame (PLY, then stats).
    let domain = mesh::domain_comment(scene);
    let writer = FrameWriter::spawn_resumed(out, options.frames, stats_rows, move |frame, time| {
        format!(
            "surge {} frame {frame} time {time} s\nx y z in metres, vx vy vz in m/s, y up\n{domain}",
            env!("CARGO_PKG_VERSION")
        )
    });
    let mesher = match options.mesh {
        Some(surface) => Some(mesh::Mesher::spawn(
            out_path.clone(),
            scene,
            surface,
            backend.gpu(),
        )?),
        None => None,
    };
    // A mesher that stopped on an error refuses further frames; its error is reported at the end.
    let submit = |writer: &FrameWriter, record: FrameRecord| -> bool {
        if let Some(m) = &mesher {
            m.submit(record.stats.frame, record.positions.clone());
        }
        writer.submit(record)
    };
    // The GPU mesher meshes the simulation's buffers after frame 0 and after every frame.
    let gpu_mesh = |backend: &Backend| match &mesher {
        Some(m) => m.gpu_frame(backend.gpu()),
        None => Ok(()),
    };
    if first == 0 {
        gpu_mesh(backend)?;
        if !submit(&writer, backend.initial()?) {
            return Err(writer_failure(writer, &out_path));
        }
    }

    let bar = progress_bar(u64::from(frames), options.quiet);
    bar.set_position(u64::from(first));
    bar.set_message(format!("| simulating frame {}", first + 1));
    let mut substeps = 0u64;
    let mut simulating_ms = 0.0;
    // An interruption stops the bake once every frame handed to the writer is on disk: the
    // frames in flight go to the writer first.
    let flush = |backend: &mut Backend, writer: &FrameWriter| {
        bar.abandon();
        for record in backend.drain().unwrap_or_default() {
            submit(writer, record);
        }
    };
    let interruption = |writer: FrameWriter, mesher: Option<mesh::Mesher>, when: String| {
        if let Some(m) = mesher {
            // Its own error, if any, matters less than the interruption.
            let _ = m.finish();
        }
        match writer.finish() {
            Ok(written) => Failure::Interrupted(format!(
                "interrupted {when}; frames 0 to {} were written to {}",
                (first + written).saturating_sub(u32::from(first == 0)),
                out_path.display()
            )),
            Err(e) => e.into(),
        }
    };
    for frame in first + 1..=frames {
        if interrupted() {
            flush(backend, &writer);
            return Err(interruption(
                writer,
                mesher,
                format!("before frame {frame}"),
            ));
        }
        let t0 = Instant::now();
        let (mut stats, ready) = match backend.advance() {
            Ok(r) => r,
            // The CPU backend stops between substeps when asked (`CpuSimulation::set_interrupt`).
            Err(e) if matches!(e.downcast_ref(), Some(CpuError::Interrupted { .. })) => {
                flush(backend, &writer);
                // "in frame F after S of its N substeps, at t = T s", from the error's own text.
                let when = e.to_string().replacen("interrupted ", "", 1);
                return Err(interruption(writer, mesher, when));
            }
            Err(e) => {
                bar.abandon();
                // Every frame handed to the writer is finished before saying so: the frames written
                // so far are complete files (atomic writes).
                let pending = backend.drain().unwrap_or_default();
                for record in pending {
                    writer.submit(record);
                }
                let written = writer
                    .finish()
                    .map_err(|w| anyhow::anyhow!("{e}\nwriting frames also failed: {w}"))?;
                return Err(anyhow::anyhow!(
                    "{e}\nframes 0 to {} were written to {}",
                    (first + written).saturating_sub(u32::from(first == 0)),
                    out_path.display()
                )
                .into());
            }
        };
        gpu_mesh(backend).inspect_err(|_| bar.abandon())?;
        for warning in unconverged_warnings(&stats, scene) {
            bar.suspend(|| eprintln!("{warning}"));
        }
        if stats.wall_ms <= 0.0 {
            stats.wall_ms = t0.elapsed().as_secs_f64() * 1e3;
        }
        substeps += u64::from(stats.substeps);
        simulating_ms += stats.wall_ms;
        for record in ready {
            if !submit(&writer, record) {
                bar.abandon();
                return Err(writer_failure(writer, &out_path));
            }
        }
        if plan.due(frame) {
            // After this frame's files in the writer's queue: the GPU's frames in flight first.
            for record in backend.drain().map_err(Failure::Run)? {
                if !submit(&writer, record) {
                    bar.abandon();
                    return Err(writer_failure(writer, &out_path));
                }
            }
            let c = Checkpoint {
                scene_hash: hash,
                identity: identity.clone(),
                state: backend.state().map_err(Failure::Run)?,
            };
            if !writer.submit_checkpoint(c, plan.keep) {
                bar.abandon();
                return Err(writer_failure(writer, &out_path));
            }
        }
        let rate = stats.particles as f64 * f64::from(stats.substeps) / (stats.wall_ms * 1e-3);
        bar.set_position(u64::from(frame));
        bar.set_message(format!(
            "| {} substeps | {} particles/s",
            stats.substeps,
            si(rate)
        ));
    }
    for record in backend.drain().map_err(Failure::Run)? {
        if !submit(&writer, record) {
            bar.abandon();
            return Err(writer_failure(writer, &out_path));
        }
    }
    writer.finish()?;
    if let Some(m) = mesher {
        m.finish()?;
    }
    bar.finish_and_clear();
    Ok(BakeSummary {
        substeps,
        simulating_ms,
    })
}

/// The warnings a frame's statistics call for: one line per solve (pressure, viscosity) that ended
/// unconverged in every substep of the frame, naming the frame, the largest residual reached, the
/// tolerance and the scene key that caps the iterations. A frame with some converged substeps
/// warns nothing (`stats.jsonl` still counts its unconverged ones).
pub fn unconverged_warnings(stats: &FrameStats, scene: &Scene) -> Vec<String> {
    let s = &scene.solver;
    [
        (
            "pressure",
            stats.pressure_unconverged,
            stats.pressure_residual,
        ),
        (
            "viscosity",
            stats.viscosity_unconverged,
            stats.viscosity_residual,
        ),
    ]
    .into_iter()
    .filter(|&(_, unconverged, _)| stats.substeps > 0 && unconverged >= stats.substeps)
    .map(|(solve, _, residual)| {
        format!(
            "warning: frame {}: the {solve} solve did not converge in any of the frame's {} \
             substeps (residual {residual:.3e} reached, tolerance {:.3e}); raise \
             solver.max_iterations (now {})",
            stats.frame, stats.substeps, s.tolerance, s.max_iterations
        )
    })
    .collect()
}

/// The writer thread stopped: its error says which file failed.
fn writer_failure(writer: FrameWriter, out: &Path) -> Failure {
    match writer.finish() {
        Err(e) => Failure::from(e),
        Ok(n) => Failure::Run(anyhow::anyhow!(
            "the frame writer stopped after {n} frames in {}",
            out.display()
        )),
    }
}

fn progress_bar(frames: u64, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    // indicatif hides the bar by itself when stderr is not a terminal.
    let bar = ProgressBar::with_draw_target(Some(frames), ProgressDrawTarget::stderr());
    let style = ProgressStyle::with_template("{bar:30} frame {pos}/{len} {msg} | ETA {eta}")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}

/// Three significant digits with an SI prefix: `12345678.0` → `12.3 M`.
pub fn si(x: f64) -> String {
    if !x.is_finite() {
        return "-".into();
    }
    let (v, prefix) = match x.abs() {
        a if a >= 1e9 => (x / 1e9, " G"),
        a if a >= 1e6 => (x / 1e6, " M"),
        a if a >= 1e3 => (x / 1e3, " k"),
        _ => (x, ""),
    };
    let digits = match v.abs() {
        a if a >= 100.0 => 0,
        a if a >= 10.0 => 1,
        _ => 2,
    };
    format!("{v:.digits$}{prefix}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Only a frame unconverged in every substep warns, once per solve.
    #[test]
    fn only_a_wholly_unconverged_frame_warns() {
        let scene = Scene::dam_break();
        let mut stats = FrameStats {
            frame: 7,
            substeps: 4,
            pressure_unconverged: 3,
            pressure_residual: 2e-3,
            viscosity_unconverged: 4,
            viscosity_residual: 5e-2,
            ..Default::default()
        };
        let w = unconverged_warnings(&stats, &scene);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("warning: frame 7: the viscosity solve did not converge")
                && w[0].contains("residual 5.000e-2 reached, tolerance 1.000e-5")
                && w[0].ends_with("raise solver.max_iterations (now 1000)"),
            "{w:?}"
        );
        stats.pressure_unconverged = 4;
        assert_eq!(unconverged_warnings(&stats, &scene).len(), 2);
        stats.pressure_unconverged = 0;
        stats.viscosity_unconverged = 0;
        assert!(unconverged_warnings(&stats, &scene).is_empty());
        // Frame 0 (the initial state) has no substeps and no solves.
        assert!(unconverged_warnings(&FrameStats::default(), &scene).is_empty());
    }
}
