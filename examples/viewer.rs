//! A real-time viewer: opens a window (winit), runs the simulation live on the window's GPU with the
//! embedding API (Surge records each frame's substeps into the viewer's own encoder, the viewer
//! draws the particles straight from Surge's buffers as depth-tested sprites), and shows the frame
//! rate and the substeps per second in a small overlay and in the window title.
//!
//! `cargo run --release --example viewer -- [SCENE.toml]` (default: the built-in dam break).
//! Left-drag orbits the camera, the wheel zooms; Space pauses and resumes, S advances one frame
//! while paused, R restarts the scene, Esc or Q quits. Every redraw advances one simulation frame
//! (all its CFL substeps), so the liquid moves at real speed when the device keeps up with the
//! scene's `time.fps`. The viewer prints what it does on stdout, one line per event and one per
//! second of frame counts; `tests/viewer.rs` runs it under Xvfb and quits it with real key
//! presses (`xdotool`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use glam::{Mat4, Vec3};
use surge::core::{Scene, load_scene};
use surge::gpu::GpuSimulation;
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

/// The window title's first words (the test finds the window by them).
const TITLE: &str = "Surge viewer";
/// Most overlay pixels (font cells) drawn per frame.
const MAX_TEXT_CELLS: usize = 2048;
/// Screen pixels per font cell of the overlay.
const TEXT_SCALE: f32 = 3.0;
/// Seconds between two frame-rate readings.
const RATE_WINDOW_S: f64 = 0.5;

#[derive(Parser)]
#[command(about = "Surge's real-time viewer")]
struct Args {
    /// Scene file (TOML); the built-in dam break without one.
    scene: Option<PathBuf>,
    /// Window width, pixels.
    #[arg(long, default_value_t = 960)]
    width: u32,
    /// Window height, pixels.
    #[arg(long, default_value_t = 540)]
    height: u32,
    /// Quit by itself after presenting this many frames (for scripted runs).
    #[arg(long)]
    exit_after_frames: Option<u64>,
}

/// What a key asks for; real key presses go through [`command_for`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Command {
    TogglePause,
    Step,
    Reset,
    Quit,
}

/// The viewer's key bindings.
fn command_for(key: &Key) -> Option<Command> {
    match key {
        Key::Named(NamedKey::Space) => Some(Command::TogglePause),
        Key::Named(NamedKey::Escape) => Some(Command::Quit),
        Key::Character(c) => match c.to_lowercase().as_str() {
            "s" => Some(Command::Step),
            "r" => Some(Command::Reset),
            "q" => Some(Command::Quit),
            _ => None,
        },
        _ => None,
    }
}

const SPRITES_WGSL: &str = r#"
// Particles as shaded round sprites facing the camera (perspective), coloured by speed.
struct Camera { view: mat4x4<f32>, proj: mat4x4<f32>, radius: f32, max_speed: f32, pad: vec2<f32> }
@group(0) @binding(0) var<uniform> camera: Camera;

struct Out {
    @builtin(position) clip: vec4<f32>,
    @location(0) corner: vec2<f32>,
    @location(1) speed: f32,
}

@vertex
fn vs(@builtin(vertex_index) v: u32, @location(0) position: vec4<f32>, @location(1) velocity: vec4<f32>) -> Out {
    var corners = array<vec2<f32>, 6>(
        vec2(-1.0, -1.0), vec2(1.0, -1.0), vec2(1.0, 1.0),
        vec2(-1.0, -1.0), vec2(1.0, 1.0), vec2(-1.0, 1.0),
    );
    let c = corners[v];
    // View space (metres): the sprite's corners spread in the view plane.
    let centre = camera.view * vec4(position.xyz, 1.0);
    var out: Out;
    out.clip = camera.proj * (centre + vec4(c * camera.radius, 0.0, 0.0));
    out.corner = c;
    out.speed = length(velocity.xyz) / camera.max_speed;
    return out;
}

@fragment
fn fs(in: Out) -> @location(0) vec4<f32> {
    let r2 = dot(in.corner, in.corner);
    if r2 > 1.0 { discard; }
    let shade = sqrt(1.0 - r2) * 0.7 + 0.3;
    let slow = vec3(0.10, 0.35, 0.85);
    let fast = vec3(0.90, 0.95, 1.00);
    return vec4(mix(slow, fast, clamp(in.speed, 0.0, 1.0)) * shade, 1.0);
}
"#;

