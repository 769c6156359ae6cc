//! A real-time viewer: opens a window (winit), runs the simulation live on the window's GPU with the
//! embedding API (Surge records each frame's substeps on the viewer's device, the viewer draws
//! straight from Surge's buffers with `surge_gpu::live`), and shows the frame rate and the substeps
//! per second in a small overlay and in the window title.
//!
//! `cargo run --release --example viewer -- [SCENE.toml]` (default: the built-in dam break).
//! What is drawn: the tank's floor and edges, the obstacles at their pose, and the liquid as its
//! surface (the particle level set ray-marched in a water material), as particles coloured by
//! speed, or both. Keys: 1 particles, 2 surface, 3 both, M cycles; Space pauses and resumes, S
//! advances one frame while paused, R restarts the scene, P saves a screenshot (PNG, without the
//! overlay) into `--screenshot-dir`, Esc or Q quits. Left-drag orbits the camera, the wheel
//! zooms, and right-drag moves the sphere obstacle under the cursor through the liquid (in the
//! plane facing the camera, at most two cells a frame) with `GpuSimulation::move_obstacle`, the
//! API code uses between frames, so the liquid can be stirred live.
//!
//! Every redraw advances one simulation frame (all its CFL substeps), so the liquid moves at real
//! speed when the device keeps up with the scene's `time.fps`. `--measure` runs the frames
//! blocking instead and reports at exit what the simulation, the level set and the drawing each
//! cost a frame. The viewer prints what it does on stdout, one line per event and one per second
//! of frame counts; `tests/viewer.rs` runs it under Xvfb and drives it with real key presses and
//! mouse drags (`xdotool`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use glam::{Mat4, Vec3, Vec4Swizzles};
use surge::core::{ObstacleShape, Scene, load_scene};
use surge::gpu::GpuSimulation;
use surge::gpu::live::{DEPTH_FORMAT, LiveMode, LiveRenderer, LiveView};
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
    /// What is drawn of the liquid at the start: surface, particles or both.
    #[arg(long, default_value = "surface", value_parser = parse_mode)]
    mode: LiveMode,
    /// Where P saves its screenshots (viewer_NNNN.png).
    #[arg(long, default_value = ".")]
    screenshot_dir: PathBuf,
    /// Run every frame blocking and report, at exit, the simulation's, the level set's and the
    /// drawing's time per frame.
    #[arg(long)]
    measure: bool,
}

fn parse_mode(s: &str) -> Result<LiveMode, String> {
    [LiveMode::Surface, LiveMode::Particles, LiveMode::Both]
        .into_iter()
        .find(|m| m.name() == s)
        .ok_or_else(|| format!("`{s}`: expected surface, particles or both"))
}

