//! `surge bench`: the standard cases timed on the chosen backend and on the CPU backend in one run,
//! each against the copy bandwidth of its device measured in the same run (BENCHMARKS.md).
//!
//! Per case and backend, in this order:
//! 1. setup: seeding and, on the GPU, the upload and pipeline compilation (timed apart);
//! 2. warm-up: one substep of the first frame, `dt0 = (1/fps) / n0` with `n0` the CFL plan of
//!    [`surge_core::timestep::frame_substeps`] at rest, untimed. On the GPU it is a frame of one
//!    substep: it pays the first dispatch of every pipeline and lets the host trim the pressure
//!    iterations it records to what the solves need (the first frame records `max_iterations`);
//! 3. profile: one more frame as the CFL plan splits it, for the per-pass times. CPU: wall clock
//!    per pass inside the substep ([`surge_core::FrameStats::pass_ms`]); GPU:
//!    [`surge_gpu::GpuSimulation::profile_frame`] on a device that asked for
//!    [`surge_gpu::timestamps::TIMESTAMP_FEATURES`]: GPU timestamp queries in one command buffer
//!    where the adapter has them, else one submission per pass, each including a submit-and-wait
//!    round trip ([`surge_gpu::timestamps::PassTiming`] says which, as does the report);
//! 4. timed: `--substeps` substeps at one fixed `dt`, the CFL plan's substep after the profile
//!    frame, `(1/fps) / frame_substeps(max speed)`. The GPU records them all into one encoder,
//!    submits once and waits once, with the frame's statistics readback, as `surge run` does; the
//!    CPU calls [`surge_cpu::CpuSimulation::step`] with the GPU's `dt` when both run, so both
//!    backends take the same substeps.
//!
//! Achieved bandwidth = the traffic model's bytes per substep ([`traffic`]) over the timed
//! milliseconds per substep, set against the copy bandwidth: a WGSL copy on the GPU
//! ([`surge_gpu::measure_copy_bandwidth`]), a rayon copy at the configured thread count on the CPU
//! ([`cpu_copy_bandwidth`]).

mod report;
mod traffic;

use std::num::NonZeroUsize;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use rayon::prelude::*;
use surge_core::{FluidBox, FrameStats, Scene, Transfer};
use surge_cpu::CpuSimulation;
use surge_gpu::CopyBandwidth;
use surge_gpu::Sizes;
use surge_gpu::timestamps::{PassTiming, TIMESTAMP_FEATURES};
use surge_gpu::{GpuContext, GpuError, GpuSimulation};

use crate::{BackendChoice, Failure};

/// Timed substeps per case and backend when `--substeps` is not given.
pub const DEFAULT_SUBSTEPS: u32 = 10;
/// Most timed substeps: the GPU records them into one frame, whose report block has a row per
/// substep.
const MAX_SUBSTEPS: u32 = surge_gpu::MAX_SUBSTEPS_PER_FRAME;
/// Target length of one timed batch of copies, seconds.
const COPY_BATCH_SECONDS: f64 = 0.2;

/// Arguments of `surge bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Backend timed next to the CPU backend: `auto` takes a hardware GPU adapter when there is
    /// one, else only the CPU backend runs; `cpu` runs the CPU backend alone.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// Cases, comma-separated (default: all). Without this flag a software GPU adapter such as
    /// lavapipe runs only `default` (a medium substep takes it tens of seconds); cases named here
    /// run.
    #[arg(long, value_enum, value_delimiter = ',')]
    cases: Option<Vec<Case>>,
    /// Timed substeps per case and backend, after one warm-up substep and one profiled frame.
    #[arg(long, default_value_t = DEFAULT_SUBSTEPS,
          value_parser = clap::value_parser!(u32).range(1..i64::from(MAX_SUBSTEPS)))]
    substeps: u32,
    /// Worker threads of the CPU backend and the CPU copy (default: one per core).
    #[arg(long)]
    threads: Option<NonZeroUsize>,
    /// Print one JSON document with every figure instead of the tables.
    #[arg(long)]
    json: bool,
}

