//! What Surge asks of a wgpu device: the limits and features its pipelines and buffers need, for
//! apps that create the device themselves and for the check [`crate::GpuSimulation`] and
//! [`crate::Pipelines`] run before they create anything.
//!
//! The pipeline figures are computed from [`SHADERS`], the bind group layouts the passes are
//! built with (the same `const` binding lists [`crate::kernel::ComputeKernel::new`] lays out), so a
//! pass that grows a binding raises them with it; `tests/shaders.rs` checks the workgroup figures
//! against naga's reflection of the WGSL, and `tests/gpu_limits.rs` that no layout created at run
//! time is wider than the table says. Buffer sizes depend on the scene:
//! [`required_limits`] asks for the adapter's own (the largest scenes it can hold, particles in
//! as few chunks as it allows), [`required_limits_for_scene`] for what one scene needs.
//!
//! Surge needs no optional feature ([`required_features`] is empty): GPU timestamps
//! ([`crate::timestamps::TIMESTAMP_FEATURES`]) are used where a device has them, never required.
//! It uses no immediates (push constants), no dynamic offsets and one bind group per pipeline.

use std::sync::atomic::{AtomicU32, Ordering};

use surge_core::Scene;
use surge_core::gpu::WORKGROUP_SIZE;

use crate::GpuError;
use crate::buffers::Sizes;
use crate::kernel::Binding;
use crate::passes::{
    advect, bin, boundary, classify, divergence, emit, extrapolate, g2p, ghost, gravity, max_speed,
    p2g,
    pressure, project, reorder, solid, tension, viscosity, volume,
};

/// Threads of a workgroup along x: every kernel is `@workgroup_size(WG)` or `@workgroup_size(1)`.
const WG: u32 = WORKGROUP_SIZE;

/// Workgroups along x of the largest dispatch: [`crate::kernel::workgroups`] dispatches up to
/// 65535 workgroups in one row, beyond that rows of `ROW_GROUPS` (32768), so no dimension ever
/// exceeds 65535 (WebGPU's minimum).
const WORKGROUPS_PER_DIMENSION: u32 = 65535;

/// The largest uniform buffer Surge binds, bytes: the parameter block, the surface passes' block,
/// a multigrid level's block (12 words) and the small per-pass blocks, whichever is largest.
const UNIFORM_BYTES: u64 = {
    let sizes = [
        std::mem::size_of::<surge_core::gpu::GpuParams>(),
        std::mem::size_of::<surge_core::gpu_surface::GpuSurfaceParams>(),
        std::mem::size_of::<surge_core::gpu_obstacle::GpuSolidInfo>(),
        std::mem::size_of::<surge_core::gpu::VolumeParams>(),
        std::mem::size_of::<crate::buffers::ChunkUniform>(),
        std::mem::size_of::<pressure::SolverUniform>(),
        std::mem::size_of::<viscosity::ViscosityUniform>(),
        12 * 4,
    ];
    let mut max = 0;
    let mut i = 0;
    while i < sizes.len() {
        if sizes[i] > max {
            max = sizes[i];
        }
        i += 1;
    }
    max as u64
};

/// The groups of passes a simulation builds or leaves out depending on its scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum PassSet {
    /// The step every simulation runs ([`crate::Pipelines::new`] compiles it).
    Step,
    /// Implicit viscosity (`physics.viscosity > 0`).
    Viscosity,
    /// The volume correction (`physics.volume_correction > 0`).
    VolumeCorrection,
    /// Emitters and sinks.
    Emitters,
    /// Obstacles (the solid pass and the face-weighted grid passes).
    Obstacles,
    /// The surface reconstruction ([`crate::surface::GpuSurface`]).
    Surface,
    /// The ghost-fluid free surface (`solver.free_surface = "ghost_fluid"`).
    GhostFluid,
    /// Surface tension (`physics.surface_tension > 0`).
    SurfaceTension,
}

