//! Surface meshes of particle frames: `surge mesh DIR` re-meshes the
//! `frame_*.ply` files of an existing output directory, and `surge run --mesh` meshes each frame
//! as it is written. The reconstruction is [`surge_io::surface`] on the CPU (on a worker thread)
//! or its twin [`surge_gpu::surface`] on the GPU: `surge run --mesh` on the GPU backend meshes
//! from the simulation's own particle buffer after each frame (reading back only the mesh), and
//! `surge mesh --backend gpu` uploads each frame's particles. Each mesh is written atomically
//! beside its frame as `mesh_NNNNNN.obj` (or `.ply`) by the worker thread.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{SyncSender, sync_channel};
use std::thread::JoinHandle;

use clap::{Args, ValueEnum};
use glam::Vec3;
use surge_core::Scene;
use surge_gpu::surface::{GpuSurface, ParticleSource};
use surge_gpu::{GpuContext, GpuSimulation};
use surge_io::surface::{Mesh, SurfaceParams, mesh_particles};
use surge_io::{MeshFormat, mesh_name, read_ply, write_mesh};

use crate::bake::{Failure, load};

/// The PLY comment line that `surge run` writes into every frame, read back by `surge mesh`:
/// `domain X Y Z cell_size DX particles_per_cell N` (metres).
pub fn domain_comment(scene: &Scene) -> String {
    let [x, y, z] = scene.domain.size;
    format!(
        "domain {x} {y} {z} cell_size {} particles_per_cell {}",
        scene.domain.cell_size, scene.solver.particles_per_cell
    )
}

/// What meshing needs to know about the simulation: the domain box and its seeding density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Domain {
    /// Extent of the box from the origin, metres.
    pub size: Vec3,
    /// Simulation cell size, metres.
    pub cell_size: f32,
    /// Particles seeded per cell.
    pub particles_per_cell: u32,
}

impl Domain {
    pub fn of_scene(scene: &Scene) -> Self {
        let [x, y, z] = scene.domain.size.map(|s| s as f32);
        Self {
            size: Vec3::new(x, y, z),
            cell_size: scene.domain.cell_size as f32,
            particles_per_cell: scene.solver.particles_per_cell,
        }
    }

    /// Parses [`domain_comment`]'s line among a frame's comments.
    pub fn from_comments(comments: &[String]) -> Option<Self> {
        comments.iter().find_map(|c| {
            let w: Vec<&str> = c.split_whitespace().collect();
            match w[..] {
                ["domain", x, y, z, "cell_size", dx, "particles_per_cell", n] => {
                    let f = |s: &str| s.parse::<f32>().ok().filter(|v| v.is_finite() && *v > 0.0);
                    Some(Self {
                        size: Vec3::new(f(x)?, f(y)?, f(z)?),
                        cell_size: f(dx)?,
                        particles_per_cell: n.parse().ok().filter(|&n| n > 0)?,
                    })
                }
                _ => None,
            }
        })
    }
}

/// Mesh file format on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Default)]
pub enum FormatArg {
    /// Wavefront OBJ (v, vn, f v//vn).
    #[default]
    Obj,
    /// Binary little-endian PLY (x y z nx ny nz, triangle lists).
    Ply,
}

impl From<FormatArg> for MeshFormat {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Obj => Self::Obj,
            FormatArg::Ply => Self::Ply,
        }
    }
}

/// The reconstruction options shared by `surge mesh` and `surge run --mesh`.
#[derive(Args, Clone, Debug)]
pub struct SurfaceArgs {
    /// Particle radius of the level set, metres (default 1.35 × cell_size /
    /// particles_per_cell^(1/3)); the kernel radius is 3.25 times it. The default is calibrated
    /// for the default --mesh-smoothing.
    #[arg(long = "mesh-radius", visible_alias = "radius", value_name = "METRES")]
    pub radius: Option<f32>,
    /// Samples of the level set per simulation cell along each axis.
    #[arg(long = "mesh-resolution", visible_alias = "resolution", value_name = "N", default_value_t = 2,
          value_parser = clap::value_parser!(u32).range(1..=16))]
    pub resolution: u32,
    /// Passes of the level-set filter along each axis (0: the raw field). Default: a filter of the
    /// same width in metres at every --mesh-resolution (3 passes of (1, 2, 1)/4 at 2).
    #[arg(long = "mesh-smoothing", visible_alias = "smoothing", value_name = "N",
          value_parser = clap::value_parser!(u32).range(0..=64))]
    pub smoothing: Option<u32>,
    /// Mesh file format.
    #[arg(long = "mesh-format", visible_alias = "format", value_enum, default_value_t = FormatArg::Obj)]
    pub format: FormatArg,
}