/// A standard benchmark case: the built-in dam break, refined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Case {
    /// The built-in dam break: 80×40×20 cells, 120 000 particles.
    Default,
    /// 128×64×64 cells, 983 040 particles.
    Medium,
    /// 256×128×128 cells, 7 864 320 particles, where memory allows.
    Large,
}

impl Case {
    const ALL: [Case; 3] = [Case::Default, Case::Medium, Case::Large];

    /// The name used on the command line and in the output.
    pub fn name(self) -> &'static str {
        match self {
            Case::Default => "default",
            Case::Medium => "medium",
            Case::Large => "large",
        }
    }

    /// The case's scene, built from [`Scene::dam_break`] (0.8 × 0.4 × 0.2 m, 80×40×20 cells, a
    /// 0.25 × 0.3 m column across the tank's depth). `medium` and `large` keep the tank's length and
    /// height, make it as deep as it is high (0.4 m, the column still spanning the depth) and
    /// refine the cells to 128 and 256 along x: 128×64×64 and 256×128×128 cells, the column 40×48×64
    /// and 80×96×128 cells, at 8 particles per cell 983 040 and 7 864 320 particles.
    pub fn scene(self) -> Scene {
        let mut scene = Scene::dam_break();
        let cells_x = match self {
            Case::Default => return scene,
            Case::Medium => 128.0,
            Case::Large => 256.0,
        };
        let [length, height, _] = scene.domain.size;
        let depth = height;
        scene.domain.size = [length, height, depth];
        scene.domain.cell_size = length / cells_x;
        let column = scene.fluid[0].max;
        scene.fluid = vec![FluidBox {
            min: [0.0; 3],
            max: [column[0], column[1], depth],
        }];
        scene
    }
}