impl PassSet {
    /// Whether a simulation of `scene` builds these passes (the surface is not part of one).
    pub fn used_by(self, scene: &Scene) -> bool {
        match self {
            Self::Step => true,
            Self::Viscosity => scene.physics.viscosity > 0.0,
            Self::VolumeCorrection => scene.physics.volume_correction > 0.0,
            Self::Emitters => !scene.emitter.is_empty() || !scene.sink.is_empty(),
            Self::Obstacles => !scene.obstacles.is_empty(),
            Self::Surface => false,
            Self::GhostFluid => scene.solver.free_surface == surge_core::FreeSurface::GhostFluid,
            Self::SurfaceTension => scene.physics.surface_tension > 0.0,
        }
    }
}

/// One WGSL file's bind group layout (every entry point of a file shares it) and workgroup memory.
#[derive(Clone, Copy, Debug)]
pub struct ShaderNeeds {
    /// The file in `shaders/`, without `.wgsl`.
    pub shader: &'static str,
    /// The passes it belongs to.
    pub set: PassSet,
    /// Bind group 0, in `@binding` order, as the pass lays it out.
    pub bindings: &'static [Binding],
    /// Bytes of `var<workgroup>` its most demanding entry point uses.
    pub workgroup_bytes: u32,
}

impl ShaderNeeds {
    /// Storage buffers of the layout (read-only and read-write alike count against
    /// `max_storage_buffers_per_shader_stage`).
    pub const fn storage_buffers(&self) -> u32 {
        count(self.bindings, true)
    }

    /// Uniform buffers of the layout.
    pub const fn uniform_buffers(&self) -> u32 {
        count(self.bindings, false)
    }
}

const fn count(bindings: &[Binding], storage: bool) -> u32 {
    let mut n = 0;
    let mut i = 0;
    while i < bindings.len() {
        let is_uniform = matches!(bindings[i], Binding::Uniform);
        if is_uniform != storage {
            n += 1;
        }
        i += 1;
    }
    n
}

const fn shader(
    shader: &'static str,
    set: PassSet,
    bindings: &'static [Binding],
    workgroup_bytes: u32,
) -> ShaderNeeds {
    ShaderNeeds {
        shader,
        set,
        bindings,
        workgroup_bytes,
    }
}