const TEXT_WGSL: &str = r#"
// The overlay: one square per lit font cell, placed in pixels from the window's top-left corner.
struct Screen { size: vec2<f32>, scale: f32, pad: f32 }
@group(0) @binding(0) var<uniform> screen: Screen;

@vertex
fn vs(@builtin(vertex_index) v: u32, @location(0) cell: vec2<f32>) -> @builtin(position) vec4<f32> {
    var corners = array<vec2<f32>, 6>(
        vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(1.0, 1.0),
        vec2(0.0, 0.0), vec2(1.0, 1.0), vec2(0.0, 1.0),
    );
    let pixel = (cell + corners[v]) * screen.scale;
    return vec4(pixel.x / screen.size.x * 2.0 - 1.0, 1.0 - pixel.y / screen.size.y * 2.0, 0.0, 1.0);
}

@fragment
fn fs() -> @location(0) vec4<f32> {
    return vec4(1.0, 0.85, 0.3, 1.0);
}
"#;

/// A 3 × 5 bitmap font: digits and the letters the overlay uses (`#` lit).
const FONT: &[(char, [&str; 5])] = &[
    ('0', ["###", "#.#", "#.#", "#.#", "###"]),
    ('1', [".#.", "##.", ".#.", ".#.", "###"]),
    ('2', ["###", "..#", "###", "#..", "###"]),
    ('3', ["###", "..#", "###", "..#", "###"]),
    ('4', ["#.#", "#.#", "###", "..#", "..#"]),
    ('5', ["###", "#..", "###", "..#", "###"]),
    ('6', ["###", "#..", "###", "#.#", "###"]),
    ('7', ["###", "..#", "..#", "..#", "..#"]),
    ('8', ["###", "#.#", "###", "#.#", "###"]),
    ('9', ["###", "#.#", "###", "..#", "###"]),
    ('.', ["...", "...", "...", "...", ".#."]),
    ('/', ["..#", "..#", ".#.", "#..", "#.."]),
    ('A', [".#.", "#.#", "###", "#.#", "#.#"]),
    ('B', ["##.", "#.#", "##.", "#.#", "##."]),
    ('D', ["##.", "#.#", "#.#", "#.#", "##."]),
    ('E', ["###", "#..", "##.", "#..", "###"]),
    ('F', ["###", "#..", "##.", "#..", "#.."]),
    ('M', ["#.#", "###", "###", "#.#", "#.#"]),
    ('P', ["##.", "#.#", "##.", "#..", "#.."]),
    ('R', ["##.", "#.#", "##.", "#.#", "#.#"]),
    ('S', [".##", "#..", ".#.", "..#", "##."]),
    ('T', ["###", ".#.", ".#.", ".#.", ".#."]),
    ('U', ["#.#", "#.#", "#.#", "#.#", "###"]),
];

/// The lit font cells of `lines` (top-left corners, in font cells from the window's corner, with a
/// two-cell margin); characters the font lacks are left blank.
fn text_cells(lines: &[String]) -> Vec<[f32; 2]> {
    let mut cells = Vec::new();
    for (row, line) in lines.iter().enumerate() {
        for (col, ch) in line.chars().enumerate() {
            let Some((_, glyph)) = FONT.iter().find(|(c, _)| *c == ch.to_ascii_uppercase()) else {
                continue;
            };
            for (y, bits) in glyph.iter().enumerate() {
                for (x, bit) in bits.chars().enumerate() {
                    if bit == '#' {
                        cells.push([(2 + col * 4 + x) as f32, (2 + row * 7 + y) as f32]);
                    }
                }
            }
        }
    }
    cells.truncate(MAX_TEXT_CELLS);
    cells
}

/// An orbit camera around the domain's centre (world metres, y up).
struct OrbitCamera {
    target: Vec3,
    /// Angle about the y axis, radians (0: looking along −z, at the domain's +z face).
    yaw: f32,
    /// Elevation, radians.
    pitch: f32,
    /// Distance from the target, metres.
    distance: f32,
}