/// One backend's figures on one case.
pub struct Measured {
    /// The case.
    pub case: Case,
    /// `gpu` or `cpu`.
    pub backend: &'static str,
    /// Particles.
    pub particles: u64,
    /// Cells along x, y, z.
    pub grid: [usize; 3],
    /// Fluid cells after the timed substeps (the pressure unknowns).
    pub fluid_cells: u64,
    /// Setup wall time, ms.
    pub setup_ms: f64,
    /// The fixed time step of the timed substeps, s.
    pub dt: f64,
    /// Timed substeps.
    pub substeps: u32,
    /// Wall time of the timed substeps, s.
    pub seconds: f64,
    /// Pressure iterations over the timed substeps.
    pub pressure_iterations: u64,
    /// Substeps of the profiled frame.
    pub profile_substeps: u32,
    /// Milliseconds per pass of the profiled frame, summed over its substeps, in step order.
    pub pass_ms: Vec<(&'static str, f64)>,
    /// How the GPU's `pass_ms` were measured; `None` on the CPU (wall clock per pass).
    pub pass_timing: Option<PassTiming>,
    /// Estimated bytes per substep, per pass (the traffic model), in step order.
    pub traffic: Vec<(&'static str, f64)>,
    /// The copy bandwidth of the device, bytes/s.
    pub bandwidth: f64,
    /// The pressure solves' dispatches over the timed substeps (GPU only;
    /// [`surge_gpu::DispatchCounts`] says what recorded, working and empty mean).
    pub dispatches: Option<surge_gpu::DispatchCounts>,
}

impl Measured {
    /// `count` of the pressure solves' dispatches per timed substep; `None` (JSON `null`) on the
    /// CPU.
    pub fn dispatches_per_substep(
        &self,
        count: impl Fn(&surge_gpu::DispatchCounts) -> u64,
    ) -> Option<f64> {
        self.dispatches
            .map(|d| count(&d) as f64 / f64::from(d.substeps.max(1)))
    }

    /// Timed substeps per second.
    pub fn substeps_per_second(&self) -> f64 {
        f64::from(self.substeps) / self.seconds
    }

    /// Milliseconds per timed substep.
    pub fn ms_per_substep(&self) -> f64 {
        1e3 * self.seconds / f64::from(self.substeps)
    }

    /// Mean pressure iterations per timed substep.
    pub fn iterations_per_substep(&self) -> f64 {
        self.pressure_iterations as f64 / f64::from(self.substeps)
    }

    /// Estimated bytes per substep, all passes.
    pub fn traffic_bytes(&self) -> f64 {
        self.traffic.iter().map(|(_, b)| b).sum()
    }

    /// Achieved bytes/s: the model's bytes per substep over the timed time per substep.
    pub fn achieved(&self) -> f64 {
        self.traffic_bytes() / (self.seconds / f64::from(self.substeps))
    }

    /// Milliseconds the model's traffic takes at the copy bandwidth.
    pub fn traffic_ms(&self) -> f64 {
        1e3 * self.traffic_bytes() / self.bandwidth
    }

    /// Cells.
    pub fn cells(&self) -> u64 {
        self.grid.iter().map(|&n| n as u64).product()
    }
}

/// A case a backend did not run, and why.
pub struct Skipped {
    /// The case.
    pub case: Case,
    /// `gpu` or `cpu`.
    pub backend: &'static str,
    /// Why, in words.
    pub reason: String,
}

/// A copy bandwidth and how it was measured.
pub struct Bandwidth {
    /// `gpu` or `cpu`.
    pub backend: &'static str,
    /// The method, in words.
    pub method: String,
    /// The measurement.
    pub copy: CopyBandwidth,
}

/// The machine, as the output names it.
pub struct Machine {
    /// CPU model name (`/proc/cpuinfo`), or `unknown`.
    pub cpu_model: String,
    /// Worker threads of the CPU backend.
    pub threads: usize,
    /// Hardware threads the OS reports.
    pub logical_cores: usize,
    /// The GPU adapter, when one runs.
    pub gpu: Option<wgpu::AdapterInfo>,
}

/// Everything one `surge bench` run measured.
pub struct Report {
    /// The machine.
    pub machine: Machine,
    /// Timed substeps per case and backend.
    pub substeps: u32,
    /// Copy bandwidths, GPU first.
    pub bandwidth: Vec<Bandwidth>,
    /// Figures per case and backend, in run order.
    pub results: Vec<Measured>,
    /// Cases not run.
    pub skipped: Vec<Skipped>,
}

/// Runs `surge bench`.
pub fn bench(args: BenchArgs, memory_budget: Option<u64>) -> Result<(), Failure> {
    crate::set_threads(args.threads)?;
    let gpu = match crate::pick_gpu(args.backend)? {
        Ok(ctx) => {
            // Timestamp queries for the profiled frame, where the adapter has them.
            let ctx = ctx
                .with_features(TIMESTAMP_FEATURES)
                .map_err(|e| Failure::Run(e.into()))?;
            eprintln!("bench: gpu on {} and the cpu backend", ctx.describe());
            Some(ctx)
        }
        Err(why) => {
            eprintln!("bench: cpu backend only{why}");
            None
        }
    };
    let named = args.cases.is_some();
    let mut cases: Vec<Case> = Vec::new();
    for case in args.cases.unwrap_or_else(|| Case::ALL.to_vec()) {
        if !cases.contains(&case) {
            cases.push(case);
        }
    }

    let machine = Machine {
        cpu_model: cpu_model(),
        threads: rayon::current_num_threads(),
        logical_cores: std::thread::available_parallelism().map_or(0, NonZeroUsize::get),
        gpu: gpu.as_ref().map(|ctx| ctx.adapter.get_info()),
    };
    let mut bandwidth = Vec::new();
    let mut gpu_bandwidth = 0.0;
    if let Some(ctx) = &gpu {
        let bytes = surge_gpu::copy_buffer_bytes(&ctx.device.limits());
        eprintln!("bench: gpu copy bandwidth ({} MiB)", bytes >> 20);
        let copy =
            surge_gpu::measure_copy_bandwidth(&ctx.device, &ctx.queue, bytes, COPY_BATCH_SECONDS)
                .context("measuring the GPU copy bandwidth")?;
        gpu_bandwidth = copy.bytes_per_second();
        bandwidth.push(Bandwidth {
            backend: "gpu",
            method: format!(
                "WGSL copy of {} MiB (shaders/bandwidth_copy.wgsl)",
                copy.buffer_bytes >> 20
            ),
            copy,
        });
    }
    let cpu_bytes = cpu_copy_bytes(memory_budget);
    eprintln!("bench: cpu copy bandwidth ({} MiB)", cpu_bytes >> 20);
    let copy = cpu_copy_bandwidth(cpu_bytes, COPY_BATCH_SECONDS);
    let cpu_bandwidth = copy.bytes_per_second();
    bandwidth.push(Bandwidth {
        backend: "cpu",
        method: format!(
            "rayon copy of {} MiB, {} threads",
            copy.buffer_bytes >> 20,
            machine.threads
        ),
        copy,
    });

    let mut results = Vec::new();
    let mut skipped = Vec::new();
    for &case in &cases {
        let scene = case.scene();
        let mut dt = None;
        if let Some(ctx) = &gpu {
            match gpu_skip(ctx, case, &scene, named, memory_budget) {
                Some(reason) => skipped.push(Skipped {
                    case,
                    backend: "gpu",
                    reason,
                }),
                None => {
                    eprintln!("bench: {} on gpu", case.name());
                    match run_gpu(ctx, case, &scene, args.substeps, gpu_bandwidth) {
                        Ok(m) => {
                            dt = Some(m.dt);
                            results.push(m);
                        }
                        Err(GpuError::Limit { what, need, limit }) => skipped.push(Skipped {
                            case,
                            backend: "gpu",
                            reason: format!("needs {need} but the device allows {limit} ({what})"),
                        }),
                        Err(e) => {
                            return Err(anyhow::Error::from(e)
                                .context(format!("case {} on the GPU", case.name()))
                                .into());
                        }
                    }
                }
            }
        }
        let problems = scene.validate(memory_budget);
        if problems.is_empty() {
            eprintln!("bench: {} on cpu", case.name());
            let m = run_cpu(case, &scene, args.substeps, dt, cpu_bandwidth)
                .with_context(|| format!("case {} on the CPU", case.name()))?;
            results.push(m);
        } else {
            skipped.push(Skipped {
                case,
                backend: "cpu",
                reason: problems
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join("; "),
            });
        }
    }
    for s in &skipped {
        eprintln!(
            "bench: skipped {} on {}: {}",
            s.case.name(),
            s.backend,
            s.reason
        );
    }
    let report = Report {
        machine,
        substeps: args.substeps,
        bandwidth,
        results,
        skipped,
    };
    let text = if args.json {
        report::json(&report)
    } else {
        report::tables(&report)
    };
    say!("{}", text.trim_end());
    Ok(())
}

/// Why the GPU does not run `case`, or `None` when it does: a software adapter runs only the
/// default case unless the case was named; the GPU backend seeds on the host, so the scene must fit
/// the host's memory; the buffers must fit the device's limits.
fn gpu_skip(
    ctx: &GpuContext,
    case: Case,
    scene: &Scene,
    named: bool,
    memory_budget: Option<u64>,
) -> Option<String> {
    let info = ctx.adapter.get_info();
    if info.device_type == wgpu::DeviceType::Cpu && case != Case::Default && !named {
        return Some(format!(
            "{} is a software adapter (tens of seconds a substep at this size); \
             name the case in --cases to run it",
            info.name
        ));
    }
    if let Some(p) = scene.validate(memory_budget).first() {
        return Some(format!("the host cannot seed it: {p}"));
    }
    let apic = scene.solver.transfer == Transfer::Apic;
    let sizes = Sizes::new(&scene.grid(), scene.estimated_particles()).with_affine(apic);
    sizes
        .check(&ctx.device.limits())
        .err()
        .map(|e| e.to_string())
}

/// Counts of `scene` for the traffic model.
fn counts(
    sim_grid: &surge_core::Grid,
    scene: &Scene,
    particles: u64,
    fluid_cells: u64,
    iterations_per_substep: f64,
) -> traffic::Counts {
    let (cells, faces, wall_faces) = traffic::Counts::of_grid(sim_grid);
    traffic::Counts {
        particles: particles as f64,
        cells,
        faces,
        wall_faces,
        fluid_cells: fluid_cells as f64,
        layers: scene.time.cfl.ceil() + 2.0,
        pressure_iterations: iterations_per_substep,
        pressure: scene.solver.pressure,
        // The standard cases are inviscid: the viscosity pass does nothing.
        viscosity_iterations: 0.0,
        apic: scene.solver.transfer == Transfer::Apic,
    }
}

/// One GPU frame of `substeps` substeps, recorded into one encoder, submitted and waited for once
/// (as [`GpuSimulation::frame`] does, whatever number of substeps the CFL plan asked for). Returns
/// the planned substep count (`dt = (1/fps) / planned`) and the frame's statistics.
fn gpu_substeps(
    sim: &mut GpuSimulation,
    ctx: &GpuContext,
    substeps: u32,
) -> Result<(u32, FrameStats), GpuError> {
    let (device, queue) = (&ctx.device, &ctx.queue);
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let planned = sim.begin_frame(queue)?;
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("surge.bench"),
    });
    for _ in 0..substeps {
        sim.step(&mut encoder);
    }
    sim.end_frame(&mut encoder);
    queue.submit([encoder.finish()]);
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(GpuError::Validation(e.to_string()));
    }
    Ok((planned, sim.finish_frame(device)?))
}