/// Every compute shader Surge's simulation and surface reconstruction build pipelines from (the
/// bandwidth probe of `surge bench` is a tool, not listed: two bindings). Workgroup memory per file,
/// its largest entry point: a scan of WG words is `WG·4` bytes, the Krylov reductions' tree of WG
/// pairs `WG·8`, a flag word 4.
pub const SHADERS: &[ShaderNeeds] = {
    use PassSet::{
        Emitters, GhostFluid, Obstacles, Step, Surface, SurfaceTension, Viscosity,
        VolumeCorrection,
    };
    &[
        shader("advect", Step, &advect::BINDINGS, 0),
        shader("bin_count", Step, &bin::COUNT, 0),
        // `block`.
        shader("bin_scan", Step, &bin::SCAN, WG * 4),
        shader("bin_scatter", Step, &bin::SCATTER, 0),
        shader("bin_sort", Step, &bin::SORT, 0),
        shader("reorder", Step, &reorder::GATHER, 0),
        shader("reorder_affine", Step, &reorder::AFFINE, 0),
        shader("reorder_restore", Step, &reorder::RESTORE, 0),
        shader("p2g", Step, &p2g::BINDINGS, 0),
        shader("classify", Step, &classify::BINDINGS, 0),
        shader("gravity", Step, &gravity::BINDINGS, 0),
        shader("boundary", Step, &boundary::BINDINGS, 0),
        // `wg_max`.
        shader("divergence", Step, &divergence::BINDINGS, WG * 4),
        // `tree` (pairs, shared/krylov.wgsl).
        shader("reduce", Step, &pressure::REDUCE, WG * 8),
        // `tree`, then the flag and three counters, of which one entry point uses at most two.
        shader("pressure_control", Step, &pressure::CONTROL, WG * 8 + 8),
        shader("pressure_jacobi", Step, &pressure::JACOBI, 0),
        shader("pressure_rbgs", Step, &pressure::RBGS, 0),
        // The changed flag.
        shader("pressure_gate", Step, &pressure::GATE, 4),
        // `tree` and the flag.
        shader("pressure_pcg", Step, &pressure::PCG, WG * 8 + 4),
        // The coarsest level's matrix rows (vec4) and unknowns, and the flag.
        shader("pressure_mg", Step, &pressure::MG, WG * 16 + WG * 4 + 4),
        shader("project", Step, &project::BINDINGS, 0),
        shader("extrapolate", Step, &extrapolate::BINDINGS, 0),
        shader("g2p", Step, &g2p::BINDINGS, 0),
        // `partial`.
        shader("max_speed", Step, &max_speed::BINDINGS, WG * 4),
        // `tree` (vec2<u32>) and the flag.
        shader("viscosity", Viscosity, &viscosity::BINDINGS, WG * 8 + 4),
        shader("viscosity_gate", Viscosity, &viscosity::GATE, 0),
        shader("volume", VolumeCorrection, &volume::BINDINGS, 0),
        shader("ghost_phi", GhostFluid, &ghost::PHI_BINDINGS, 0),
        shader("ghost_faces", GhostFluid, &ghost::FACE_BINDINGS, 0),
        shader(
            "tension_curvature",
            SurfaceTension,
            &tension::CURVATURE_BINDINGS,
            0,
        ),
        shader("tension_faces", SurfaceTension, &tension::FACE_BINDINGS, 0),
        // `block`.
        shader("emit", Emitters, &emit::BINDINGS, WG * 4),
        shader("solid", Obstacles, &solid::BINDINGS, 0),
        // `wg_max`.
        shader("solid_grid", Obstacles, &solid::GRID_BINDINGS, WG * 4),
        shader("surface_bin", Surface, &crate::surface::BIN, 0),
        // The surface's scan is `bin_scan.wgsl` on the same layout.
        shader("bin_scan", Surface, &bin::SCAN, WG * 4),
        shader("surface_phi", Surface, &crate::surface::PHI, 0),
        shader("surface_smooth", Surface, &crate::surface::SMOOTH, 0),
        shader("surface_mesh", Surface, &crate::surface::MESH, 0),
    ]
};

/// The most demanding figure of a set of shaders and the shader it comes from (for messages).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Widest<T> {
    value: T,
    shader: &'static str,
}

/// What a set of passes needs of a device, beyond what every set needs alike.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Needs {
    storage: Widest<u32>,
    uniform: Widest<u32>,
    bindings: Widest<u32>,
    workgroup_bytes: Widest<u32>,
}