impl OrbitCamera {
    fn looking_at(scene: &Scene) -> Self {
        let size = Vec3::from(scene.domain.size.map(|v| v as f32));
        Self {
            target: size / 2.0,
            yaw: 0.5,
            pitch: 0.45,
            distance: 1.6 * size.max_element(),
        }
    }

    fn view(&self) -> Mat4 {
        let dir = Vec3::new(
            self.pitch.cos() * self.yaw.sin(),
            self.pitch.sin(),
            self.pitch.cos() * self.yaw.cos(),
        );
        glam::camera::rh::view::look_at_mat4(
            self.target + dir * self.distance,
            self.target,
            Vec3::Y,
        )
    }

    fn proj(&self, aspect: f32) -> Mat4 {
        // Depth in [0, 1] and y up in clip space, as in WebGPU (and Direct3D).
        glam::camera::rh::proj::directx::perspective(
            45f32.to_radians(),
            aspect,
            self.distance * 0.01,
            self.distance * 10.0,
        )
    }

    /// Turns by a mouse drag of `dx`, `dy` pixels.
    fn drag(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx * 0.01;
        self.pitch = (self.pitch + dy * 0.01).clamp(-1.5, 1.5);
    }

    /// Zooms by `notches` wheel notches (positive: closer).
    fn zoom(&mut self, notches: f32) {
        self.distance *= 0.9f32.powf(notches);
    }
}

/// Frames presented and substeps simulated, counted over windows of [`RATE_WINDOW_S`].
struct Rates {
    since: Instant,
    frames: u64,
    substeps: u64,
    fps: f64,
    substeps_per_s: f64,
}

impl Rates {
    fn new() -> Self {
        Self {
            since: Instant::now(),
            frames: 0,
            substeps: 0,
            fps: 0.0,
            substeps_per_s: 0.0,
        }
    }

    /// Counts a presented frame; true when a new reading is ready.
    fn count(&mut self, substeps: u32) -> bool {
        self.frames += 1;
        self.substeps += u64::from(substeps);
        let dt = self.since.elapsed().as_secs_f64();
        if dt < RATE_WINDOW_S {
            return false;
        }
        self.fps = self.frames as f64 / dt;
        self.substeps_per_s = self.substeps as f64 / dt;
        self.since = Instant::now();
        self.frames = 0;
        self.substeps = 0;
        true
    }
}

/// Everything that needs the window: the surface, the device, the simulation and the drawing.
struct Viewer {
    // Declared before `window`: the surface must go first.
    surface: wgpu::Surface<'static>,
    window: Arc<Window>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    depth: wgpu::TextureView,
    sprites: wgpu::RenderPipeline,
    text: wgpu::RenderPipeline,
    camera_buffer: wgpu::Buffer,
    camera_bind: wgpu::BindGroup,
    screen_buffer: wgpu::Buffer,
    screen_bind: wgpu::BindGroup,
    text_cells: wgpu::Buffer,
    sim: GpuSimulation,
    scene: Scene,
    camera: OrbitCamera,
    paused: bool,
    step_once: bool,
    dragging: bool,
    cursor: Option<(f64, f64)>,
    rates: Rates,
    presented: u64,
    substeps_total: u64,
}

const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

