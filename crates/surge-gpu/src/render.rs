//! Headless preview rendering: particles as sphere impostors coloured by speed, or a surface mesh
//! in a water material, with the tank around them (a checkered floor and the domain box's edges)
//! and opaque solids (the obstacles, triangulated by the caller), drawn with a fixed camera into
//! an offscreen RGBA8 texture and read back as tightly packed rows (top row first) for a PNG or
//! GIF writer. Shaders: `shaders/render.wgsl`.

use std::f32::consts::TAU;

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3};
use surge_core::{Axis, Obstacle, ObstacleShape};

use crate::GpuError;

/// What to draw.
pub enum RenderScene<'a> {
    /// Particles: positions (m), speeds (m/s), drawn as spheres of `radius` (m), coloured from blue
    /// (at rest) to white (at `max_speed` and above).
    Particles {
        /// Positions, metres.
        positions: &'a [Vec3],
        /// Speeds, m/s (one per position).
        speeds: &'a [f32],
        /// Sphere radius, metres.
        radius: f32,
        /// Speed at the top of the colour ramp, m/s.
        max_speed: f32,
    },
    /// A triangle mesh with per-vertex normals, closed and wound counter-clockwise seen from
    /// outside (back faces are culled), drawn in a translucent water material.
    Mesh {
        /// Positions, metres.
        positions: &'a [Vec3],
        /// Unit normals.
        normals: &'a [Vec3],
        /// Vertex indices.
        triangles: &'a [[u32; 3]],
    },
}

/// A pinhole camera looking from `eye` at `target`, y up, vertical field of view in degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position, metres.
    pub eye: Vec3,
    /// Point looked at, metres.
    pub target: Vec3,
    /// Vertical field of view, degrees.
    pub fov_y_degrees: f32,
}

impl Camera {
    /// A camera on a sphere around the box `[0, domain]`'s centre: azimuth about +y from +z and
    /// elevation above the xz plane in degrees, distance in metres (`None`: far enough that the
    /// box's bounding sphere fills the view).
    pub fn orbit(domain: Vec3, azimuth: f32, elevation: f32, distance: Option<f32>) -> Self {
        let fov = 35.0f32;
        let centre = 0.5 * domain;
        let d = distance.unwrap_or(1.1 * 0.5 * domain.length() / (0.5 * fov.to_radians()).sin());
        let (az, el) = (azimuth.to_radians(), elevation.to_radians());
        let dir = Vec3::new(az.sin() * el.cos(), el.sin(), az.cos() * el.cos());
        Self {
            eye: centre + d * dir,
            target: centre,
            fov_y_degrees: fov,
        }
    }

    /// The default view of a domain: 30° azimuth, 25° elevation, framing the whole box.
    pub fn framing(domain: Vec3) -> Self {
        Self::orbit(domain, 30.0, 25.0, None)
    }

    /// World to clip space for an image of `width`×`height` pixels (the renderer's own matrix).
    pub fn view_proj(&self, width: u32, height: u32) -> Mat4 {
        let aspect = width as f32 / height.max(1) as f32;
        let far = 4.0 * (self.eye - self.target).length().max(1e-3);
        let proj = perspective(self.fov_y_degrees.to_radians(), aspect, far * 1e-3, far);
        proj * look_at(self.eye, self.target)
    }

    /// The pixel (x right, y down from the top-left corner) that world point `p` lands on in a
    /// `width`×`height` image, or `None` when it is behind the camera.
    pub fn project(&self, p: Vec3, width: u32, height: u32) -> Option<(f32, f32)> {
        let c = self.view_proj(width, height) * p.extend(1.0);
        (c.w > 0.0).then(|| {
            let (x, y) = (c.x / c.w, c.y / c.w);
            (
                0.5 * (x + 1.0) * width as f32,
                0.5 * (1.0 - y) * height as f32,
            )
        })
    }
}

/// An opaque solid drawn around the liquid (an obstacle): a triangle mesh in world metres with
/// one colour, lit like the floor. Either winding is fine: the side facing the camera is shaded.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Solid {
    /// Positions, metres.
    pub positions: Vec<Vec3>,
    /// Unit normals, one per position.
    pub normals: Vec<Vec3>,
    /// Vertex indices.
    pub triangles: Vec<[u32; 3]>,
    /// Linear RGB, 0 to 1.
    pub colour: [f32; 3],
}