fn run_gpu(
    ctx: &GpuContext,
    case: Case,
    scene: &Scene,
    substeps: u32,
    bandwidth: f64,
) -> Result<Measured, GpuError> {
    let t0 = Instant::now();
    let mut sim = GpuSimulation::new(&ctx.device, &ctx.queue, scene)?;
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::DeviceLost(e.to_string()))?;
    let setup_ms = t0.elapsed().as_secs_f64() * 1e3;
    gpu_substeps(&mut sim, ctx, 1)?;
    let profile = sim.profile_frame(&ctx.device, &ctx.queue)?;
    let t0 = Instant::now();
    let (planned, stats) = gpu_substeps(&mut sim, ctx, substeps)?;
    let seconds = t0.elapsed().as_secs_f64();
    let dispatches = Some(sim.dispatch_counts());
    let dt = 1.0 / scene.time.fps / f64::from(planned);

    let grid = sim.grid();
    let (positions, _) = sim.read_particles(&ctx.device, &ctx.queue)?;
    let mut occupied = vec![false; grid.cell_count()];
    for &x in &positions {
        occupied[surge_cpu::bin::cell_of(&grid, x)] = true;
    }
    let fluid_cells = occupied.iter().filter(|&&o| o).count() as u64;
    let particles = u64::from(sim.particle_count());
    let n = counts(
        &grid,
        scene,
        particles,
        fluid_cells,
        stats.pressure_iterations as f64 / f64::from(substeps),
    );
    Ok(Measured {
        case,
        backend: "gpu",
        particles,
        grid: grid.dims,
        fluid_cells,
        setup_ms,
        dt,
        substeps,
        seconds,
        pressure_iterations: stats.pressure_iterations,
        profile_substeps: profile.substeps,
        pass_ms: profile.pass_ms,
        pass_timing: Some(PassTiming::of(&ctx.device)),
        traffic: surge_gpu::GPU_PASSES
            .iter()
            .map(|&p| {
                // The reorder pass records nothing when the particles are not reordered.
                let runs = p != "reorder" || sim.reorders();
                let bytes = if runs {
                    traffic::pass_bytes(&traffic::GPU, &n, p)
                } else {
                    0.0
                };
                (p, bytes)
            })
            .collect(),
        bandwidth,
        dispatches,
    })
}

