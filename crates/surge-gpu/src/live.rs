//! Real-time drawing of a running [`GpuSimulation`] into an app's own render target, on the
//! simulation's device and with nothing read back: the viewer (`examples/viewer.rs`) uses it, and
//! an embedding app can too.
//!
//! Each frame, in the app's encoder:
//! 1. [`LiveRenderer::record_surface`] (surface modes only): the particle level set of the
//!    surface reconstruction ([`GpuSurface`], the same φ `--mesh --backend gpu` meshes) from the
//!    simulation's own position buffer, left on the device;
//! 2. [`LiveRenderer::draw`], one render pass: the tank's checkered floor and the obstacles at
//!    their current pose (opaque, lit), then the particles as sphere impostors coloured by speed
//!    straight from the simulation's buffers ([`LiveMode::Particles`], [`LiveMode::Both`]), then
//!    the liquid surface ray-marched through φ in a water material ([`LiveMode::Surface`],
//!    [`LiveMode::Both`]: Schlick's Fresnel reflection of a sky gradient, a blue-green body whose
//!    opacity and absorption grow with the path the ray runs inside the liquid, the sun's
//!    specular highlight; blended over what lies behind it, so what is under a thin layer shows
//!    through), then the tank's edges as faint lines.
//!
//! Shaders: `shaders/render.wgsl` (shared with the headless preview renderer, [`crate::render`]:
//! the same materials). The ray march (`surface_fs`) steps by the local φ, at least a quarter
//! node, and refines the crossing by bisection; its depth output lets solids in front hide the
//! water. What the water refracts is not bent: the pixels behind it show through undistorted.
//!
//! Synchronisation: everything is recorded into the caller's encoder, so it reads the particles
//! as the queue has them when that encoder's submission runs: after every simulation frame
//! submitted before it (`GpuSimulation::submit_frame` or `frame`).

use glam::{Mat4, Vec3};
use surge_core::surface::SurfaceParams;

use crate::render::{
    DEPTH, Kind, LAMBERT, LINE_VERTEX, MESH_VERTEX, MeshBatch, Solid, ViewUniform, build_pipeline,
    checker_square, edges, floor, light_from, view_layout,
};
use crate::surface::GpuSurface;
use crate::{GpuError, GpuSimulation};

/// The depth format [`LiveRenderer::draw`] needs for its depth attachment.
pub const DEPTH_FORMAT: wgpu::TextureFormat = DEPTH;

/// What [`LiveRenderer::draw`] shows of the liquid.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LiveMode {
    /// The particles, coloured by speed (blue at rest to white at the ramp's top).
    Particles,
    /// The liquid's surface in the water material.
    #[default]
    Surface,
    /// The particles seen through a fainter surface.
    Both,
}

impl LiveMode {
    /// The mode after this one (Surface → Particles → Both → Surface).
    pub fn next(self) -> Self {
        match self {
            Self::Surface => Self::Particles,
            Self::Particles => Self::Both,
            Self::Both => Self::Surface,
        }
    }

    /// The mode's name, lower case.
    pub fn name(self) -> &'static str {
        match self {
            Self::Particles => "particles",
            Self::Surface => "surface",
            Self::Both => "both",
        }
    }

    /// Whether the particles are drawn.
    pub fn particles(self) -> bool {
        self != Self::Surface
    }

    /// Whether the surface is drawn (and its level set needed).
    pub fn surface(self) -> bool {
        self != Self::Particles
    }
}

/// The camera of a frame: world to view, view to clip (wgpu's: depth 0 to 1), and the eye.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiveView {
    /// World to view space (right-handed, the camera looks down −z).
    pub view: Mat4,
    /// View to clip space, depth 0 (near) to 1 (far).
    pub proj: Mat4,
    /// The eye, world metres.
    pub eye: Vec3,
}

/// The particle buffers as instance attributes of `live_sphere_vs`: positions, then velocities.
const POSITION: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![0 => Float32x4];
const VELOCITY: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![1 => Float32x4];

/// The particles' radius in particle spacings (the seeding's, cell size / ∛(particles per
/// cell)): alone ([`LiveMode::Particles`]), and under the surface ([`LiveMode::Both`]).
const PARTICLE_RADIUS: f32 = 0.5;
const BOTH_RADIUS: f32 = 0.3;

/// The water's opacity scale over the particles ([`LiveMode::Both`]).
const BOTH_OPACITY: f32 = 0.55;