impl Solid {
    /// Obstacle `o` as an opaque solid in its local frame, the shapes as surge-core defines them (box
    /// centred on the origin, sphere, cylinder along its axis, a mesh's triangles times its scale),
    /// in [`OBSTACLE_COLOUR`]; [`Self::placed`] puts it where the simulation has it at a time.
    pub fn obstacle(o: &Obstacle) -> Self {
        let mut s = Solid {
            colour: OBSTACLE_COLOUR,
            ..Solid::default()
        };
        match &o.shape {
            ObstacleShape::Box { size } => {
                let half = Vec3::new(size[0] as f32, size[1] as f32, size[2] as f32) * 0.5;
                for axis in 0..3 {
                    for sign in [-1.0f32, 1.0] {
                        let mut n = Vec3::ZERO;
                        n[axis] = sign;
                        let (u, v) = (Vec3::AXES[(axis + 1) % 3], Vec3::AXES[(axis + 2) % 3]);
                        let c = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                            .map(|(a, b)| (n + a * u + b * v) * half);
                        quad(&mut s, c, n);
                    }
                }
            }
            ObstacleShape::Sphere { radius } => {
                let r = *radius as f32;
                let (rings, segments) = (16u32, 32u32);
                for i in 0..=rings {
                    let theta = std::f32::consts::PI * i as f32 / rings as f32;
                    for j in 0..=segments {
                        let phi = TAU * j as f32 / segments as f32;
                        let n = Vec3::new(
                            theta.sin() * phi.cos(),
                            theta.cos(),
                            theta.sin() * phi.sin(),
                        );
                        s.positions.push(r * n);
                        s.normals.push(n);
                    }
                }
                let row = segments + 1;
                for i in 0..rings {
                    for j in 0..segments {
                        let (a, b) = (i * row + j, (i + 1) * row + j);
                        s.triangles.push([a, b, a + 1]);
                        s.triangles.push([a + 1, b, b + 1]);
                    }
                }
            }
            ObstacleShape::Cylinder {
                radius,
                height,
                axis,
            } => {
                let (r, h) = (*radius as f32, 0.5 * *height as f32);
                // Built along y, then the coordinates are cycled so y becomes the axis.
                let to_axis = |p: Vec3| match axis {
                    Axis::X => Vec3::new(p.y, p.z, p.x),
                    Axis::Y => p,
                    Axis::Z => Vec3::new(p.z, p.x, p.y),
                };
                let segments = 32u32;
                for j in 0..=segments {
                    let phi = TAU * j as f32 / segments as f32;
                    let n = Vec3::new(phi.cos(), 0.0, phi.sin());
                    for y in [-h, h] {
                        s.positions.push(to_axis(r * n + Vec3::new(0.0, y, 0.0)));
                        s.normals.push(to_axis(n));
                    }
                }
                for j in 0..segments {
                    let a = 2 * j;
                    s.triangles.push([a, a + 1, a + 2]);
                    s.triangles.push([a + 2, a + 1, a + 3]);
                }
                for y in [-h, h] {
                    let n = to_axis(Vec3::new(0.0, y.signum(), 0.0));
                    let centre = s.positions.len() as u32;
                    s.positions.push(to_axis(Vec3::new(0.0, y, 0.0)));
                    s.normals.push(n);
                    for j in 0..=segments {
                        let phi = TAU * j as f32 / segments as f32;
                        s.positions
                            .push(to_axis(Vec3::new(r * phi.cos(), y, r * phi.sin())));
                        s.normals.push(n);
                    }
                    for j in 0..segments {
                        s.triangles.push([centre, centre + 1 + j, centre + 2 + j]);
                    }
                }
            }
            ObstacleShape::Mesh(m) => {
                let scale = m.scale;
                for t in m.triangles.iter() {
                    let p = t.map(|v| {
                        Vec3::new(
                            (v[0] * scale) as f32,
                            (v[1] * scale) as f32,
                            (v[2] * scale) as f32,
                        )
                    });
                    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
                    let base = s.positions.len() as u32;
                    s.positions.extend_from_slice(&p);
                    s.normals.extend_from_slice(&[n; 3]);
                    s.triangles.push([base, base + 1, base + 2]);
                }
            }
        }
        s
    }