/// Runs `case` on the CPU; `dt` is the GPU's fixed step when the GPU ran the case first.
fn run_cpu(
    case: Case,
    scene: &Scene,
    substeps: u32,
    dt: Option<f64>,
    bandwidth: f64,
) -> anyhow::Result<Measured> {
    let frame_time = 1.0 / scene.time.fps;
    let plan = |sim: &CpuSimulation| {
        frame_time / surge_core::timestep::frame_substeps(scene, sim.max_speed())
    };
    let t0 = Instant::now();
    let mut sim = CpuSimulation::new(scene)?;
    let setup_ms = t0.elapsed().as_secs_f64() * 1e3;
    sim.step(plan(&sim))?;
    // The rest of frame 1, split by the CFL plan: the per-pass times.
    let profile = sim.advance_frame()?;
    let dt = dt.unwrap_or_else(|| plan(&sim));
    let mut iterations = 0;
    let t0 = Instant::now();
    for _ in 0..substeps {
        iterations += u64::from(sim.step(dt)?.pressure_iterations);
    }
    let seconds = t0.elapsed().as_secs_f64();
    let particles = sim.positions().len() as u64;
    let fluid_cells = sim.fluid_cells() as u64;
    let grid = sim.grid();
    let n = counts(
        &grid,
        scene,
        particles,
        fluid_cells,
        iterations as f64 / f64::from(substeps),
    );
    Ok(Measured {
        case,
        backend: "cpu",
        particles,
        grid: grid.dims,
        fluid_cells,
        setup_ms,
        dt,
        substeps,
        seconds,
        pressure_iterations: iterations,
        profile_substeps: profile.substeps,
        pass_ms: profile.pass_ms,
        pass_timing: None,
        traffic: surge_cpu::PASSES
            .iter()
            .map(|&p| (p, traffic::pass_bytes(&traffic::CPU, &n, p)))
            .collect(),
        bandwidth,
        dispatches: None,
    })
}