impl Viewer {
    fn new(event_loop: &ActiveEventLoop, args: &Args, scene: Scene) -> anyhow::Result<Self> {
        let window = Arc::new(
            event_loop.create_window(
                Window::default_attributes()
                    .with_title(TITLE)
                    .with_inner_size(PhysicalSize::new(args.width, args.height)),
            )?,
        );
        let mut desc = wgpu::InstanceDescriptor::new_with_display_handle_from_env(Box::new(
            event_loop.owned_display_handle(),
        ));
        desc.flags = surge_gpu::instance_flags(desc.flags);
        let instance = wgpu::Instance::new(desc);
        let surface = instance
            .create_surface(window.clone())
            .context("cannot create a surface for the window")?;
        let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
            &instance,
            Some(&surface),
        ))
        .context(
            "no GPU adapter can present to the window (install mesa-vulkan-drivers for lavapipe)",
        )?;
        let info = adapter.get_info();
        let (device, queue) =
            pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
                label: Some("viewer.device"),
                // What Surge needs, and the window's: its surface may be larger than wgpu's
                // baseline 2D texture size.
                required_limits: wgpu::Limits {
                    max_texture_dimension_2d: adapter.limits().max_texture_dimension_2d,
                    ..surge::gpu::required_limits(&adapter)
                },
                required_features: surge::gpu::required_features(),
                ..Default::default()
            }))?;
        let size = window.inner_size();
        let mut config = surface
            .get_default_config(&adapter, size.width.max(1), size.height.max(1))
            .context("the adapter cannot present to this window")?;
        config.present_mode = wgpu::PresentMode::AutoVsync;
        surface.configure(&device, &config);
        let depth = depth_view(&device, &config);

        let sim = GpuSimulation::new(&device, &queue, &scene)?;
        println!(
            "viewer: {} ({:?}), {} particles on a {:?} grid, {}x{} {:?}",
            info.name,
            info.backend,
            sim.particle_count(),
            scene.cells(),
            config.width,
            config.height,
            config.format
        );

        let camera_buffer = uniform(&device, "viewer.camera", 144);
        let screen_buffer = uniform(&device, "viewer.screen", 16);
        let text_cells = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("viewer.text_cells"),
            size: (MAX_TEXT_CELLS * 8) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let sprites = pipeline(
            &device,
            "viewer.sprites",
            SPRITES_WGSL,
            &[
                instance_layout(&wgpu::vertex_attr_array![0 => Float32x4], 16),
                instance_layout(&wgpu::vertex_attr_array![1 => Float32x4], 16),
            ],
            config.format,
            true,
        );
        // Drawn last, over everything: no depth test.
        let text = pipeline(
            &device,
            "viewer.text",
            TEXT_WGSL,
            &[instance_layout(
                &wgpu::vertex_attr_array![0 => Float32x2],
                8,
            )],
            config.format,
            false,
        );
        let camera_bind = bind_uniform(&device, &sprites, &camera_buffer);
        let screen_bind = bind_uniform(&device, &text, &screen_buffer);
        Ok(Self {
            surface,
            window,
            device,
            queue,
            config,
            depth,
            sprites,
            text,
            camera_buffer,
            camera_bind,
            screen_buffer,
            screen_bind,
            text_cells,
            sim,
            camera: OrbitCamera::looking_at(&scene),
            scene,
            paused: false,
            step_once: false,
            dragging: false,
            cursor: None,
            rates: Rates::new(),
            presented: 0,
            substeps_total: 0,
        })
    }

    fn resize(&mut self, size: PhysicalSize<u32>) {
        if size.width == 0 || size.height == 0 {
            return;
        }
        self.config.width = size.width;
        self.config.height = size.height;
        self.surface.configure(&self.device, &self.config);
        self.depth = depth_view(&self.device, &self.config);
    }

    /// Carries out a key's command; false when the viewer should quit.
    fn command(&mut self, command: Command) -> anyhow::Result<bool> {
        match command {
            Command::TogglePause => {
                self.paused = !self.paused;
                if self.paused {
                    // The frames in flight finish first, so that the pause holds one frame.
                    let frames = self.sim.wait_frames(&self.device, &self.queue)?;
                    self.collected(frames);
                }
                let state = if self.paused { "paused" } else { "resumed" };
                println!("key: {state} at frame {}", self.sim.frame_index());
            }
            Command::Step if self.paused => self.step_once = true,
            Command::Step => println!("key: step ignored while running (pause first)"),
            Command::Reset => {
                // The same device: its compiled pipelines serve the new simulation.
                self.sim.wait_frames(&self.device, &self.queue)?;
                let pipelines = self.sim.pipelines().clone();
                self.sim = GpuSimulation::with_pipelines(
                    &self.device,
                    &self.queue,
                    &self.scene,
                    &pipelines,
                )?;
                println!("key: reset to frame {}", self.sim.frame_index());
            }
            Command::Quit => {
                println!("key: quit");
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// Counts frames collected outside a redraw (their substeps go into the totals).
    fn collected(&mut self, frames: Vec<surge::core::FrameStats>) {
        for s in frames {
            self.substeps_total += u64::from(s.substeps);
        }
    }

    /// One redraw: collect the simulation frame that finished (never waiting), ask for the next
    /// unless paused, draw, present. The simulation runs its frames as its own submissions,
    /// recording the next one while the last runs (`GpuSimulation::submit_frame`).
    fn redraw(&mut self) -> anyhow::Result<()> {
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&self.device, &self.config);
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Validation => {
                anyhow::bail!("acquiring the window's next texture failed validation")
            }
        };
        let stepping = self.paused && std::mem::take(&mut self.step_once);
        let advance = !self.paused || stepping;

        let aspect = self.config.width as f32 / self.config.height as f32;
        let mut camera = [0f32; 36];
        camera[..16].copy_from_slice(&self.camera.view().to_cols_array());
        camera[16..32].copy_from_slice(&self.camera.proj(aspect).to_cols_array());
        camera[32] = self.scene.domain.cell_size as f32 * 0.35;
        camera[33] = 3.0;
        self.queue
            .write_buffer(&self.camera_buffer, 0, bytemuck::cast_slice(&camera));
        let screen = [
            self.config.width as f32,
            self.config.height as f32,
            TEXT_SCALE,
            0.0,
        ];
        self.queue
            .write_buffer(&self.screen_buffer, 0, bytemuck::cast_slice(&screen));
        let mut lines = vec![
            format!("FPS {:.1}", self.rates.fps),
            format!("SUBSTEPS/S {:.0}", self.rates.substeps_per_s),
            format!("FRAME {}", self.sim.frame_index()),
        ];
        if self.paused {
            lines.push("PAUSED".into());
        }
        let cells = text_cells(&lines);
        self.queue
            .write_buffer(&self.text_cells, 0, bytemuck::cast_slice(&cells));

        // The viewer's drawing, one encoder and one submit after the simulation's.
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("viewer.frame"),
            });
        let mut substeps = 0;
        if let Some(stats) = self.sim.poll_frame(&self.device, &self.queue)? {
            substeps = stats.substeps;
            if self.paused {
                // Only a single step runs while paused.
                println!("key: stepped to frame {}", stats.frame);
            }
        }
        if advance && !self.sim.submit_frame(&self.device, &self.queue)? && stepping {
            // Two frames are still in flight: the step is asked for at the next redraw.
            self.step_once = true;
        }
        let view = frame.texture.create_view(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("viewer.draw"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: 0.01,
                            g: 0.012,
                            b: 0.02,
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.sprites);
            pass.set_bind_group(0, &self.camera_bind, &[]);
            // One instanced draw per particle chunk.
            for chunk in self.sim.particles() {
                pass.set_vertex_buffer(0, chunk.positions.slice(..));
                pass.set_vertex_buffer(1, chunk.velocities.slice(..));
                pass.draw(0..6, 0..chunk.count);
            }
            pass.set_pipeline(&self.text);
            pass.set_bind_group(0, &self.screen_bind, &[]);
            pass.set_vertex_buffer(0, self.text_cells.slice(..));
            pass.draw(0..6, 0..cells.len() as u32);
        }
        self.queue.submit([encoder.finish()]);
        self.window.pre_present_notify();
        self.queue.present(frame);
        self.presented += 1;
        self.substeps_total += u64::from(substeps);
        let reading = self.rates.count(substeps);
        if self.presented == 1 || reading {
            let title = format!(
                "{TITLE}: {:.1} fps, {:.0} substeps/s, frame {}",
                self.rates.fps,
                self.rates.substeps_per_s,
                self.sim.frame_index()
            );
            self.window.set_title(&title);
            println!(
                "presented {} frames ({:.1} fps, {:.0} substeps/s), frame {}",
                self.presented,
                self.rates.fps,
                self.rates.substeps_per_s,
                self.sim.frame_index()
            );
        }
        Ok(())
    }
}