/// What a key asks for; real key presses go through [`command_for`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Command {
    TogglePause,
    Step,
    Reset,
    Mode(LiveMode),
    CycleMode,
    Screenshot,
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
            "1" => Some(Command::Mode(LiveMode::Particles)),
            "2" => Some(Command::Mode(LiveMode::Surface)),
            "3" => Some(Command::Mode(LiveMode::Both)),
            "m" => Some(Command::CycleMode),
            "p" => Some(Command::Screenshot),
            "q" => Some(Command::Quit),
            _ => None,
        },
        _ => None,
    }
}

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
    ('C', [".##", "#..", "#..", "#..", ".##"]),
    ('D', ["##.", "#.#", "#.#", "#.#", "##."]),
    ('E', ["###", "#..", "##.", "#..", "###"]),
    ('F', ["###", "#..", "##.", "#..", "#.."]),
    ('H', ["#.#", "#.#", "###", "#.#", "#.#"]),
    ('I', ["###", ".#.", ".#.", ".#.", "###"]),
    ('L', ["#..", "#..", "#..", "#..", "###"]),
    ('M', ["#.#", "###", "###", "#.#", "#.#"]),
    ('O', [".#.", "#.#", "#.#", "#.#", ".#."]),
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
        glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Y)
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

    fn eye(&self) -> Vec3 {
        let dir = Vec3::new(
            self.pitch.cos() * self.yaw.sin(),
            self.pitch.sin(),
            self.pitch.cos() * self.yaw.cos(),
        );
        self.target + dir * self.distance
    }

    /// The live renderer's camera for a window of `aspect` (width / height).
    fn live_view(&self, aspect: f32) -> LiveView {
        LiveView {
            view: self.view(),
            proj: self.proj(aspect),
            eye: self.eye(),
        }
    }

    /// The ray (origin, unit direction; world) through pixel (`x`, `y`) of a `width`×`height`
    /// window.
    fn ray(&self, x: f64, y: f64, width: u32, height: u32) -> (Vec3, Vec3) {
        let ndc = glam::Vec2::new(
            (2.0 * x / f64::from(width) - 1.0) as f32,
            (1.0 - 2.0 * y / f64::from(height)) as f32,
        );
        let inverse = (self.proj(width as f32 / height as f32) * self.view()).inverse();
        let near = inverse * ndc.extend(0.0).extend(1.0);
        let far = inverse * ndc.extend(1.0).extend(1.0);
        let (near, far) = (near.xyz() / near.w, far.xyz() / far.w);
        (near, (far - near).normalize_or(Vec3::NEG_Z))
    }

    /// The pixel world point `p` lands on in a `width`×`height` window.
    fn pixel(&self, p: Vec3, width: u32, height: u32) -> (f64, f64) {
        let c = self.proj(width as f32 / height as f32) * self.view() * p.extend(1.0);
        let (x, y) = (c.x / c.w, c.y / c.w);
        (
            f64::from(0.5 * (x + 1.0) * width as f32),
            f64::from(0.5 * (1.0 - y) * height as f32),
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

/// A right-drag in progress: the sphere obstacle it holds and the plane (through the sphere's
/// centre, facing the camera) the cursor moves it in.
struct Drag {
    index: usize,
    radius: f32,
    /// A point of the plane and its unit normal.
    plane: (Vec3, Vec3),
    /// The centre's offset from where the cursor's ray meets the plane.
    offset: Vec3,
    /// Where the cursor asks the centre to be.
    target: Vec3,
    /// Where the centre was last sent (`move_obstacle`).
    sent: Vec3,
    rotation: [f64; 3],
}

/// What `--measure` adds up over the frames it runs.
#[derive(Default)]
struct Costs {
    frames: u32,
    simulation_ms: f64,
    level_set_ms: f64,
    draw_ms: f64,
}

/// Background of the window (linear RGB).
const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.01,
    g: 0.012,
    b: 0.02,
    a: 1.0,
};

/// Everything that needs the window: the surface, the device, the simulation and the drawing.
struct Viewer {
    // Declared before `window`: the surface must go first.
    surface: wgpu::Surface<'static>,
    window: Arc<Window>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    depth: wgpu::TextureView,
    live: LiveRenderer,
    mode: LiveMode,
    text: wgpu::RenderPipeline,
    screen_buffer: wgpu::Buffer,
    screen_bind: wgpu::BindGroup,
    text_cells: wgpu::Buffer,
    sim: GpuSimulation,
    scene: Scene,
    camera: OrbitCamera,
    paused: bool,
    step_once: bool,
    dragging: bool,
    drag: Option<Drag>,
    cursor: Option<(f64, f64)>,
    rates: Rates,
    presented: u64,
    substeps_total: u64,
    /// The largest particle speed of the last finished frame, m/s.
    max_speed: f64,
    screenshot_dir: PathBuf,
    screenshot_pending: bool,
    screenshots: u32,
    /// `--measure`: frames run blocking, their costs.
    costs: Option<Costs>,
}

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
        // Screenshots draw the same frame into a texture of the window's format and copy it out.
        config.usage |= wgpu::TextureUsages::RENDER_ATTACHMENT;
        surface.configure(&device, &config);
        let depth = depth_view(&device, config.width, config.height);

        let sim = GpuSimulation::new(&device, &queue, &scene)?;
        let live = LiveRenderer::new(&device, &queue, &sim, config.format)?;
        if !live.has_surface() {
            println!(
                "viewer: the particles fill {} buffers, and the surface needs them in one: the surface modes draw the particles",
                sim.particles().len()
            );
        }
        println!(
            "viewer: {} ({:?}), {} particles on a {:?} grid, {}x{} {:?}, mode {}",
            info.name,
            info.backend,
            sim.particle_count(),
            scene.cells(),
            config.width,
            config.height,
            config.format,
            args.mode.name()
        );

        let screen_buffer = uniform(&device, "viewer.screen", 16);
        let text_cells = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("viewer.text_cells"),
            size: (MAX_TEXT_CELLS * 8) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let text = text_pipeline(&device, config.format);
        let screen_bind = bind_uniform(&device, &text, &screen_buffer);
        let camera = OrbitCamera::looking_at(&scene);
        let viewer = Self {
            surface,
            window,
            device,
            queue,
            config,
            depth,
            live,
            mode: args.mode,
            text,
            screen_buffer,
            screen_bind,
            text_cells,
            sim,
            camera,
            scene,
            paused: false,
            step_once: false,
            dragging: false,
            drag: None,
            cursor: None,
            rates: Rates::new(),
            presented: 0,
            substeps_total: 0,
            max_speed: 0.0,
            screenshot_dir: args.screenshot_dir.clone(),
            screenshot_pending: false,
            screenshots: 0,
            costs: args.measure.then(Costs::default),
        };
        viewer.print_spheres();
        Ok(viewer)
    }

    /// Where the sphere obstacles are on the screen (what right-drag can grab).
    fn print_spheres(&self) {
        for (i, o) in self.sim.obstacles().iter().enumerate() {
            if let ObstacleShape::Sphere { radius } = o.shape {
                let (c, _) = o.placement_at(self.sim.time());
                let c = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32);
                let (x, y) = self.camera.pixel(c, self.config.width, self.config.height);
                println!(
                    "obstacle {i}: sphere of radius {radius} m at ({:.4}, {:.4}, {:.4}), pixel ({x:.0}, {y:.0})",
                    c.x, c.y, c.z
                );
            }
        }
    }

    fn resize(&mut self, size: PhysicalSize<u32>) {
        if size.width == 0 || size.height == 0 {
            return;
        }
        self.config.width = size.width;
        self.config.height = size.height;
        self.surface.configure(&self.device, &self.config);
        self.depth = depth_view(&self.device, size.width, size.height);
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
                self.live.attach(&self.device, &self.queue, &self.sim)?;
                self.drag = None;
                println!("key: reset to frame {}", self.sim.frame_index());
            }
            Command::Mode(mode) => {
                self.mode = mode;
                println!("key: mode {}", mode.name());
            }
            Command::CycleMode => {
                self.mode = self.mode.next();
                println!("key: mode {}", self.mode.name());
            }
            Command::Screenshot => self.screenshot_pending = true,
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
            self.max_speed = s.max_speed;
        }
    }

    /// A right-button press at the cursor: grabs the sphere obstacle the cursor's ray hits
    /// (the nearest), if any.
    fn grab(&mut self) {
        let Some((x, y)) = self.cursor else { return };
        let (origin, dir) = self.camera.ray(x, y, self.config.width, self.config.height);
        let time = self.sim.time();
        let mut best: Option<(f32, Drag)> = None;
        for (index, o) in self.sim.obstacles().iter().enumerate() {
            let ObstacleShape::Sphere { radius } = o.shape else {
                continue;
            };
            let (c, rotation) = o.placement_at(time);
            let centre = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32);
            let radius = radius as f32;
            // Nearest approach of the ray to the centre: a hit within the radius (with a margin,
            // so a small sphere is easy to catch).
            let t = (centre - origin).dot(dir).max(0.0);
            if (origin + t * dir - centre).length() > 1.5 * radius
                || best.as_ref().is_some_and(|(tb, _)| *tb <= t)
            {
                continue;
            }
            let normal = (self.camera.eye() - self.camera.target).normalize_or(Vec3::Z);
            let hit = ray_plane(origin, dir, centre, normal).unwrap_or(centre);
            best = Some((
                t,
                Drag {
                    index,
                    radius,
                    plane: (centre, normal),
                    offset: centre - hit,
                    target: centre,
                    sent: centre,
                    rotation,
                },
            ));
        }
        match best {
            Some((_, drag)) => {
                println!(
                    "drag: grabbed obstacle {} at ({:.4}, {:.4}, {:.4})",
                    drag.index, drag.sent.x, drag.sent.y, drag.sent.z
                );
                self.drag = Some(drag);
            }
            None => println!("drag: no sphere obstacle under the cursor"),
        }
    }

    /// The cursor moved to (`x`, `y`) during a right-drag: the sphere's new target, kept inside
    /// the domain by its radius and a cell.
    fn drag_to(&mut self, x: f64, y: f64) {
        let (w, h) = (self.config.width, self.config.height);
        let (origin, dir) = self.camera.ray(x, y, w, h);
        let size = Vec3::from(self.scene.domain.size.map(|v| v as f32));
        let dx = self.scene.domain.cell_size as f32;
        let Some(drag) = self.drag.as_mut() else {
            return;
        };
        let Some(hit) = ray_plane(origin, dir, drag.plane.0, drag.plane.1) else {
            return;
        };
        let margin = Vec3::splat(drag.radius + dx);
        drag.target = (hit + drag.offset).clamp(margin, (size - margin).max(margin));
    }

    /// Before a frame is planned: a dragged sphere moves towards the cursor's target, at most two
    /// cells a frame, by the obstacle-pose API (after the frames in flight, so the motion starts
    /// where the simulation has the sphere now and takes exactly the next frame).
    fn move_dragged(&mut self) -> anyhow::Result<()> {
        let dx = self.scene.domain.cell_size as f32;
        let Some(drag) = self.drag.as_ref() else {
            return Ok(());
        };
        let step = drag.target - drag.sent;
        if step.length() < 1e-3 * dx {
            return Ok(());
        }
        let next = drag.sent + step.clamp_length_max(2.0 * dx);
        let (index, rotation) = (drag.index, drag.rotation);
        let frames = self.sim.wait_frames(&self.device, &self.queue)?;
        self.collected(frames);
        let position = [next.x, next.y, next.z].map(f64::from);
        self.sim
            .move_obstacle(&self.device, index, position, rotation)?;
        if let Some(drag) = self.drag.as_mut() {
            drag.sent = next;
        }
        println!(
            "drag: obstacle {index} to ({:.4}, {:.4}, {:.4}) at frame {}",
            next.x,
            next.y,
            next.z,
            self.sim.frame_index()
        );
        Ok(())
    }

    /// One redraw: collect the simulation frame that finished (never waiting), ask for the next
    /// unless paused, draw, present. The simulation runs its frames as its own submissions,
    /// recording the next one while the last runs (`GpuSimulation::submit_frame`); with
    /// `--measure` each frame runs blocking instead, and its parts are timed.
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
        if advance {
            self.move_dragged()?;
        }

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
            self.mode.name().to_owned(),
        ];
        if self.paused {
            lines.push("PAUSED".into());
        }
        let cells = text_cells(&lines);
        self.queue
            .write_buffer(&self.text_cells, 0, bytemuck::cast_slice(&cells));

        let mut substeps = 0;
        if let Some(costs) = self.costs.as_mut() {
            if advance {
                let t = Instant::now();
                let stats = self.sim.frame(&self.device, &self.queue, None)?;
                costs.simulation_ms += t.elapsed().as_secs_f64() * 1e3;
                costs.frames += 1;
                substeps = stats.substeps;
                self.max_speed = stats.max_speed;
                if self.paused {
                    println!("key: stepped to frame {}", stats.frame);
                }
            }
        } else {
            if let Some(stats) = self.sim.poll_frame(&self.device, &self.queue)? {
                substeps = stats.substeps;
                self.max_speed = stats.max_speed;
                if self.paused {
                    // Only a single step runs while paused.
                    println!("key: stepped to frame {}", stats.frame);
                }
            }
            if advance && !self.sim.submit_frame(&self.device, &self.queue)? && stepping {
                // Two frames are still in flight: the step is asked for at the next redraw.
                self.step_once = true;
            }
        }

        // The viewer's drawing, one encoder and one submit after the simulation's.
        let mut encoder = self.encoder();
        if self.mode.surface() {
            self.live
                .record_surface(&self.queue, &mut encoder, &self.sim)?;
        }
        // With --measure, the level set on its own, timed to the end of its work.
        encoder = self.measured(encoder, |c| &mut c.level_set_ms)?;
        let aspect = self.config.width as f32 / self.config.height as f32;
        let camera = self.camera.live_view(aspect);
        let view = frame.texture.create_view(&Default::default());
        self.live.draw(
            &self.queue,
            &mut encoder,
            &view,
            &self.depth,
            BACKGROUND,
            &camera,
            self.mode,
            &self.sim,
        );
        encoder = self.measured(encoder, |c| &mut c.draw_ms)?;
        {
            // The overlay over the finished picture.
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("viewer.overlay"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    },
                })],
                ..Default::default()
            });
            pass.set_pipeline(&self.text);
            pass.set_bind_group(0, &self.screen_bind, &[]);
            pass.set_vertex_buffer(0, self.text_cells.slice(..));
            pass.draw(0..6, 0..cells.len() as u32);
        }
        self.queue.submit([encoder.finish()]);
        if std::mem::take(&mut self.screenshot_pending) {
            self.screenshot(&camera)?;
        }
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
                "presented {} frames ({:.1} fps, {:.0} substeps/s), frame {}, max speed {:.4e} m/s",
                self.presented,
                self.rates.fps,
                self.rates.substeps_per_s,
                self.sim.frame_index(),
                self.max_speed
            );
        }
        Ok(())
    }

    fn encoder(&self) -> wgpu::CommandEncoder {
        self.device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("viewer.frame"),
            })
    }

    /// With `--measure`: submits what `encoder` holds, waits for the GPU to finish it, adds the
    /// time to the cost `slot` names and returns a new encoder; otherwise returns `encoder`.
    fn measured(
        &mut self,
        encoder: wgpu::CommandEncoder,
        slot: fn(&mut Costs) -> &mut f64,
    ) -> anyhow::Result<wgpu::CommandEncoder> {
        let Some(costs) = self.costs.as_mut() else {
            return Ok(encoder);
        };
        let t = Instant::now();
        let index = self.queue.submit([encoder.finish()]);
        wait(&self.device, index)?;
        *slot(costs) += t.elapsed().as_secs_f64() * 1e3;
        Ok(self.encoder())
    }

    /// Draws the frame again, without the overlay, into a texture of the window's format and
    /// saves it as `viewer_NNNN.png` in the screenshot directory.
    fn screenshot(&mut self, camera: &LiveView) -> anyhow::Result<()> {
        let (width, height) = (self.config.width, self.config.height);
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("viewer.screenshot"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: self.config.format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let depth = depth_view(&self.device, width, height);
        let row = 4 * width;
        let padded = row.next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("viewer.screenshot"),
            size: u64::from(padded) * u64::from(height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("viewer.screenshot"),
            });
        let view = texture.create_view(&Default::default());
        self.live.draw(
            &self.queue,
            &mut encoder,
            &view,
            &depth,
            BACKGROUND,
            camera,
            self.mode,
            &self.sim,
        );
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(height),
                },
            },
            texture.size(),
        );
        let index = self.queue.submit([encoder.finish()]);
        buffer.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        wait(&self.device, index)?;
        let bgra = matches!(
            self.config.format,
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        );
        let mut pixels = Vec::with_capacity((row * height) as usize);
        {
            let mapped = buffer.slice(..).get_mapped_range()?;
            for r in 0..height as usize {
                let line = &mapped[r * padded as usize..][..row as usize];
                for px in line.chunks_exact(4) {
                    let rgba = if bgra {
                        [px[2], px[1], px[0], 255]
                    } else {
                        [px[0], px[1], px[2], 255]
                    };
                    pixels.extend_from_slice(&rgba);
                }
            }
        }
        let path = self
            .screenshot_dir
            .join(format!("viewer_{:04}.png", self.screenshots));
        image::save_buffer(&path, &pixels, width, height, image::ColorType::Rgba8)
            .with_context(|| format!("cannot write {}", path.display()))?;
        self.screenshots += 1;
        println!(
            "screenshot: {} (mode {}, frame {})",
            path.display(),
            self.mode.name(),
            self.sim.frame_index()
        );
        Ok(())
    }
}

