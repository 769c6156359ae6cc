//! The `surge` command line (docs/ARCHITECTURE.md, "Command line, scene and output"): `run`,
//! `check`, `info`, `bench`, `mesh`, `render` and `export`.
//!
//! Exit codes: 0 success; 2 bad usage or an invalid scene (clap's own usage errors exit 2 too);
//! 1 a failure while running. User errors are reported as messages, never as panics.

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};

use surge::bake::{
    BackendChoice, BakeOptions, BakeSummary, Failure, bake, load, memory_budget, pick_gpu,
    set_threads, si, start_backend,
};
use surge::{checkpoint, limits, mesh};
use surge_core::scene_hash;
use surge_io::checkpoint::remove_stale_temporaries;
use surge_io::{OutputDir, StatsWriter};

/// Prints a line to stdout, ignoring a closed pipe (`surge info | head -1` must not panic).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

mod bench;
mod export;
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
        // The command line never asks a bake to stop; only the Python bindings do.
        Err(Failure::Interrupted(message)) => {
            eprintln!("error: {message}");
            ExitCode::from(1)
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
    // With --resume: the newest valid checkpoint's frame, its state restored, stats.jsonl cut
    // back to its rows (the frames after it are written again, identically).
    let mut first = 0;
    let mut stats_rows = out.stats_writer();
    if args.resume {
        remove_stale_temporaries(&out_path);
        let (hash, identity) = (scene_hash(&scene), backend.identity());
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
    let options = BakeOptions {
        frames: !args.no_frames,
        mesh: args.mesh.then_some(&args.surface),
        plan,
        quiet: args.quiet,
    };
    let BakeSummary {
        substeps,
        simulating_ms,
    } = bake(
        &mut backend,
        &scene,
        out,
        stats_rows,
        first,
        &options,
        &mut || false,
    )?;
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