fn depth_view(device: &wgpu::Device, config: &wgpu::SurfaceConfiguration) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("viewer.depth"),
            size: wgpu::Extent3d {
                width: config.width,
                height: config.height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        })
        .create_view(&Default::default())
}

fn uniform(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

fn bind_uniform(
    device: &wgpu::Device,
    pipeline: &wgpu::RenderPipeline,
    buffer: &wgpu::Buffer,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: buffer.as_entire_binding(),
        }],
    })
}

fn instance_layout(
    attributes: &[wgpu::VertexAttribute],
    stride: u64,
) -> Option<wgpu::VertexBufferLayout<'_>> {
    Some(wgpu::VertexBufferLayout {
        array_stride: stride,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes,
    })
}

/// A render pipeline of `vs` and `fs` in `source`, depth-tested or drawn over everything.
fn pipeline(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
    format: wgpu::TextureFormat,
    depth_test: bool,
) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers,
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(depth_test),
            depth_compare: Some(if depth_test {
                wgpu::CompareFunction::Less
            } else {
                wgpu::CompareFunction::Always
            }),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(format.into())],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The winit application: the viewer once the window exists, and the first error met.
struct App {
    args: Args,
    scene: Scene,
    viewer: Option<Viewer>,
    error: Option<anyhow::Error>,
}