/// The command line's defaults (what `surge run --mesh` uses without other options), for the
/// Python bindings' `bake(mesh=True)`; the test below holds them to clap's.
impl Default for SurfaceArgs {
    fn default() -> Self {
        Self {
            radius: None,
            resolution: 2,
            smoothing: None,
            format: FormatArg::Obj,
        }
    }
}

impl SurfaceArgs {
    /// Host bytes the mesher of `surge run --mesh` needs for `scene` with `particles` particles:
    /// the level-set lattice (φ and its filtered copy, f32) and marching tetrahedra's edge-vertex table (7 × u32 a
    /// node), the binned copy of the particles with their bin keys, and the frames queued for it
    /// (two) and in hand (one). The output mesh itself is not counted (it grows with the surface).
    pub fn mesher_bytes(&self, scene: &Scene, particles: u64) -> Result<f64, Failure> {
        let domain = Domain::of_scene(scene);
        let p = self.params(&domain)?;
        let (_, dims) = surge_io::surface::LevelSet::grid_for_domain(domain.size, p.spacing);
        let nodes: f64 = dims.iter().map(|&n| n as f64).product();
        Ok(nodes * (2.0 * 4.0 + 7.0 * 4.0) + particles as f64 * (12.0 + 8.0 + 12.0 + 3.0 * 12.0))
    }

    fn params(&self, domain: &Domain) -> Result<SurfaceParams, Failure> {
        let mut p =
            SurfaceParams::for_grid(domain.cell_size, domain.particles_per_cell, self.resolution);
        if let Some(passes) = self.smoothing {
            p.smoothing = passes;
        }
        if let Some(r) = self.radius {
            if !(r.is_finite() && r > 0.0) {
                return Err(Failure::Usage(format!(
                    "--mesh-radius {r}: the particle radius must be a positive number of metres"
                )));
            }
            p.kernel_radius = surge_io::surface::KERNEL_PER_RADIUS * r;
            p.radius = r;
        }
        Ok(p)
    }
}

/// `surge mesh DIR`.
#[derive(Args)]
pub struct MeshArgs {
    /// An output directory of `surge run` (its frame_*.ply files are meshed).
    dir: PathBuf,
    /// Take the domain from this scene instead of the frames' header comments (for frames written
    /// by other tools).
    #[arg(long)]
    scene: Option<PathBuf>,
    #[command(flatten)]
    surface: SurfaceArgs,
    /// Where to reconstruct: `cpu`, or `gpu` (the same meshes to float rounding; needs an adapter,
    /// lavapipe included).
    #[arg(long, value_enum, default_value_t = MeshBackend::Cpu)]
    backend: MeshBackend,
}

/// `surge mesh --backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum MeshBackend {
    /// surge_io::surface, on every core.
    Cpu,
    /// surge_gpu::surface, on the adapter `surge run --backend gpu` would use.
    Gpu,
}

/// The `frame_NNNNNN.ply` files of `dir`, in frame order.
pub fn frames_in(dir: &Path) -> Result<Vec<(u32, PathBuf)>, Failure> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        Failure::Usage(format!("{}: cannot list the directory: {e}", dir.display()))
    })?;
    let mut frames: Vec<(u32, PathBuf)> = entries
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let n = name.strip_prefix("frame_")?.strip_suffix(".ply")?;
            (n.len() >= 6 && n.bytes().all(|b| b.is_ascii_digit()))
                .then(|| Some((n.parse().ok()?, e.path())))?
        })
        .collect();
    frames.sort();
    if frames.is_empty() {
        return Err(Failure::Usage(format!(
            "{}: no frame_NNNNNN.ply files to work on (run `surge run --out {}` first)",
            dir.display(),
            dir.display()
        )));
    }
    Ok(frames)
}

