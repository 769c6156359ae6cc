//! Headless preview rendering: particles as sphere impostors coloured by speed,
//! or a surface mesh, drawn with a fixed camera into an offscreen RGBA8 texture and read back as
//! tightly packed rows (top row first) for a PNG writer. Shaders: `shaders/render.wgsl`.

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3};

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
    /// A triangle mesh with per-vertex normals.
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
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    view_proj: [[f32; 4]; 4],
    view: [[f32; 4]; 4],
    proj: [[f32; 4]; 4],
    light: [f32; 4],
    ramp: [f32; 4],
}

const COLOR: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Background colour (RGBA8): a light grey.
pub const BACKGROUND: [u8; 4] = [235, 235, 235, 255];

/// Renders `scene` at `width`×`height` and returns RGBA8 pixels, rows top to bottom, no padding.
pub fn render(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    scene: &RenderScene<'_>,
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
    let light = (camera.eye - camera.target).normalize_or_zero() + Vec3::new(0.3, 1.0, 0.2);
    let light = light.normalize_or_zero();
    let (radius, max_speed) = match scene {
        RenderScene::Particles {
            radius, max_speed, ..
        } => (*radius, *max_speed),
        RenderScene::Mesh { .. } => (0.0, 1.0),
    };
    let uniform = ViewUniform {
        view_proj: (proj * view).to_cols_array_2d(),
        view: view.to_cols_array_2d(),
        proj: proj.to_cols_array_2d(),
        light: [light.x, light.y, light.z, radius],
        ramp: [max_speed, 0.0, 0.0, 0.0],
    };
    let ubuf = crate::alloc::buffer_init(
        device,
        &wgpu::util::BufferInitDescriptor {
            label: Some("surge.render_view"),
            contents: bytemuck::bytes_of(&uniform),
            usage: wgpu::BufferUsages::UNIFORM,
        },
    );
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("surge.render_view"),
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
    });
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

    let (vs, fs, topology, step, attrs, stride): (_, _, _, _, &[wgpu::VertexAttribute], u64) =
        match scene {
            RenderScene::Particles { .. } => (
                "sphere_vs",
                "sphere_fs",
                wgpu::PrimitiveTopology::TriangleStrip,
                wgpu::VertexStepMode::Instance,
                &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32],
                16,
            ),
            RenderScene::Mesh { .. } => (
                "mesh_vs",
                "mesh_fs",
                wgpu::PrimitiveTopology::TriangleList,
                wgpu::VertexStepMode::Vertex,
                &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
                24,
            ),
        };
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("surge.render"),
        layout: Some(&pl),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some(vs),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: stride,
                step_mode: step,
                attributes: attrs,
            })],
        },
        primitive: wgpu::PrimitiveState {
            topology,
            // Meshes are closed and wound counter-clockwise seen from outside.
            cull_mode: matches!(scene, RenderScene::Mesh { .. }).then_some(wgpu::Face::Back),
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(fs),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: COLOR,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });

    // Vertex data (and the draw's counts).
    let (vertices, indices, draw): (Vec<f32>, Option<Vec<u32>>, (u32, u32)) = match scene {
        RenderScene::Particles {
            positions, speeds, ..
        } => (
            positions
                .iter()
                .zip(speeds.iter())
                .flat_map(|(p, &s)| [p.x, p.y, p.z, s])
                .collect(),
            None,
            (4, positions.len().min(speeds.len()) as u32),
        ),
        RenderScene::Mesh {
            positions,
            normals,
            triangles,
        } => (
            positions
                .iter()
                .zip(normals.iter())
                .flat_map(|(p, n)| [p.x, p.y, p.z, n.x, n.y, n.z])
                .collect(),
            Some(triangles.iter().flatten().copied().collect()),
            (3 * triangles.len() as u32, 1),
        ),
    };
    let vbuf = crate::alloc::buffer_init(
        device,
        &wgpu::util::BufferInitDescriptor {
            label: Some("surge.render_vertices"),
            contents: bytemuck::cast_slice(if vertices.is_empty() {
                &[0.0f32; 6]
            } else {
                &vertices
            }),
            usage: wgpu::BufferUsages::VERTEX,
        },
    );
    let ibuf = indices.as_ref().map(|ix| {
        crate::alloc::buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("surge.render_indices"),
                contents: bytemuck::cast_slice(if ix.is_empty() { &[0u32; 3] } else { ix }),
                usage: wgpu::BufferUsages::INDEX,
            },
        )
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
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.set_vertex_buffer(0, vbuf.slice(..));
        match &ibuf {
            Some(ib) => {
                pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..draw.0, 0, 0..draw.1);
            }
            None => pass.draw(0..draw.0, 0..draw.1),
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