/// Draws a [`GpuSimulation`] live (see the module docs).
pub struct LiveRenderer {
    format: wgpu::TextureFormat,
    phi_layout: wgpu::BindGroupLayout,
    uniform: wgpu::Buffer,
    view_bind: wgpu::BindGroup,
    scenery: wgpu::RenderPipeline,
    spheres: wgpu::RenderPipeline,
    water: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    edges: wgpu::Buffer,
    /// The floor, then the obstacles (rewritten every frame at their pose), and their indices.
    scenery_vertices: wgpu::Buffer,
    scenery_indices: wgpu::Buffer,
    scenery_count: u32,
    /// The obstacles in their local frames ([`Solid::obstacle`]).
    solids: Vec<Solid>,
    /// The level set; `None` for a simulation whose particles are split into several chunks (the
    /// reconstruction binds them all at once): the surface modes then draw the particles.
    surface: Option<GpuSurface>,
    phi_bind: wgpu::BindGroup,
    domain: Vec3,
    /// The seeding's particle spacing, metres.
    spacing: f32,
}

impl LiveRenderer {
    /// Prepares to draw `sim` into colour targets of `format` (with a [`DEPTH_FORMAT`] depth
    /// attachment), on the device `sim` runs on. A simulation whose particles are split into
    /// several chunks gets no surface ([`Self::has_surface`]): its surface modes draw the
    /// particles. Fails as [`GpuSurface::for_simulation`] does otherwise (a level set grid beyond
    /// the device's buffer limits).
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        sim: &GpuSimulation,
        format: wgpu::TextureFormat,
    ) -> Result<Self, GpuError> {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("surge.live"),
            source: wgpu::ShaderSource::Wgsl(crate::shader_source!("render.wgsl").into()),
        });
        let view_layout = view_layout(device, "surge.live_view");
        let phi_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("surge.live_phi"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: true },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("surge.live"),
            bind_group_layouts: &[Some(&view_layout), Some(&phi_layout)],
            immediate_size: 0,
        });
        let pipeline = |k: Kind<'_>| build_pipeline(device, &module, &layout, &k, format);
        let scenery = pipeline(Kind {
            vs: "mesh_vs",
            fs: "mesh_fs",
            topology: wgpu::PrimitiveTopology::TriangleList,
            buffers: &[Some(MESH_VERTEX)],
            blend: false,
            depth_write: true,
            cull: None,
        });
        let instance = |attributes| wgpu::VertexBufferLayout {
            array_stride: 16,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes,
        };
        let spheres = pipeline(Kind {
            vs: "live_sphere_vs",
            fs: "sphere_fs",
            topology: wgpu::PrimitiveTopology::TriangleStrip,
            buffers: &[Some(instance(&POSITION)), Some(instance(&VELOCITY))],
            blend: false,
            depth_write: true,
            cull: None,
        });
        let water = pipeline(Kind {
            vs: "surface_vs",
            fs: "surface_fs",
            topology: wgpu::PrimitiveTopology::TriangleList,
            buffers: &[],
            blend: true,
            depth_write: true,
            cull: None,
        });
        let lines = pipeline(Kind {
            vs: "line_vs",
            fs: "line_fs",
            topology: wgpu::PrimitiveTopology::LineList,
            buffers: &[Some(LINE_VERTEX)],
            blend: true,
            depth_write: false,
            cull: None,
        });
        let uniform = crate::alloc::buffer(
            device,
            &wgpu::BufferDescriptor {
                label: Some("surge.live_view"),
                size: std::mem::size_of::<ViewUniform>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            },
        );
        let view_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("surge.live_view"),
            layout: &view_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let (surface, phi_bind, parts) = Self::prepare(device, queue, sim, &phi_layout)?;
        Ok(Self {
            format,
            phi_layout,
            uniform,
            view_bind,
            scenery,
            spheres,
            water,
            lines,
            edges: parts.edges,
            scenery_vertices: parts.vertices,
            scenery_indices: parts.indices,
            scenery_count: parts.count,
            solids: parts.solids,
            surface,
            phi_bind,
            domain: parts.domain,
            spacing: parts.spacing,
        })
    }

    /// Draws `sim` from now on: a new simulation (a restart, or one that replaced its buffers to
    /// add particles) needs its own level set bindings and obstacles.
    pub fn attach(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        sim: &GpuSimulation,
    ) -> Result<(), GpuError> {
        let (surface, phi_bind, parts) = Self::prepare(device, queue, sim, &self.phi_layout)?;
        self.surface = surface;
        self.phi_bind = phi_bind;
        self.edges = parts.edges;
        self.scenery_vertices = parts.vertices;
        self.scenery_indices = parts.indices;
        self.scenery_count = parts.count;
        self.solids = parts.solids;
        self.domain = parts.domain;
        self.spacing = parts.spacing;
        Ok(())
    }

    /// Whether the surface modes draw the surface (see [`Self::new`]).
    pub fn has_surface(&self) -> bool {
        self.surface.is_some()
    }

    /// The colour format this renderer draws into.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// The level set of `sim`'s particles (the surface modes need it before [`Self::draw`]),
    /// recorded into `encoder`: compute passes only, nothing read back.
    pub fn record_surface(
        &mut self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        sim: &GpuSimulation,
    ) -> Result<(), GpuError> {
        match &mut self.surface {
            Some(surface) => surface.record_level_set_of(queue, encoder, sim.particle_count()),
            None => Ok(()),
        }
    }

    /// One render pass into `target` (cleared to `background`) and `depth` (a [`DEPTH_FORMAT`]
    /// view of the same size, cleared): the tank, the obstacles at their pose at `sim`'s time,
    /// and the liquid as `mode` says, seen through `camera`. The surface modes draw the level set
    /// last recorded by [`Self::record_surface`].
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        &mut self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        depth: &wgpu::TextureView,
        background: wgpu::Color,
        camera: &LiveView,
        mode: LiveMode,
        sim: &GpuSimulation,
    ) {
        // Without a level set, the particles stand in for the surface.
        let mode = if self.surface.is_some() {
            mode
        } else {
            LiveMode::Particles
        };
        self.write_view(queue, camera, mode);
        self.write_obstacles(queue, sim);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("surge.live"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(background),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        pass.set_bind_group(0, &self.view_bind, &[]);
        pass.set_bind_group(1, &self.phi_bind, &[]);
        pass.set_pipeline(&self.scenery);
        pass.set_vertex_buffer(0, self.scenery_vertices.slice(..));
        pass.set_index_buffer(self.scenery_indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..self.scenery_count, 0, 0..1);
        if mode.particles() {
            pass.set_pipeline(&self.spheres);
            let live = sim.particle_count();
            for chunk in sim.particles() {
                // Slots past the live count (room for emitters) hold no particle.
                let n = chunk.count.min(live.saturating_sub(chunk.first));
                pass.set_vertex_buffer(0, chunk.positions.slice(..));
                pass.set_vertex_buffer(1, chunk.velocities.slice(..));
                pass.draw(0..4, 0..n);
            }
        }
        if mode.surface() {
            pass.set_pipeline(&self.water);
            pass.draw(0..3, 0..1);
        }
        pass.set_pipeline(&self.lines);
        pass.set_vertex_buffer(0, self.edges.slice(..));
        pass.draw(0..24, 0..1);
    }

    /// The view block of `camera`: the preview renderer's light, particle radius, speed ramp and
    /// checker, and the ray march's inverse matrix, level set grid and water settings.
    fn write_view(&self, queue: &wgpu::Queue, camera: &LiveView, mode: LiveMode) {
        let view_proj = camera.proj * camera.view;
        let light = light_from(camera.eye, 0.5 * self.domain);
        // The speed a fall from the top of the domain reaches tops the colour ramp.
        let top_speed = (2.0 * 9.81 * self.domain.y).sqrt().max(1e-3);
        let (phi_nodes, phi_origin) = self.surface.as_ref().map_or(([0; 4], [0.0; 4]), |s| {
            (s.params().nodes, s.params().origin_spacing)
        });
        // Spheres of half the seeding's spacing fill the liquid's volume as the seeding lays the
        // particles out; under the surface they are drawn smaller, so that the surface (1.35
        // spacings outside their centres, less the smoothing) lies in front of them.
        let radius = self.spacing
            * if mode == LiveMode::Both {
                BOTH_RADIUS
            } else {
                PARTICLE_RADIUS
            };
        let uniform = ViewUniform {
            view_proj: view_proj.to_cols_array_2d(),
            view: camera.view.to_cols_array_2d(),
            proj: camera.proj.to_cols_array_2d(),
            light: [light.x, light.y, light.z, radius],
            ramp: [top_speed, checker_square(self.domain), 0.0, 0.0],
            eye: [camera.eye.x, camera.eye.y, camera.eye.z, 1.0],
            inv_view_proj: view_proj.inverse().to_cols_array_2d(),
            phi_nodes,
            phi_origin,
            water: [
                if mode == LiveMode::Both {
                    BOTH_OPACITY
                } else {
                    1.0
                },
                // A layer of a tenth of the domain's largest side is well coloured.
                0.1 * self.domain.max_element(),
                0.0,
                0.0,
            ],
        };
        queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&uniform));
    }

    /// The obstacles at their pose at the simulation's time, after the floor's vertices.
    fn write_obstacles(&self, queue: &wgpu::Queue, sim: &GpuSimulation) {
        if self.solids.is_empty() {
            return;
        }
        let mut batch = MeshBatch::default();
        for (local, o) in self.solids.iter().zip(sim.obstacles()) {
            let s = local.placed(o, sim.time());
            batch.push(&s.positions, &s.normals, &s.triangles, s.colour, LAMBERT);
        }
        queue.write_buffer(
            &self.scenery_vertices,
            FLOOR_VERTEX_BYTES,
            bytemuck::cast_slice(&batch.vertices),
        );
    }

    /// The level set, its bind group and the scenery buffers for `sim`.
    fn prepare(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        sim: &GpuSimulation,
        phi_layout: &wgpu::BindGroupLayout,
    ) -> Result<(Option<GpuSurface>, wgpu::BindGroup, Parts), GpuError> {
        let scene = sim.scene();
        let cell_size = scene.domain.cell_size as f32;
        let params = SurfaceParams::for_grid(cell_size, scene.solver.particles_per_cell, 1);
        let surface = if sim.particles().len() == 1 {
            Some(GpuSurface::for_simulation(device, queue, sim, &params)?)
        } else {
            None
        };
        let stand_in;
        let phi = match &surface {
            Some(s) => s.phi_buffer(),
            None => {
                // Without a level set the bind group holds a stand-in the pipelines never read.
                stand_in = crate::alloc::buffer(
                    device,
                    &wgpu::BufferDescriptor {
                        label: Some("surge.live_phi_stand_in"),
                        size: 16,
                        usage: wgpu::BufferUsages::STORAGE,
                        mapped_at_creation: false,
                    },
                );
                &stand_in
            }
        };
        let phi_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("surge.live_phi"),
            layout: phi_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: phi.as_entire_binding(),
            }],
        });
        let [x, y, z] = scene.domain.size.map(|s| s as f32);
        let domain = Vec3::new(x, y, z);
        let solids: Vec<Solid> = sim.obstacles().iter().map(Solid::obstacle).collect();
        // The floor's vertices first (FLOOR_VERTEX_BYTES of them), then every obstacle's at its
        // pose at time 0 (rewritten each frame: the triangles stay, the positions move).
        let mut batch = MeshBatch::default();
        floor(&mut batch, domain);
        for (local, o) in solids.iter().zip(sim.obstacles()) {
            let s = local.placed(o, 0.0);
            batch.push(&s.positions, &s.normals, &s.triangles, s.colour, LAMBERT);
        }
        debug_assert_eq!(
            batch.vertices.len() * 4,
            FLOOR_VERTEX_BYTES as usize + {
                solids.iter().map(|s| s.positions.len() * 40).sum::<usize>()
            }
        );
        let init = |contents: &[u8], usage, label| {
            crate::alloc::buffer_init(
                device,
                &wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents,
                    usage,
                },
            )
        };
        let vertex = wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST;
        Ok((
            surface,
            phi_bind,
            Parts {
                vertices: init(
                    bytemuck::cast_slice(&batch.vertices),
                    vertex,
                    "surge.live_scenery",
                ),
                indices: init(
                    bytemuck::cast_slice(&batch.indices),
                    wgpu::BufferUsages::INDEX,
                    "surge.live_scenery_indices",
                ),
                count: batch.indices.len() as u32,
                edges: init(
                    bytemuck::cast_slice(&edges(domain)),
                    wgpu::BufferUsages::VERTEX,
                    "surge.live_edges",
                ),
                solids,
                domain,
                spacing: cell_size / (scene.solver.particles_per_cell.max(1) as f32).cbrt(),
            },
        ))
    }
}

/// Bytes of the floor's four vertices at the start of the scenery buffer.
const FLOOR_VERTEX_BYTES: u64 = 4 * 40;

/// What [`LiveRenderer::prepare`] makes besides the level set.
struct Parts {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
    edges: wgpu::Buffer,
    solids: Vec<Solid>,
    domain: Vec3,
    spacing: f32,
}