pub fn mesh(args: MeshArgs) -> Result<(), Failure> {
    let frames = frames_in(&args.dir)?;
    let from_scene = match &args.scene {
        Some(p) => Some(Domain::of_scene(&load(Some(p), None)?)),
        None => None,
    };
    let format = MeshFormat::from(args.surface.format);
    let mut gpu = match args.backend {
        MeshBackend::Cpu => None,
        MeshBackend::Gpu => {
            let ctx = GpuContext::headless().map_err(|e| Failure::Run(e.into()))?;
            eprintln!("mesh: gpu on {}", ctx.describe());
            Some(Uploads::new(ctx))
        }
    };
    let mut triangles = 0usize;
    for (frame, path) in &frames {
        let ply = read_ply(path).map_err(|e| Failure::Usage(e.to_string()))?;
        let domain = match from_scene.or_else(|| Domain::from_comments(&ply.comments)) {
            Some(d) => d,
            None => {
                return Err(Failure::Usage(format!(
                    "{}: no `comment domain … cell_size … particles_per_cell …` line in the header; \
                     pass the scene with --scene",
                    path.display()
                )));
            }
        };
        let params = args.surface.params(&domain)?;
        let m = match &mut gpu {
            Some(g) => g.mesh(&ply.positions, domain.size, &params)?,
            None => mesh_particles(&ply.positions, domain.size, &params),
        };
        triangles += m.triangles.len();
        let out = args.dir.join(mesh_name(*frame, format));
        write_mesh(&out, &m, format, &mesh_comment(*frame, &params))?;
    }
    say!(
        "meshed {} frames ({triangles} triangles) in {}",
        frames.len(),
        args.dir.display()
    );
    Ok(())
}

/// `surge mesh --backend gpu`: a device, and the reconstruction of the last frame's domain,
/// parameters and particle capacity (rebuilt when a frame needs another).
struct Uploads {
    ctx: GpuContext,
    last: Option<(Vec3, SurfaceParams, u32, wgpu::Buffer, GpuSurface)>,
}

impl Uploads {
    fn new(ctx: GpuContext) -> Self {
        Self { ctx, last: None }
    }

    /// Uploads `positions` and meshes them on the GPU.
    fn mesh(
        &mut self,
        positions: &[Vec3],
        domain: Vec3,
        params: &SurfaceParams,
    ) -> Result<Mesh, Failure> {
        let (device, queue) = (&self.ctx.device, &self.ctx.queue);
        let gpu = |e: surge_gpu::GpuError| Failure::Run(e.into());
        let n = u32::try_from(positions.len())
            .map_err(|_| Failure::Usage(format!("{} particles: too many", positions.len())))?;
        let last = match self.last.take() {
            Some(l) if l.0 == domain && l.1 == *params && l.2 >= n => l,
            _ => {
                let capacity = n.max(1);
                let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("surge.mesh_positions"),
                    size: u64::from(capacity) * 16,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                let source = ParticleSource {
                    positions: &buffer,
                    ids: None,
                    capacity,
                };
                let surface =
                    GpuSurface::new(device, queue, domain, params, source).map_err(gpu)?;
                (domain, *params, capacity, buffer, surface)
            }
        };
        let (.., buffer, surface) = self.last.insert(last);
        // array<vec4<f32>>: x y z 1, little-endian as the GPU reads it.
        let bytes: Vec<u8> = positions
            .iter()
            .flat_map(|p| [p.x, p.y, p.z, 1.0])
            .flat_map(f32::to_le_bytes)
            .collect();
        if !bytes.is_empty() {
            queue.write_buffer(buffer, 0, &bytes);
        }
        surface.mesh(device, queue, n).map_err(gpu)
    }
}

fn mesh_comment(frame: u32, p: &SurfaceParams) -> String {
    format!(
        "surge {} surface of frame {frame}: Zhu-Bridson level set, radius {} m, kernel radius {} m, \
         spacing {} m, marching tetrahedra; metres, y up",
        env!("CARGO_PKG_VERSION"),
        p.radius,
        p.kernel_radius,
        p.spacing
    )
}

/// What the mesher thread is handed for a frame.
enum Job {
    /// Particles to mesh on the CPU.
    Particles(Vec<Vec3>),
    /// A mesh made on the GPU, to write.
    Mesh(Mesh),
}