    /// This solid, [`Self::obstacle`] of `o`, in world coordinates at time `t` (seconds): at the
    /// pose the simulation gives it ([`Obstacle::pose_at`]; the keyframes as `o` holds them, so an
    /// obstacle moved from code is drawn where it was moved to).
    pub fn placed(&self, o: &Obstacle, t: f64) -> Self {
        let pose = o.pose_at(t);
        Self {
            positions: self.positions.iter().map(|&p| pose.to_world(p)).collect(),
            normals: self.normals.iter().map(|&n| pose.rotation * n).collect(),
            triangles: self.triangles.clone(),
            colour: self.colour,
        }
    }
}

/// Appends the quad `c` (four corners in order) with normal `n` to `s`.
fn quad(s: &mut Solid, c: [Vec3; 4], n: Vec3) {
    let base = s.positions.len() as u32;
    s.positions.extend_from_slice(&c);
    s.normals.extend_from_slice(&[n; 4]);
    s.triangles.push([base, base + 1, base + 2]);
    s.triangles.push([base, base + 2, base + 3]);
}

/// What is drawn around the liquid.
#[derive(Clone, Copy, Debug, Default)]
pub struct Surroundings<'a> {
    /// The tank `[0, domain]`, metres: a checkered floor at y = 0 and the box's edges as faint
    /// lines. `None`: neither.
    pub domain: Option<Vec3>,
    /// Opaque solids (obstacles).
    pub solids: &'a [Solid],
}

/// The obstacles' colour (linear RGB): a warm orange, shaded by the light alone, so a pixel of an
/// obstacle is this colour times one factor from 0.25 to 1.
pub const OBSTACLE_COLOUR: [f32; 3] = [0.90, 0.50, 0.20];
/// The floor's lighter checker colour (the darker squares are 0.85 of it).
pub const FLOOR_COLOUR: [f32; 3] = [0.78, 0.78, 0.76];
/// The tank's edges: RGB and opacity.
pub const EDGE_COLOUR: [f32; 4] = [0.25, 0.27, 0.32, 0.45];

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct ViewUniform {
    pub(crate) view_proj: [[f32; 4]; 4],
    pub(crate) view: [[f32; 4]; 4],
    pub(crate) proj: [[f32; 4]; 4],
    pub(crate) light: [f32; 4],
    pub(crate) ramp: [f32; 4],
    pub(crate) eye: [f32; 4],
    /// The live renderer's ray march (zero in the preview's): clip to world, the level set's
    /// nodes, its origin and spacing, the water's opacity scale and absorption length.
    pub(crate) inv_view_proj: [[f32; 4]; 4],
    pub(crate) phi_nodes: [u32; 4],
    pub(crate) phi_origin: [f32; 4],
    pub(crate) water: [f32; 4],
}

const COLOR: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
pub(crate) const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Background colour (RGBA8): a light grey.
pub const BACKGROUND: [u8; 4] = [235, 235, 235, 255];

/// Materials of the mesh vertices, as in `shaders/render.wgsl` (water is drawn by its own
/// pipeline).
pub(crate) const LAMBERT: f32 = 0.0;
const WATER: f32 = 1.0;
const CHECKER: f32 = 2.0;

/// Mesh vertices (position, normal, colour, material; 10 floats each) and triangles.
#[derive(Default)]
pub(crate) struct MeshBatch {
    pub(crate) vertices: Vec<f32>,
    pub(crate) indices: Vec<u32>,
}

impl MeshBatch {
    pub(crate) fn push(
        &mut self,
        positions: &[Vec3],
        normals: &[Vec3],
        triangles: &[[u32; 3]],
        colour: [f32; 3],
        material: f32,
    ) {
        let base = (self.vertices.len() / 10) as u32;
        let n = positions.len().min(normals.len());
        for (p, q) in positions[..n].iter().zip(&normals[..n]) {
            self.vertices
                .extend_from_slice(&[p.x, p.y, p.z, q.x, q.y, q.z]);
            self.vertices.extend_from_slice(&colour);
            self.vertices.push(material);
        }
        for t in triangles {
            if t.iter().all(|&i| (i as usize) < n) {
                self.indices.extend(t.iter().map(|&i| base + i));
            }
        }
    }
}

/// The floor at y = 0 over the domain's xz extent (a hair below, so liquid resting on it wins the
/// depth test), facing up.
pub(crate) fn floor(batch: &mut MeshBatch, domain: Vec3) {
    let y = -1e-3 * domain.max_element();
    let p = [
        Vec3::new(0.0, y, 0.0),
        Vec3::new(domain.x, y, 0.0),
        Vec3::new(domain.x, y, domain.z),
        Vec3::new(0.0, y, domain.z),
    ];
    batch.push(
        &p,
        &[Vec3::Y; 4],
        &[[0, 2, 1], [0, 3, 2]],
        FLOOR_COLOUR,
        CHECKER,
    );
}