impl Needs {
    /// The needs of the shaders of the sets `wanted` says yes to.
    fn of(wanted: impl Fn(PassSet) -> bool) -> Self {
        let none = Widest {
            value: 0,
            shader: "",
        };
        let mut n = Self {
            storage: none,
            uniform: none,
            bindings: none,
            workgroup_bytes: none,
        };
        let raise = |w: &mut Widest<u32>, value: u32, shader: &'static str| {
            if value > w.value {
                *w = Widest { value, shader };
            }
        };
        for s in SHADERS.iter().filter(|s| wanted(s.set)) {
            raise(&mut n.storage, s.storage_buffers(), s.shader);
            raise(&mut n.uniform, s.uniform_buffers(), s.shader);
            raise(&mut n.bindings, s.bindings.len() as u32, s.shader);
            raise(&mut n.workgroup_bytes, s.workgroup_bytes, s.shader);
        }
        n
    }

    /// The needs of one set of passes.
    pub(crate) fn set(set: PassSet) -> Self {
        Self::of(|s| s == set)
    }

    /// The needs of a simulation of `scene` (every set it builds).
    pub(crate) fn scene(scene: &Scene) -> Self {
        Self::of(|s| s.used_by(scene))
    }

    /// The needs of every pass, the surface reconstruction's included.
    pub(crate) fn all() -> Self {
        Self::of(|_| true)
    }

    /// Every limit these needs set, as (wgpu's name, the need, what needs it).
    fn figures(&self) -> [(&'static str, u64, String); 11] {
        let file = |w: &Widest<u32>| format!("`{}.wgsl`", w.shader);
        [
            (
                "max_storage_buffers_per_shader_stage",
                u64::from(self.storage.value),
                format!(
                    "{} storage buffers in one compute shader ({})",
                    self.storage.value,
                    file(&self.storage)
                ),
            ),
            (
                "max_uniform_buffers_per_shader_stage",
                u64::from(self.uniform.value),
                format!(
                    "{} uniform buffers in one compute shader ({})",
                    self.uniform.value,
                    file(&self.uniform)
                ),
            ),
            (
                "max_bindings_per_bind_group",
                u64::from(self.bindings.value),
                format!(
                    "{} bindings in one bind group ({})",
                    self.bindings.value,
                    file(&self.bindings)
                ),
            ),
            ("max_bind_groups", 1, "1 bind group per pipeline".into()),
            (
                "max_compute_workgroup_storage_size",
                u64::from(self.workgroup_bytes.value),
                format!(
                    "{} bytes of workgroup memory ({})",
                    self.workgroup_bytes.value,
                    file(&self.workgroup_bytes)
                ),
            ),
            (
                "max_compute_invocations_per_workgroup",
                u64::from(WG),
                format!("workgroups of {WG} threads"),
            ),
            (
                "max_compute_workgroup_size_x",
                u64::from(WG),
                format!("workgroups {WG} threads wide"),
            ),
            (
                "max_compute_workgroup_size_y",
                1,
                "workgroups 1 thread high".into(),
            ),
            (
                "max_compute_workgroup_size_z",
                1,
                "workgroups 1 thread deep".into(),
            ),
            (
                "max_compute_workgroups_per_dimension",
                u64::from(WORKGROUPS_PER_DIMENSION),
                format!("{WORKGROUPS_PER_DIMENSION} workgroups along x in one dispatch"),
            ),
            (
                "max_uniform_buffer_binding_size",
                UNIFORM_BYTES,
                format!("a uniform block of {UNIFORM_BYTES} bytes"),
            ),
        ]
    }

    /// `base` with every limit these needs set raised to the need (none is lowered).
    fn raise(&self, base: wgpu::Limits) -> wgpu::Limits {
        let up32 = |have: u32, need: u64| have.max(need as u32);
        let mut l = base;
        for (name, need, _) in self.figures() {
            match name {
                "max_storage_buffers_per_shader_stage" => {
                    l.max_storage_buffers_per_shader_stage =
                        up32(l.max_storage_buffers_per_shader_stage, need);
                }
                "max_uniform_buffers_per_shader_stage" => {
                    l.max_uniform_buffers_per_shader_stage =
                        up32(l.max_uniform_buffers_per_shader_stage, need);
                }
                "max_bindings_per_bind_group" => {
                    l.max_bindings_per_bind_group = up32(l.max_bindings_per_bind_group, need);
                }
                "max_bind_groups" => l.max_bind_groups = up32(l.max_bind_groups, need),
                "max_compute_workgroup_storage_size" => {
                    l.max_compute_workgroup_storage_size =
                        up32(l.max_compute_workgroup_storage_size, need);
                }
                "max_compute_invocations_per_workgroup" => {
                    l.max_compute_invocations_per_workgroup =
                        up32(l.max_compute_invocations_per_workgroup, need);
                }
                "max_compute_workgroup_size_x" => {
                    l.max_compute_workgroup_size_x = up32(l.max_compute_workgroup_size_x, need);
                }
                "max_compute_workgroup_size_y" => {
                    l.max_compute_workgroup_size_y = up32(l.max_compute_workgroup_size_y, need);
                }
                "max_compute_workgroup_size_z" => {
                    l.max_compute_workgroup_size_z = up32(l.max_compute_workgroup_size_z, need);
                }
                "max_compute_workgroups_per_dimension" => {
                    l.max_compute_workgroups_per_dimension =
                        up32(l.max_compute_workgroups_per_dimension, need);
                }
                "max_uniform_buffer_binding_size" => {
                    l.max_uniform_buffer_binding_size = l.max_uniform_buffer_binding_size.max(need);
                }
                _ => unreachable!("every figure has a field"),
            }
        }
        l
    }

    /// `Err(GpuError::Limit)` naming the first limit of `limits` below these needs, or a missing
    /// feature of [`required_features`].
    pub(crate) fn check(
        &self,
        limits: &wgpu::Limits,
        features: wgpu::Features,
    ) -> Result<(), GpuError> {
        let missing = required_features() - features;
        if !missing.is_empty() {
            return Err(GpuError::Limit {
                what: "device features",
                need: format!("the features {missing:?}"),
                limit: format!("{features:?}"),
            });
        }
        let allowed = |name: &str| -> u64 {
            match name {
                "max_storage_buffers_per_shader_stage" => {
                    limits.max_storage_buffers_per_shader_stage.into()
                }
                "max_uniform_buffers_per_shader_stage" => {
                    limits.max_uniform_buffers_per_shader_stage.into()
                }
                "max_bindings_per_bind_group" => limits.max_bindings_per_bind_group.into(),
                "max_bind_groups" => limits.max_bind_groups.into(),
                "max_compute_workgroup_storage_size" => {
                    limits.max_compute_workgroup_storage_size.into()
                }
                "max_compute_invocations_per_workgroup" => {
                    limits.max_compute_invocations_per_workgroup.into()
                }
                "max_compute_workgroup_size_x" => limits.max_compute_workgroup_size_x.into(),
                "max_compute_workgroup_size_y" => limits.max_compute_workgroup_size_y.into(),
                "max_compute_workgroup_size_z" => limits.max_compute_workgroup_size_z.into(),
                "max_compute_workgroups_per_dimension" => {
                    limits.max_compute_workgroups_per_dimension.into()
                }
                "max_uniform_buffer_binding_size" => limits.max_uniform_buffer_binding_size,
                _ => unreachable!("every figure has a field"),
            }
        };
        for (name, need, what) in self.figures() {
            let have = allowed(name);
            if have < need {
                return Err(GpuError::Limit {
                    what: name,
                    need: what,
                    limit: have.to_string(),
                });
            }
        }
        Ok(())
    }
}