/// `surge run --mesh`: a worker that meshes (CPU) or writes (GPU meshes) each frame as it is
/// handed over, so the simulation does not wait for it (two frames may queue, then it applies
/// back-pressure like the frame writer). On the GPU backend the mesh is made on the GPU from the
/// simulation's particle buffer by [`Self::gpu_frame`], right after each frame.
pub struct Mesher {
    tx: Option<SyncSender<(u32, Job)>>,
    handle: Option<JoinHandle<Result<u32, surge_io::IoError>>>,
    /// The GPU reconstruction on the simulation's buffers (GPU backend), else `None`.
    gpu: Option<RefCell<GpuSurface>>,
}

impl Mesher {
    /// Starts the worker; with `gpu` (the GPU backend's device and simulation, after any resume)
    /// the frames are meshed on the GPU, unless its surface pass cannot bind the particles (then
    /// on the CPU from the frames' particles, saying so).
    pub fn spawn(
        dir: PathBuf,
        scene: &Scene,
        args: &SurfaceArgs,
        gpu: Option<(&GpuContext, &GpuSimulation)>,
    ) -> Result<Self, Failure> {
        let params = args.params(&Domain::of_scene(scene))?;
        let size = Domain::of_scene(scene).size;
        let format = MeshFormat::from(args.format);
        let gpu = match gpu {
            Some((ctx, sim)) => {
                match GpuSurface::for_simulation(&ctx.device, &ctx.queue, sim, &params) {
                    Ok(s) => Some(RefCell::new(s)),
                    Err(e) => {
                        eprintln!("mesh: on the CPU ({e})");
                        None
                    }
                }
            }
            None => None,
        };
        let (tx, rx) = sync_channel::<(u32, Job)>(2);
        let handle = std::thread::Builder::new()
            .name("surge-mesher".into())
            .spawn(move || {
                let mut n = 0;
                for (frame, job) in rx {
                    let m = match job {
                        Job::Particles(positions) => mesh_particles(&positions, size, &params),
                        Job::Mesh(m) => m,
                    };
                    let path = dir.join(mesh_name(frame, format));
                    write_mesh(&path, &m, format, &mesh_comment(frame, &params))?;
                    n += 1;
                }
                Ok(n)
            })
            .map_err(|e| Failure::Run(anyhow::anyhow!("cannot start the mesher thread: {e}")))?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
            gpu,
        })
    }

    /// Queues a frame's particles for the CPU; `false` when the worker stopped on an error
    /// ([`Self::finish`] returns it). Ignored (`true`) when the GPU meshes.
    pub fn submit(&self, frame: u32, positions: Vec<Vec3>) -> bool {
        if self.gpu.is_some() {
            return true;
        }
        self.send(frame, Job::Particles(positions))
    }

    /// Meshes the simulation's current frame on the GPU and queues the mesh, when this mesher runs
    /// on the GPU (call it after frame 0 and after each frame, before the next). A worker that
    /// stopped refuses the mesh; [`Self::finish`] reports why.
    pub fn gpu_frame(&self, gpu: Option<(&GpuContext, &GpuSimulation)>) -> Result<(), Failure> {
        let (Some(surface), Some((ctx, sim))) = (&self.gpu, gpu) else {
            return Ok(());
        };
        let m = surface
            .borrow_mut()
            .mesh(&ctx.device, &ctx.queue, sim.particle_count())
            .map_err(|e| Failure::Run(e.into()))?;
        self.send(sim.frame_index(), Job::Mesh(m));
        Ok(())
    }

    fn send(&self, frame: u32, job: Job) -> bool {
        self.tx
            .as_ref()
            .is_some_and(|tx| tx.send((frame, job)).is_ok())
    }

    /// Waits for every queued mesh; the number written or the first error.
    pub fn finish(mut self) -> Result<u32, Failure> {
        self.tx = None;
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(r)) => r.map_err(Failure::from),
            _ => Err(Failure::Run(anyhow::anyhow!(
                "the mesher thread stopped unexpectedly"
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// `SurfaceArgs::default()` is what the command line gives when no option is set.
    #[test]
    fn default_surface_args_are_the_command_lines() {
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            surface: SurfaceArgs,
        }
        let parsed = Cli::parse_from(["surge"]).surface;
        let default = SurfaceArgs::default();
        assert_eq!(parsed.radius, default.radius);
        assert_eq!(parsed.resolution, default.resolution);
        assert_eq!(parsed.smoothing, default.smoothing);
        assert_eq!(parsed.format, default.format);
    }
}
