//! The `surge` command line (docs/ARCHITECTURE.md, "Command line, scene and output"): `run`,
//! `check`, `info`, `bench`, `mesh`, `render` and `export`.
//!
//! Exit codes: 0 success; 2 bad usage or an invalid scene (clap's own usage errors exit 2 too);
//! 1 a failure while running. User errors are reported as messages, never as panics.

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::VecDeque;

use surge_core::{FrameStats, Scene, SimState, load_scene, scene_hash};
use surge_cpu::{CpuError, CpuSimulation};
use surge_gpu::readback::{FrameData, FrameRing};
use surge_gpu::{GpuContext, GpuError, GpuSimulation};
use surge_io::checkpoint::{Checkpoint, remove_stale_temporaries};
use surge_io::{FrameRecord, FrameWriter, OutputDir, StatsWriter};

/// Prints a line to stdout, ignoring a closed pipe (`surge info | head -1` must not panic).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

mod bench;
mod checkpoint;
mod export;
mod limits;
mod mesh;
mod render;

/// Where `surge run` writes when `--out` is not given.
const DEFAULT_OUT: &str = "out/";

#[derive(Parser)]
#[command(
    name = "surge",
    version,
    about = "PIC/FLIP liquid simulator: bakes a scene into PLY point frames and stats.jsonl",
    after_help = "Without a subcommand, `surge` runs the built-in dam break into out/."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scene, writing frame_000000.ply … and stats.jsonl into the output directory.
    Run(RunArgs),
    /// Validate a scene file without running it.
    Check {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Host memory cap (bytes, or with a suffix K, M, G, T: `512M`, `4G`); the smaller of it
        /// and the machine's available memory bounds the scene's estimate.
        #[arg(long, value_name = "SIZE", value_parser = limits::parse_size)]
        max_memory: Option<u64>,
    },
    /// List the GPU adapters wgpu finds (honours WGPU_BACKEND), with the limits that bound scenes.
    Info,
    /// Time the standard cases on the chosen backend and the CPU backend, against the copy
    /// bandwidth of each measured in the same run (see BENCHMARKS.md).
    Bench(bench::BenchArgs),
    /// Mesh the liquid surface of every frame_*.ply in an output directory into mesh_NNNNNN.obj
    /// (or .ply) beside it, without re-simulating.
    Mesh(mesh::MeshArgs),
    /// Draw each frame of an output directory into render_NNNNNN.png (the mesh where one exists,
    /// else the particles), headless on a GPU adapter (lavapipe works).
    Render(render::RenderArgs),
    /// Write a whole output directory as one animated USD stage (USDA text): the particles, the
    /// surface meshes where present and, with --scene, the obstacles with their motion.
    Export(export::ExportArgs),
}

#[derive(Args)]
struct RunArgs {
    /// The scene file (TOML); without it the built-in dam break runs.
    scene: Option<PathBuf>,
    /// Output directory, created if needed; files already there are replaced frame by frame.
    #[arg(long, default_value = DEFAULT_OUT)]
    out: PathBuf,
    /// Simulation backend. `auto` picks the GPU when one can be used, else the CPU.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// Frames to simulate after frame 0 (overrides the scene's `time.frames`).
    #[arg(long)]
    frames: Option<u32>,
    /// Worker threads of the CPU backend (default: one per core).
    #[arg(long)]
    threads: Option<NonZeroUsize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Write only stats.jsonl, no PLY frames (to measure the simulation without frame output).
    #[arg(long)]
    no_frames: bool,
    /// Also write a surface mesh of each frame, mesh_NNNNNN.obj (or .ply), beside it.
    #[arg(long)]
    mesh: bool,
    #[command(flatten)]
    surface: mesh::SurfaceArgs,
    /// Write a checkpoint (the complete simulation state) every N frames, after that frame's
    /// files are on disk (0: none).
    #[arg(long, value_name = "N", default_value_t = 0)]
    checkpoint_every: u32,
    /// Checkpoints kept in the output directory; older ones are removed.
    #[arg(long, value_name = "K", default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..))]
    keep: u32,
    /// Continue from the newest valid checkpoint in --out (from frame 0 when there is none); the
    /// frames come out byte-identical to an uninterrupted run on the same backend.
    #[arg(long)]
    resume: bool,
    /// Host memory cap (bytes, or with a suffix K, M, G, T: `512M`, `4G`); the smaller of it and
    /// the machine's available memory bounds the scene's estimate, which is checked before
    /// anything is allocated (exit 2 when it does not fit).
    #[arg(long, value_name = "SIZE", value_parser = limits::parse_size)]
    max_memory: Option<u64>,
}