/// The instance flags to create an app's `wgpu::Instance` with for Surge: `flags` without
/// [`wgpu::InstanceFlags::VALIDATION_INDIRECT_CALL`], unless the environment sets
/// `WGPU_VALIDATION_INDIRECT_CALL` (then `flags` as they are, for wgpu's
/// `InstanceDescriptor::…_from_env` to read it).
///
/// With that flag (in wgpu's defaults, release builds too) wgpu puts a compute dispatch of its own
/// before every indirect dispatch, to clamp its arguments to the device's limits. The pressure
/// solve's kernels are dispatched indirectly, a few thousand a substep, and their arguments are
/// written only by the solve's gate, as zeros or counts the host computed within the limits
/// (`passes::pressure`, "No idle dispatches"), so the check buys nothing. Measured on lavapipe
/// (`surge bench --backend gpu --cases default --substeps 4`, three alternating rounds on the
/// 2-core development VM, BENCHMARKS.md): with the check 8.5 s a substep and a peak of 3.9 GB
/// resident, without it 1.0 s and 0.6 GB. A device whose instance keeps the flag runs Surge
/// correctly, only slower and with that memory. [`crate::GpuContext`] uses this.
pub fn instance_flags(flags: wgpu::InstanceFlags) -> wgpu::InstanceFlags {
    if std::env::var_os("WGPU_VALIDATION_INDIRECT_CALL").is_some() {
        flags
    } else {
        flags.difference(wgpu::InstanceFlags::VALIDATION_INDIRECT_CALL)
    }
}