/// The 12 edges of the box `[0, domain]` as a line list (position, RGBA; 7 floats a vertex).
pub(crate) fn edges(domain: Vec3) -> Vec<f32> {
    let corner = |i: u32| {
        Vec3::new(
            if i & 1 != 0 { domain.x } else { 0.0 },
            if i & 2 != 0 { domain.y } else { 0.0 },
            if i & 4 != 0 { domain.z } else { 0.0 },
        )
    };
    let mut out = Vec::with_capacity(24 * 7);
    for a in 0..8u32 {
        for bit in [1, 2, 4] {
            if a & bit == 0 {
                for p in [corner(a), corner(a | bit)] {
                    out.extend_from_slice(&[p.x, p.y, p.z]);
                    out.extend_from_slice(&EDGE_COLOUR);
                }
            }
        }
    }
    out
}

/// The unit direction towards the sun both renderers light with: from the eye's side of
/// `target`, raised.
pub(crate) fn light_from(eye: Vec3, target: Vec3) -> Vec3 {
    ((eye - target).normalize_or_zero() + Vec3::new(0.3, 1.0, 0.2)).normalize_or_zero()
}

/// The floor's checker square, metres: eight along the floor's longer side.
pub(crate) fn checker_square(domain: Vec3) -> f32 {
    domain.x.max(domain.z).max(1e-6) / 8.0
}

/// The layout of `render.wgsl`'s group 0: the `View` uniform, read by both stages.
pub(crate) fn view_layout(device: &wgpu::Device, label: &str) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }],
    })
}

/// The vertices of the opaque and water meshes: position, normal, colour, material (see
/// [`MeshBatch`]).
pub(crate) const MESH_VERTEX: wgpu::VertexBufferLayout<'static> = wgpu::VertexBufferLayout {
    array_stride: 40,
    step_mode: wgpu::VertexStepMode::Vertex,
    attributes: &wgpu::vertex_attr_array![
        0 => Float32x3, 1 => Float32x3, 2 => Float32x3, 3 => Float32
    ],
};

/// The vertices of the tank's edges: position, RGBA (see [`edges`]).
pub(crate) const LINE_VERTEX: wgpu::VertexBufferLayout<'static> = wgpu::VertexBufferLayout {
    array_stride: 28,
    step_mode: wgpu::VertexStepMode::Vertex,
    attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4],
};

/// How one of the renderers' pipelines draws (entry points of `shaders/render.wgsl`).
pub(crate) struct Kind<'k> {
    pub(crate) vs: &'k str,
    pub(crate) fs: &'k str,
    pub(crate) topology: wgpu::PrimitiveTopology,
    pub(crate) buffers: &'k [Option<wgpu::VertexBufferLayout<'k>>],
    /// Translucent: alpha-blended over what is drawn (and depth-tested with less-or-equal).
    pub(crate) blend: bool,
    /// Whether it writes depth.
    pub(crate) depth_write: bool,
    /// Faces culled.
    pub(crate) cull: Option<wgpu::Face>,
}

/// A render pipeline of `module` drawing `k` into a `format` colour target and a `Depth32Float`
/// depth buffer.
pub(crate) fn build_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    k: &Kind<'_>,
    format: wgpu::TextureFormat,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("surge.render"),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some(k.vs),
            compilation_options: Default::default(),
            buffers: k.buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology: k.topology,
            cull_mode: k.cull,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH,
            depth_write_enabled: Some(k.depth_write),
            depth_compare: Some(if k.blend {
                wgpu::CompareFunction::LessEqual
            } else {
                wgpu::CompareFunction::Less
            }),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(k.fs),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: k.blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// Renders `scene` with its `surroundings` at `width`×`height` and returns RGBA8 pixels, rows top