/// Where the ray (`origin`, `dir`) meets the plane through `point` with normal `normal`; `None`
/// when it runs parallel to it or away from it.
fn ray_plane(origin: Vec3, dir: Vec3, point: Vec3, normal: Vec3) -> Option<Vec3> {
    let d = dir.dot(normal);
    if d.abs() < 1e-6 {
        return None;
    }
    let t = (point - origin).dot(normal) / d;
    (t > 0.0).then(|| origin + t * dir)
}

/// Waits until the GPU has run submission `index`.
fn wait(device: &wgpu::Device, index: wgpu::SubmissionIndex) -> anyhow::Result<()> {
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: None,
        })
        .context("waiting for the GPU")?;
    Ok(())
}

fn depth_view(device: &wgpu::Device, width: u32, height: u32) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("viewer.depth"),
            size: wgpu::Extent3d {
                width,
                height,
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

/// The overlay's pipeline: lit font cells (instances of `[f32; 2]`) over the picture, no depth.
fn text_pipeline(device: &wgpu::Device, format: wgpu::TextureFormat) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("viewer.text"),
        source: wgpu::ShaderSource::Wgsl(TEXT_WGSL.into()),
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("viewer.text"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: 8,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &wgpu::vertex_attr_array![0 => Float32x2],
            })],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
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
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Right,
                ..
            } => {
                if state == ElementState::Pressed {
                    viewer.grab();
                } else if viewer.drag.take().is_some() {
                    println!("drag: released");
                }
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let (true, Some((x, y))) = (viewer.dragging, viewer.cursor) {
                    viewer
                        .camera
                        .drag((position.x - x) as f32, (position.y - y) as f32);
                }
                viewer.cursor = Some((position.x, position.y));
                if viewer.drag.is_some() {
                    viewer.drag_to(position.x, position.y);
                }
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
    if let Some(c) = app.viewer.as_ref().and_then(|v| v.costs.as_ref())
        && c.frames > 0
    {
        let n = f64::from(c.frames);
        let (sim, level, draw) = (c.simulation_ms / n, c.level_set_ms / n, c.draw_ms / n);
        println!(
            "cost over {} frames: simulation {sim:.2} ms, level set {level:.2} ms, drawing {draw:.2} ms (the ray march included) a frame; the level set and the drawing take {:.1} % of the frame time",
            c.frames,
            100.0 * (level + draw) / (sim + level + draw)
        );
    }
    println!("viewer: quit after presenting {presented} frames ({substeps} substeps)");
    Ok(())
}