/// The features Surge needs: none. (GPU timestamps, [`crate::timestamps::TIMESTAMP_FEATURES`], are
/// used where a device has them, by `surge bench` and [`crate::GpuSimulation::profile_frame`].)
pub fn required_features() -> wgpu::Features {
    wgpu::Features::empty()
}

/// The limits to create a device with for every scene `adapter` can hold: wgpu's downlevel
/// baseline ([`wgpu::Limits::downlevel_defaults`], which every adapter wgpu runs on meets) raised
/// where any of Surge's passes needs more (a simulation of any scene, and the surface
/// reconstruction), with the adapter's own `max_buffer_size` and `max_storage_buffer_binding_size`:
/// how much a scene needs of those two depends on its size, and the adapter's keep the particles
/// in as few chunks as it allows.
///
/// Surge's own needs, which [`crate::GpuSimulation::new`] and [`crate::Pipelines::new`] check
/// (refusing a device short of them with [`GpuError::Limit`], never a wgpu validation error):
/// storage and uniform buffers per compute shader and bindings per bind group of its widest
/// layout (13 storage buffers, 14 bindings, the obstacles' `solid_grid.wgsl`; the emitters'
/// `emit.wgsl` 12 and 13; the step alone 9 and 11), one bind group,
/// workgroups of 256×1×1 threads and 5 KiB of workgroup memory (the multigrid's coarsest level),
/// up to 65535 workgroups along x, a uniform block of at most 96 bytes. No immediates (push
/// constants), no dynamic offsets, no optional feature ([`required_features`]).
///
/// An app with needs of its own merges them: `required_limits(&adapter).or_better_values_from(&mine)`.
/// Where the adapter is short of a figure, `request_device` refuses these limits; clamp them with
/// `.or_worse_values_from(&adapter.limits())` to get a device anyway, on which Surge then refuses
/// only the scenes that need more (as [`crate::GpuContext`] does).
pub fn required_limits(adapter: &wgpu::Adapter) -> wgpu::Limits {
    let a = adapter.limits();
    wgpu::Limits {
        max_buffer_size: a.max_buffer_size,
        max_storage_buffer_binding_size: a.max_storage_buffer_binding_size,
        ..Needs::all().raise(wgpu::Limits::downlevel_defaults())
    }
}

/// The limits one scene needs: as [`required_limits`], but only for the passes a simulation of
/// `scene` builds (no viscosity, volume correction, emitters or obstacles unless it has them; not
/// the surface reconstruction, whose pipelines need no more than the step's but whose buffers
/// depend on its `SurfaceParams`), and with `max_storage_buffer_binding_size` and
/// `max_buffer_size` just large enough for the scene's largest buffers with the particles in one
/// chunk (the fastest layout: one chunk is reordered, several are not). Sizes are those of
/// [`crate::GpuSimulation::new`]'s particles, an upper bound: [`Scene::estimated_particles`], or
/// with emitters [`Scene::max_particles`]; `from_particles` with more particles needs more.
///
/// Where `adapter` cannot hold one chunk, the adapter's own buffer limits are returned (the
/// particles then split into chunks). `Err(GpuError::Limit)` when the adapter falls short of a
/// figure, or of a buffer that cannot be split.
pub fn required_limits_for_scene(
    adapter: &wgpu::Adapter,
    scene: &Scene,
) -> Result<wgpu::Limits, GpuError> {
    let a = adapter.limits();
    let needs = Needs::scene(scene);
    needs.check(&a, adapter.features())?;
    let (binding, buffer) = scene_buffer_bytes(scene);
    let limits = wgpu::Limits {
        max_storage_buffer_binding_size: binding.min(a.max_storage_buffer_binding_size),
        max_buffer_size: buffer.min(a.max_buffer_size),
        ..needs.raise(wgpu::Limits::downlevel_defaults())
    };
    scene_sizes(scene).check(&limits)?;
    Ok(limits)
}