impl App {
    fn fail(&mut self, event_loop: &ActiveEventLoop, error: anyhow::Error) {
        self.error.get_or_insert(error);
        event_loop.exit();
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.viewer.is_some() {
            return;
        }
        match Viewer::new(event_loop, &self.args, self.scene.clone()) {
            Ok(viewer) => {
                viewer.window.request_redraw();
                self.viewer = Some(viewer);
            }
            Err(e) => self.fail(event_loop, e),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let Some(viewer) = self.viewer.as_mut() else {
            return;
        };
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => viewer.resize(size),
            WindowEvent::KeyboardInput { event, .. }
                if event.state == ElementState::Pressed && !event.repeat =>
            {
                if let Some(command) = command_for(&event.logical_key) {
                    match viewer.command(command) {
                        Ok(true) => {}
                        Ok(false) => event_loop.exit(),
                        Err(e) => self.fail(event_loop, e),
                    }
                }
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => viewer.dragging = state == ElementState::Pressed,
            WindowEvent::CursorMoved { position, .. } => {
                if let (true, Some((x, y))) = (viewer.dragging, viewer.cursor) {
                    viewer
                        .camera
                        .drag((position.x - x) as f32, (position.y - y) as f32);
                }
                viewer.cursor = Some((position.x, position.y));
            }
            WindowEvent::MouseWheel { delta, .. } => viewer.camera.zoom(match delta {
                MouseScrollDelta::LineDelta(_, y) => y,
                MouseScrollDelta::PixelDelta(p) => p.y as f32 / 50.0,
            }),
            WindowEvent::RedrawRequested => {
                if let Err(e) = viewer.redraw() {
                    self.fail(event_loop, e);
                    return;
                }
                if self
                    .args
                    .exit_after_frames
                    .is_some_and(|n| viewer.presented >= n)
                {
                    println!("exit after {} frames", viewer.presented);
                    event_loop.exit();
                    return;
                }
                viewer.window.request_redraw();
            }
            _ => {}
        }
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    // Before any GPU is opened: Mesa's drivers print lines of their own without it.
    surge::runtime_dir::ensure();
    // A bad scene is the user's to fix (exit 2, like `surge run`), before any window opens.
    let scene = match &args.scene {
        Some(path) => load_scene(path, None).map_err(|e| e.to_string()),
        None => Ok(Scene::dam_break()),
    }
    .and_then(|scene| {
        surge::gpu::check_supported(&scene)
            .map(|()| scene)
            .map_err(|e| e.to_string())
    });
    let scene = match scene {
        Ok(scene) => scene,
        Err(e) => {
            eprintln!("viewer: {e}");
            return ExitCode::from(2);
        }
    };
    match run(args, scene) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("viewer: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args, scene: Scene) -> anyhow::Result<()> {
    let event_loop = EventLoop::new().context("cannot open a window (no display server?)")?;
    let mut app = App {
        args,
        scene,
        viewer: None,
        error: None,
    };
    event_loop.run_app(&mut app)?;
    if let Some(e) = app.error {
        return Err(e);
    }
    let presented = app.viewer.as_ref().map_or(0, |v| v.presented);
    let substeps = app.viewer.as_ref().map_or(0, |v| v.substeps_total);
    println!("viewer: quit after presenting {presented} frames ({substeps} substeps)");
    Ok(())
}