/// The CPU model name from `/proc/cpuinfo` (Linux), else `unknown`.
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, name)| name.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown".to_owned())
}

/// Bytes of each buffer of the CPU copy: [`surge_gpu::MAX_COPY_BYTES`], or less where the
/// two buffers would take more than a quarter of the available memory (at least 1 MiB).
fn cpu_copy_bytes(memory_budget: Option<u64>) -> usize {
    let max = surge_gpu::MAX_COPY_BYTES;
    let bytes = memory_budget.map_or(max, |b| (b / 8).clamp(1 << 20, max));
    usize::try_from(bytes).unwrap_or(1 << 20)
}

/// Bytes one rayon task copies.
const CPU_COPY_CHUNK: usize = 1 << 20;

/// The host's copy bandwidth: a rayon copy of `bytes` (1 MiB chunks, one task each) on the global
/// pool, timed as the GPU copy is (an untimed warm-up copy that also faults in the destination's
/// pages, a probe, then the best of three batches of about `batch_seconds`); one copy moves `2 ×
/// bytes` (the source read once, the destination written once).
pub fn cpu_copy_bandwidth(bytes: usize, batch_seconds: f64) -> CopyBandwidth {
    let src = vec![0x5au8; bytes];
    let mut dst = vec![0u8; bytes];
    let mut batch = |copies: u32| {
        let t0 = Instant::now();
        for _ in 0..copies {
            dst.par_chunks_mut(CPU_COPY_CHUNK)
                .zip(src.par_chunks(CPU_COPY_CHUNK))
                .for_each(|(d, s)| d.copy_from_slice(s));
            std::hint::black_box(&mut dst);
        }
        t0.elapsed().as_secs_f64()
    };
    batch(1);
    let probe = batch(2) / 2.0;
    let copies = if probe > 0.0 {
        (batch_seconds / probe).ceil().clamp(2.0, 4096.0) as u32
    } else {
        4096
    };
    let batches = 3;
    let best = (0..batches)
        .map(|_| batch(copies))
        .fold(f64::INFINITY, f64::min);
    CopyBandwidth {
        buffer_bytes: bytes as u64,
        copies_per_batch: copies,
        batches,
        best_batch_seconds: best.max(1e-9),
    }
}