/// The particle, field and scratch sizes of `scene` in one chunk, at the particle count
/// [`required_limits_for_scene`] documents.
fn scene_sizes(scene: &Scene) -> Sizes {
    let particles = if PassSet::Emitters.used_by(scene) {
        scene.max_particles()
    } else {
        scene.estimated_particles()
    };
    let apic = scene.solver.transfer == surge_core::Transfer::Apic;
    Sizes::new(&scene.grid(), particles).with_affine(apic)
}

/// The largest storage binding and the largest buffer of a simulation of `scene` with its
/// particles in one chunk, bytes: the buffer sets ([`Sizes::largest_buffer`]), and those of the
/// optional passes that can outgrow them (the obstacles' node fields and mesh samples, bounded by
/// one value per node and mesh; the emitters' batch and substep rows; the moving obstacles'
/// per-substep records and the frame block, copied but never bound).
fn scene_buffer_bytes(scene: &Scene) -> (u64, u64) {
    let sizes = scene_sizes(scene);
    let [nx, ny, nz] = sizes.dims.map(u64::from);
    let nodes = (nx + 1) * (ny + 1) * (nz + 1);
    let substeps = u64::from(crate::MAX_SUBSTEPS_PER_FRAME);
    let mut binding = sizes.largest_buffer();
    // The frame block: a row per substep, the status and emitter words.
    let mut buffer = crate::sim::frame_block_bytes(scene.physics.viscosity > 0.0);
    if PassSet::Obstacles.used_by(scene) {
        let meshes = scene
            .obstacles
            .iter()
            .filter(|o| matches!(o.shape, surge_core::ObstacleShape::Mesh(_)))
            .count() as u64;
        let count = scene.obstacles.len() as u64;
        let record = std::mem::size_of::<surge_core::gpu_obstacle::GpuObstacle>() as u64;
        let info = std::mem::size_of::<surge_core::gpu_obstacle::GpuSolidInfo>() as u64;
        binding = binding
            .max(nodes * 4)
            .max(meshes * nodes * 4)
            .max(count * record);
        if scene.obstacles.iter().any(surge_core::Obstacle::moves) {
            buffer = buffer.max((count * record + info) * substeps);
        }
    }
    if PassSet::Emitters.used_by(scene) {
        let row = std::mem::size_of::<emit::StepRow>() as u64;
        binding = binding
            .max(emit::batch_room(scene) * 32)
            .max(substeps * row);
    }
    (binding, buffer.max(binding))
}

/// Refuses, with [`GpuError::Limit`] naming the limit, a device short of what a simulation of
/// `scene` needs of its pipelines (buffer sizes are checked by [`Sizes::check`]).
pub(crate) fn check_scene(device: &wgpu::Device, scene: &Scene) -> Result<(), GpuError> {
    Needs::scene(scene).check(&device.limits(), device.features())
}

/// Refuses `limits` and `features` short of what every Surge pass needs ([`required_limits`]).
pub(crate) fn check_all(limits: &wgpu::Limits, features: wgpu::Features) -> Result<(), GpuError> {
    Needs::all().check(limits, features)
}

/// Refuses a device short of what the passes of `set` need.
pub(crate) fn check_set(device: &wgpu::Device, set: PassSet) -> Result<(), GpuError> {
    Needs::set(set).check(&device.limits(), device.features())
}