/// to bottom, no padding.
pub fn render(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    scene: &RenderScene<'_>,
    surroundings: &Surroundings<'_>,
    camera: &Camera,
    width: u32,
    height: u32,
) -> Result<Vec<u8>, GpuError> {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("surge.render"),
        source: wgpu::ShaderSource::Wgsl(crate::shader_source!("render.wgsl").into()),
    });
    let aspect = width as f32 / height.max(1) as f32;
    let view = look_at(camera.eye, camera.target);
    let far = 4.0 * (camera.eye - camera.target).length().max(1e-3);
    let proj = perspective(camera.fov_y_degrees.to_radians(), aspect, far * 1e-3, far);
    let light = light_from(camera.eye, camera.target);
    let (radius, max_speed) = match scene {
        RenderScene::Particles {
            radius, max_speed, ..
        } => (*radius, *max_speed),
        RenderScene::Mesh { .. } => (0.0, 1.0),
    };
    let checker = surroundings.domain.map_or(1.0, checker_square);
    let uniform = ViewUniform {
        view_proj: (proj * view).to_cols_array_2d(),
        view: view.to_cols_array_2d(),
        proj: proj.to_cols_array_2d(),
        light: [light.x, light.y, light.z, radius],
        ramp: [max_speed, checker, 0.0, 0.0],
        eye: [camera.eye.x, camera.eye.y, camera.eye.z, 1.0],
        inv_view_proj: Mat4::IDENTITY.to_cols_array_2d(),
        phi_nodes: [0; 4],
        phi_origin: [0.0; 4],
        water: [1.0, 1.0, 0.0, 0.0],
    };
    let ubuf = crate::alloc::buffer_init(
        device,
        &wgpu::util::BufferInitDescriptor {
            label: Some("surge.render_view"),
            contents: bytemuck::bytes_of(&uniform),
            usage: wgpu::BufferUsages::UNIFORM,
        },
    );
    let layout = view_layout(device, "surge.render_view");
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("surge.render_view"),
        layout: &layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: ubuf.as_entire_binding(),
        }],
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("surge.render"),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });

    let pipeline = |k: Kind<'_>| build_pipeline(device, &module, &pl, &k, COLOR);
    let vertex_buffer = |data: &[f32], label: &str| {
        crate::alloc::buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(data),
                usage: wgpu::BufferUsages::VERTEX,
            },
        )
    };

    // Opaque triangles: the floor and the solids, in one draw; a liquid mesh in a second one.
    let mut batch = MeshBatch::default();
    if let Some(d) = surroundings.domain {
        floor(&mut batch, d);
    }
    for s in surroundings.solids {
        batch.push(&s.positions, &s.normals, &s.triangles, s.colour, LAMBERT);
    }
    let mut water = MeshBatch::default();
    if let RenderScene::Mesh {
        positions,
        normals,
        triangles,
    } = scene
    {
        water.push(positions, normals, triangles, [0.0; 3], WATER);
    }
    let triangles = |batch: &MeshBatch, fs, translucent: bool| {
        (!batch.indices.is_empty()).then(|| {
            let pipeline = pipeline(Kind {
                vs: "mesh_vs",
                fs,
                topology: wgpu::PrimitiveTopology::TriangleList,
                buffers: &[Some(MESH_VERTEX)],
                blend: translucent,
                depth_write: true,
                // Opaque solids may be wound either way (the shader lights the side facing the
                // camera; the depth test hides the back of closed ones). The liquid's mesh is
                // closed and wound counter-clockwise seen from outside: only its front faces are
                // blended, so the far side does not show through.
                cull: translucent.then_some(wgpu::Face::Back),
            });
            let vbuf = vertex_buffer(&batch.vertices, "surge.render_mesh");
            let ibuf = crate::alloc::buffer_init(
                device,
                &wgpu::util::BufferInitDescriptor {
                    label: Some("surge.render_indices"),
                    contents: bytemuck::cast_slice(&batch.indices),
                    usage: wgpu::BufferUsages::INDEX,
                },
            );
            (pipeline, vbuf, ibuf, batch.indices.len() as u32)
        })
    };
    let mesh = triangles(&batch, "mesh_fs", false);
    let water = triangles(&water, "water_fs", true);
    // Particles as instanced sphere impostors.
    let spheres = match scene {
        RenderScene::Particles {
            positions, speeds, ..
        } if !positions.is_empty() && !speeds.is_empty() => {
            let data: Vec<f32> = positions
                .iter()
                .zip(speeds.iter())
                .flat_map(|(p, &s)| [p.x, p.y, p.z, s])
                .collect();
            let pipeline = pipeline(Kind {
                vs: "sphere_vs",
                fs: "sphere_fs",
                topology: wgpu::PrimitiveTopology::TriangleStrip,
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: 16,
                    step_mode: wgpu::VertexStepMode::Instance,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32],
                })],
                blend: false,
                depth_write: true,
                cull: None,
            });
            let n = positions.len().min(speeds.len()) as u32;
            Some((pipeline, vertex_buffer(&data, "surge.render_particles"), n))
        }
        _ => None,
    };
    // The tank's edges, blended over everything opaque.
    let lines = surroundings.domain.map(|d| {
        let pipeline = pipeline(Kind {
            vs: "line_vs",
            fs: "line_fs",
            topology: wgpu::PrimitiveTopology::LineList,
            buffers: &[Some(LINE_VERTEX)],
            blend: true,
            depth_write: false,
            cull: None,
        });
        (pipeline, vertex_buffer(&edges(d), "surge.render_edges"), 24)
    });

    let extent = wgpu::Extent3d {
        width,
        height,
        depth_or_array_layers: 1,
    };
    let texture = |format, usage, label| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let color = texture(
        COLOR,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        "surge.render_color",
    );
    let depth = texture(
        DEPTH,
        wgpu::TextureUsages::RENDER_ATTACHMENT,
        "surge.render_depth",
    );
    let color_view = color.create_view(&Default::default());
    let depth_view = depth.create_view(&Default::default());
    let row = 4 * width;
    let padded =
        row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let readback = crate::alloc::buffer(
        device,
        &wgpu::BufferDescriptor {
            label: Some("surge.render_readback"),
            size: u64::from(padded) * u64::from(height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        },
    );

    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("surge.render"),
    });
    {
        let bg = BACKGROUND.map(|c| f64::from(c) / 255.0);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("surge.render"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: bg[0],
                        g: bg[1],
                        b: bg[2],
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        pass.set_bind_group(0, &bind, &[]);
        if let Some((pipeline, vbuf, n)) = &spheres {
            pass.set_pipeline(pipeline);
            pass.set_vertex_buffer(0, vbuf.slice(..));
            pass.draw(0..4, 0..*n);
        }
        // Opaque first, then the translucent water over it.
        for (pipeline, vbuf, ibuf, n) in [&mesh, &water].into_iter().flatten() {
            pass.set_pipeline(pipeline);
            pass.set_vertex_buffer(0, vbuf.slice(..));
            pass.set_index_buffer(ibuf.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..*n, 0, 0..1);
        }
        if let Some((pipeline, vbuf, n)) = &lines {
            pass.set_pipeline(pipeline);
            pass.set_vertex_buffer(0, vbuf.slice(..));
            pass.draw(0..*n, 0..1);
        }
    }
    encoder.copy_texture_to_buffer(
        color.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &readback,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded),
                rows_per_image: Some(height),
            },
        },
        extent,
    );
    let index = queue.submit([encoder.finish()]);
    let slice = readback.slice(..);
    slice.map_async(wgpu::MapMode::Read, |_| {});
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: None,
        })
        .map_err(|e| GpuError::Render(format!("waiting for the render: {e}")))?;
    let mapped = slice
        .get_mapped_range()
        .map_err(|e| GpuError::Render(format!("mapping the rendered image: {e}")))?;
    let mut out = Vec::with_capacity((row * height) as usize);
    for r in 0..height as usize {
        out.extend_from_slice(&mapped[r * padded as usize..r * padded as usize + row as usize]);
    }
    Ok(out)
}