impl Default for RunArgs {
    fn default() -> Self {
        Self {
            scene: None,
            out: PathBuf::from(DEFAULT_OUT),
            backend: BackendChoice::Auto,
            frames: None,
            threads: None,
            quiet: false,
            no_frames: false,
            mesh: false,
            surface: mesh::SurfaceArgs::default(),
            checkpoint_every: 0,
            keep: 2,
            resume: false,
            max_memory: None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BackendChoice {
    /// The GPU backend when an adapter exists, else the CPU backend.
    Auto,
    /// The wgpu backend.
    Gpu,
    /// The CPU reference backend.
    Cpu,
}

/// How a command failed, which decides the exit code.
enum Failure {
    /// Bad usage or an invalid scene: the message is printed as is, exit code 2.
    Usage(String),
    /// A failure while running: printed after `error: `, exit code 1.
    Run(anyhow::Error),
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Before any GPU is opened: Mesa's drivers print lines of their own without it.
    surge::runtime_dir::ensure();
    let result = match cli.command {
        None => run(RunArgs::default()),
        Some(Command::Run(args)) => run(args),
        Some(Command::Check { scene, max_memory }) => check(&scene, max_memory),
        Some(Command::Info) => info(),
        Some(Command::Bench(args)) => bench::bench(args, memory_budget()),
        Some(Command::Mesh(args)) => mesh::mesh(args),
        Some(Command::Render(args)) => render::render_dir(args),
        Some(Command::Export(args)) => export::export(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Usage(message)) => {
            eprintln!("{message}");
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// The host memory a scene may use: MemAvailable of /proc/meminfo, where it can be read.
fn memory_budget() -> Option<u64> {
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
fn load(path: Option<&Path>, max_memory: Option<u64>) -> Result<Scene, Failure> {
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

fn check(path: &Path, max_memory: Option<u64>) -> Result<(), Failure> {
    let scene = load(Some(path), max_memory)?;
    let [nx, ny, nz] = scene.cells();
    // The exact count is known only after seeding; the estimate is an upper bound.
    // With emitters or a declared capacity, the capacity too (`solver.max_particles`).
    let capacity = if scene.emitter.is_empty() && scene.solver.max_particles.is_none() {
        String::new()
    } else {
        format!(", capacity {} particles", scene.max_particles())
    };
    say!(
        "{}: ok ({nx}x{ny}x{nz} cells, up to {} particles{capacity}, {} frames)",
        path.display(),
        scene.estimated_particles(),
        scene.time.frames
    );
    Ok(())
}

/// The simulation a run drives.
enum Backend {
    Cpu(Box<CpuSimulation>),
    Gpu {
        ctx: Box<GpuContext>,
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
fn pick_gpu(choice: BackendChoice) -> Result<Result<GpuContext, String>, Failure> {
    pick_gpu_for(choice, None)
}

/// [`pick_gpu`] for `scene`: a scene feature the GPU backend lacks sends `auto` to the CPU backend
/// (saying why) and makes `gpu` a usage error (exit 2), before any adapter is looked for.
fn pick_gpu_for(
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
fn set_threads(threads: Option<NonZeroUsize>) -> Result<(), Failure> {
    if let Some(n) = threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n.get())
            .build_global()
            .with_context(|| format!("cannot start {n} worker threads"))?;
    }
    Ok(())
}

/// Starts the backend `choice` picks (see [`pick_gpu`]), saying on stderr which it chose.
fn start_backend(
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
const RING_SLOTS: usize = 3;

impl Backend {
    fn initial(&self) -> Result<FrameRecord, Failure> {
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
    fn advance(&mut self) -> Result<(FrameStats, Vec<FrameRecord>), anyhow::Error> {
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
    fn drain(&mut self) -> Result<Vec<FrameRecord>, anyhow::Error> {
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
    fn identity(&self) -> String {
        checkpoint::identity(&match self {
            Backend::Cpu(_) => "cpu".to_owned(),
            Backend::Gpu { ctx, .. } => format!("gpu {}", ctx.describe()),
        })
    }

    /// The complete simulation state at the last frame simulated (the GPU: every frame in
    /// flight must have been drained).
    fn state(&self) -> Result<SimState, anyhow::Error> {
        match self {
            Backend::Cpu(sim) => Ok(sim.state()),
            Backend::Gpu { ctx, sim, .. } => Ok(sim.state(&ctx.device, &ctx.queue)?),
        }
    }

    /// Continues from `state` (from a checkpoint of `scene` on this backend).
    fn restore(&mut self, scene: &Scene, state: SimState) -> Result<(), Failure> {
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
    fn gpu(&self) -> Option<(&GpuContext, &GpuSimulation)> {
        match self {
            Backend::Cpu(_) => None,
            Backend::Gpu { ctx, sim, .. } => Some((ctx, sim)),
        }
    }

    fn particles(&self) -> u64 {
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

fn run(args: RunArgs) -> Result<(), Failure> {
    let mut scene = load(args.scene.as_deref(), args.max_memory)?;
    if let Some(frames) = args.frames {
        scene.time.frames = frames;
    }
    set_threads(args.threads)?;
    // The whole run's host memory (the scene's state, frame output, the mesher), before any of it
    // is allocated; the scene's state alone was checked with the scene.
    let mesher = if args.mesh {
        Some(args.surface.mesher_bytes(&scene, scene.max_particles())?)
    } else {
        None
    };
    let host = limits::run_host_estimate(&scene, !args.no_frames, mesher);
    let scene_name = args.scene.as_ref().map_or_else(
        || "built-in dam break scene".to_owned(),
        |p| p.display().to_string(),
    );
    limits::check(
        &scene_name,
        "host memory",
        &host,
        limits::host_budget(args.max_memory, memory_budget()),
        "memory budget",
    )
    .map_err(Failure::Usage)?;
    // Before any simulating, so that an unwritable --out costs nothing.
    let out = OutputDir::create(&args.out)?;
    let out_path = out.path().to_owned();

    let started = Instant::now();
    let mut backend = start_backend(
        args.backend,
        &scene,
        !args.no_frames,
        (args.max_memory, &host),
    )?;
    let frames = scene.time.frames;
    let plan = checkpoint::Plan {
        every: args.checkpoint_every,
        keep: args.keep as usize,
    };
    let (hash, identity) = (scene_hash(&scene), backend.identity());
    // With --resume: the newest valid checkpoint's frame, its state restored, stats.jsonl cut
    // back to its rows (the frames after it are written again, identically).
    let mut first = 0;
    let mut stats_rows = out.stats_writer();
    if args.resume {
        remove_stale_temporaries(&out_path);
        match checkpoint::newest(&out_path, hash, &identity)? {
            Some(c) => {
                first = c.state.frame;
                stats_rows = StatsWriter::resume(out.stats_path(), first)
                    .map_err(|e| Failure::Usage(format!("cannot resume: {e}")))?;
                backend.restore(&scene, c.state)?;
                eprintln!("resume: from the checkpoint of frame {first}");
            }
            None => eprintln!(
                "resume: no checkpoint in {}, starting from frame 0",
                out_path.display()
            ),
        }
    }
    checkpoint::poison_from_env(&mut backend);
    // The simulation never waits on disk: a writer thread writes each frame (PLY, then stats).
    let domain = mesh::domain_comment(&scene);
    let writer = FrameWriter::spawn_resumed(
        out,
        !args.no_frames,
        stats_rows,
        move |frame, time| {
            format!(
                "surge {} frame {frame} time {time} s\nx y z in metres, vx vy vz in m/s, y up\n{domain}",
                env!("CARGO_PKG_VERSION")
            )
        },
    );
    let mesher = if args.mesh {
        Some(mesh::Mesher::spawn(
            out_path.clone(),
            &scene,
            &args.surface,
            backend.gpu(),
        )?)
    } else {
        None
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
        gpu_mesh(&backend)?;
        if !submit(&writer, backend.initial()?) {
            return Err(writer_failure(writer, &out_path));
        }
    }

    let bar = progress_bar(u64::from(frames), args.quiet);
    bar.set_position(u64::from(first));
    bar.set_message(format!("| simulating frame {}", first + 1));
    let mut substeps = 0u64;
    let mut simulating_ms = 0.0;
    for frame in first + 1..=frames {
        let t0 = Instant::now();
        let (mut stats, ready) = match backend.advance() {
            Ok(r) => r,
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
        gpu_mesh(&backend).inspect_err(|_| bar.abandon())?;
        for warning in unconverged_warnings(&stats, &scene) {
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
    limits::report_peak_rss(&host);

    let wall = started.elapsed().as_secs_f64();
    let sim_s = simulating_ms * 1e-3;
    let particles = backend.particles();
    let (sps, pps) = if substeps > 0 && sim_s > 0.0 {
        (
            substeps as f64 / sim_s,
            particles as f64 * substeps as f64 / sim_s,
        )
    } else {
        (0.0, 0.0)
    };
    say!(
        "done: {frames} frames, {substeps} substeps, {particles} particles, {wall:.2} s wall ({sim_s:.2} s simulating), {sps:.1} substeps/s, {} particle·substeps/s, output in {}",
        si(pps),
        out_path.display()
    );
    Ok(())
}

/// The warnings a frame's statistics call for: one line per solve (pressure, viscosity) that ended
/// unconverged in every substep of the frame, naming the frame, the largest residual reached, the
/// tolerance and the scene key that caps the iterations. A frame with some converged substeps
/// warns nothing (`stats.jsonl` still counts its unconverged ones).
fn unconverged_warnings(stats: &FrameStats, scene: &Scene) -> Vec<String> {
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
fn si(x: f64) -> String {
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

fn info() -> Result<(), Failure> {
    let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    let backends = desc.backends;
    let instance = wgpu::Instance::new(desc);
    let adapters = pollster::block_on(instance.enumerate_adapters(backends));
    if adapters.is_empty() {
        say!("no GPU adapter found");
        return Ok(());
    }
    let preferred = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        ..Default::default()
    }))
    .ok()
    .map(|a| a.get_info());
    for (i, adapter) in adapters.iter().enumerate() {
        let info = adapter.get_info();
        let l = adapter.limits();
        let mark = if preferred.as_ref() == Some(&info) {
            " [auto]"
        } else {
            ""
        };
        say!("adapter {i}{mark}");
        say!("  backend: {:?}", info.backend);
        say!("  device type: {:?}", info.device_type);
        say!("  name: {}", info.name);
        say!("  driver: {}", info.driver);
        say!("  driver_info: {}", info.driver_info);
        say!(
            "  max_storage_buffer_binding_size: {} ({})",
            l.max_storage_buffer_binding_size,
            bytes(l.max_storage_buffer_binding_size)
        );
        say!(
            "  max_buffer_size: {} ({})",
            l.max_buffer_size,
            bytes(l.max_buffer_size)
        );
        say!(
            "  max_compute_workgroups_per_dimension: {}",
            l.max_compute_workgroups_per_dimension
        );
        say!(
            "  max_storage_buffers_per_shader_stage: {}",
            l.max_storage_buffers_per_shader_stage
        );
        // wgpu has no query for it; `surge run` checks its device estimate against --max-memory.
        say!(
            "  total memory: {}",
            if info.device_type == wgpu::DeviceType::Cpu {
                "host memory (software adapter)"
            } else {
                "unknown (wgpu does not report it; --max-memory caps the device estimate)"
            }
        );
        let f = adapter.features();
        let yes = |feature| if f.contains(feature) { "yes" } else { "no" };
        say!(
            "  timestamp queries: {} (inside encoders: {})",
            yes(wgpu::Features::TIMESTAMP_QUERY),
            yes(wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS)
        );
    }
    if let Some(p) = &preferred {
        if p.device_type == wgpu::DeviceType::Cpu {
            say!(
                "[auto]: the adapter wgpu prefers; it is a software rasterizer, so `--backend auto` runs on the CPU backend (use --backend gpu to run on it)"
            );
        } else {
            say!("[auto]: the adapter `--backend auto` runs on");
        }
    }
    Ok(())
}

/// `134217728` → `128 MiB`.
fn bytes(n: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = n as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if v.fract() == 0.0 {
        format!("{v:.0} {}", UNITS[u])
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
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