/// Buffers of a bind group layout, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LayoutCounts {
    /// Storage buffers.
    pub storage_buffers: u32,
    /// Uniform buffers.
    pub uniform_buffers: u32,
    /// Bindings in all.
    pub bindings: u32,
}

static WIDEST_STORAGE: AtomicU32 = AtomicU32::new(0);
static WIDEST_UNIFORM: AtomicU32 = AtomicU32::new(0);
static WIDEST_BINDINGS: AtomicU32 = AtomicU32::new(0);

/// Notes a bind group layout being created (by [`crate::kernel::ComputeKernel::new`]).
pub(crate) fn note_layout(bindings: &[Binding]) {
    WIDEST_STORAGE.fetch_max(count(bindings, true), Ordering::Relaxed);
    WIDEST_UNIFORM.fetch_max(count(bindings, false), Ordering::Relaxed);
    WIDEST_BINDINGS.fetch_max(bindings.len() as u32, Ordering::Relaxed);
}

/// The largest counts of any bind group layout this crate has created in this process so far,
/// figure by figure: tests check them against [`SHADERS`], which the limits come from.
pub fn widest_layout_created() -> LayoutCounts {
    LayoutCounts {
        storage_buffers: WIDEST_STORAGE.load(Ordering::Relaxed),
        uniform_buffers: WIDEST_UNIFORM.load(Ordering::Relaxed),
        bindings: WIDEST_BINDINGS.load(Ordering::Relaxed),
    }
}

/// The widest layout of the sets `wanted` says yes to, from [`SHADERS`].
pub fn widest_layout(wanted: impl Fn(PassSet) -> bool) -> LayoutCounts {
    let n = Needs::of(wanted);
    LayoutCounts {
        storage_buffers: n.storage.value,
        uniform_buffers: n.uniform.value,
        bindings: n.bindings.value,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The figures the docs of [`required_limits`] quote.
    #[test]
    fn the_documented_figures_hold() {
        let all = Needs::all();
        assert_eq!((all.storage.value, all.storage.shader), (13, "solid_grid"));
        assert_eq!((all.bindings.value, all.bindings.shader), (14, "solid_grid"));
        let emit = Needs::set(PassSet::Emitters);
        assert_eq!((emit.storage.value, emit.bindings.value), (12, 13), "{emit:?}");
        let step = Needs::set(PassSet::Step);
        assert_eq!(step.storage.value, 9, "{step:?}");
        assert_eq!(step.bindings.value, 11, "{step:?}");
        assert_eq!(
            (all.workgroup_bytes.value, all.workgroup_bytes.shader),
            (5124, "pressure_mg")
        );
        // The surface passes' block.
        const { assert!(UNIFORM_BYTES == 96) };
    }

    /// [`required_limits_for_scene`] leaves the surface out on the word that its pipelines need no
    /// more than the step's.
    #[test]
    fn the_surface_needs_no_more_than_the_step() {
        let (surface, step) = (Needs::set(PassSet::Surface), Needs::set(PassSet::Step));
        for ((name, s, _), (_, t, _)) in surface.figures().into_iter().zip(step.figures()) {
            assert!(s <= t, "{name}: the surface needs {s}, the step {t}");
        }
    }

    /// Raising wgpu's baseline gives a device that passes the check, and one figure lowered below
    /// the need fails it, naming that figure.
    #[test]
    fn raised_limits_pass_and_a_lowered_one_is_named() {
        let needs = Needs::all();
        let limits = needs.raise(wgpu::Limits::downlevel_defaults());
        needs
            .check(&limits, wgpu::Features::empty())
            .expect("raised");
        let low = wgpu::Limits {
            max_storage_buffers_per_shader_stage: 4,
            ..limits
        };
        let e = needs
            .check(&low, wgpu::Features::empty())
            .expect_err("lowered")
            .to_string();
        assert!(
            e.contains("max_storage_buffers_per_shader_stage") && e.contains("allows 4"),
            "{e}"
        );
    }
}