/// Right-handed view matrix (camera looks down −z), y up.
fn look_at(eye: Vec3, target: Vec3) -> Mat4 {
    let f = (target - eye).normalize_or(Vec3::NEG_Z);
    let s = f.cross(Vec3::Y).normalize_or(Vec3::X);
    let u = s.cross(f);
    Mat4::from_cols(
        glam::Vec4::new(s.x, u.x, -f.x, 0.0),
        glam::Vec4::new(s.y, u.y, -f.y, 0.0),
        glam::Vec4::new(s.z, u.z, -f.z, 0.0),
        glam::Vec4::new(-s.dot(eye), -u.dot(eye), f.dot(eye), 1.0),
    )
}

/// Right-handed perspective projection onto wgpu's clip space (depth 0 at `near`, 1 at `far`).
fn perspective(fov_y: f32, aspect: f32, near: f32, far: f32) -> Mat4 {
    let h = 1.0 / (0.5 * fov_y).tan();
    let r = far / (near - far);
    Mat4::from_cols(
        glam::Vec4::new(h / aspect, 0.0, 0.0, 0.0),
        glam::Vec4::new(0.0, h, 0.0, 0.0),
        glam::Vec4::new(0.0, 0.0, r, -1.0),
        glam::Vec4::new(0.0, 0.0, r * near, 0.0),
    )
}
