//! What Surge asks of a device (`surge_gpu::required_limits`, `required_limits_for_scene`,
//! `required_features`), on devices an app would create: with exactly those limits a scene runs;
//! one limit below them and the simulation is refused with a typed error naming the limit, before
//! any pipeline is created. On lavapipe with tiny grids.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_limits -- --nocapture`.

use surge_core::emitter::{Emitter, Region};
use surge_core::{FluidBox, Obstacle, ObstacleShape, Scene};
use surge_gpu::limits::{LayoutCounts, PassSet, widest_layout, widest_layout_created};
use surge_gpu::testing::test_context;
use surge_gpu::{GpuError, GpuSimulation, Pipelines, required_features, required_limits};

/// A dam break on 16 × 8 × 4 cells of 2 cm: 5 × 6 × 4 liquid cells, 960 particles.
fn tiny() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.32, 0.16, 0.08];
    s.domain.cell_size = 0.02;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.1, 0.12, 0.08],
    }];
    s
}

/// [`tiny`] with every optional pass: viscosity, the volume correction, an emitter, an obstacle and
/// surface tension (on the default ghost-fluid surface).
fn everything() -> Scene {
    let mut s = tiny();
    assert_eq!(s.solver.free_surface, surge_core::FreeSurface::GhostFluid);
    s.physics.surface_tension = 0.07;
    s.physics.viscosity = 1e-3;
    s.physics.volume_correction = 0.5;
    s.emitter.push(Emitter {
        region: Region::Box {
            min: [0.2, 0.1, 0.02],
            max: [0.24, 0.14, 0.06],
        },
        velocity: [0.0, -0.5, 0.0],
        start: 0.0,
        stop: None,
    });
    s.obstacles = vec![Obstacle {
        shape: ObstacleShape::Box {
            size: [0.04, 0.04, 0.08],
        },
        center: [0.2, 0.02, 0.04],
        rotation: [0.0; 3],
        keyframes: vec![],
    }];
    s
}

/// The adapter the tests run on (`None`: GPU tests skipped).
fn adapter() -> Option<wgpu::Adapter> {
    test_context().map(|ctx| ctx.adapter.clone())
}

/// A device on `adapter` with exactly `limits` and Surge's features, as an embedding app makes it.
fn app_device(adapter: &wgpu::Adapter, limits: wgpu::Limits) -> (wgpu::Device, wgpu::Queue) {
    pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("app.device"),
        required_features: required_features(),
        required_limits: limits,
        ..Default::default()
    }))
    .expect("the adapter gives a device with these limits")
}

/// (a) A device with exactly `required_limits(&adapter)` and `required_features()` runs a frame,
/// and so does one with exactly `required_limits_for_scene`, which keeps the particles in one
/// chunk with just the buffer sizes the scene needs.
#[test]
fn a_device_with_exactly_the_required_limits_runs_a_frame() {
    let Some(adapter) = adapter() else { return };
    let scene = tiny();
    let required = required_limits(&adapter);
    let for_scene =
        surge_gpu::required_limits_for_scene(&adapter, &scene).expect("the adapter holds it");
    assert!(for_scene.max_storage_buffer_binding_size < required.max_storage_buffer_binding_size);
    for (what, limits) in [("required_limits", required), ("for the scene", for_scene)] {
        let start = std::time::Instant::now();
        let (device, queue) = app_device(&adapter, limits.clone());
        assert_eq!(
            device.limits(),
            limits,
            "{what}: the device got what was asked"
        );
        let mut sim = GpuSimulation::new(&device, &queue, &scene).expect("the scene is accepted");
        assert_eq!(sim.particles().len(), 1, "{what}: one chunk");
        let stats = sim.frame(&device, &queue, None).expect("a frame runs");
        assert!(
            stats.max_speed.is_finite() && stats.max_speed > 0.0,
            "{stats:?}"
        );
        let (x, _) = sim.read_particles(&device, &queue).expect("readback");
        assert_eq!(x.len(), 960);
        eprintln!(
            "{what}: {} storage buffers a stage, {} B bindings: a frame in {:.1} s",
            limits.max_storage_buffers_per_shader_stage,
            limits.max_storage_buffer_binding_size,
            start.elapsed().as_secs_f64()
        );
    }
}

/// (b) One storage buffer a stage fewer than the step needs: `GpuSimulation::new` and
/// `Pipelines::new` return `GpuError::Limit` naming `max_storage_buffers_per_shader_stage` and both
/// figures, never a wgpu validation error. With exactly the step's figure a scene with emitters
/// (whose pass binds more) is refused the same way, naming its shader.
#[test]
fn a_device_short_of_storage_buffers_is_refused_naming_the_limit() {
    let Some(adapter) = adapter() else { return };
    let scene = tiny();
    let step = surge_gpu::required_limits_for_scene(&adapter, &scene).expect("holds it");
    let need = step.max_storage_buffers_per_shader_stage;
    // The default scene (the ghost-fluid surface and the volume correction on) needs the step's 9
    // storage buffers and 11 bindings (the ghost fluid's `ghost_phi.wgsl` binds 7 and 10) and
    // `ghost_phi.wgsl`'s 3 uniform buffers (the step's widest binds 2).
    let default_sets = |s: PassSet| s.used_by(&scene);
    assert!(default_sets(PassSet::GhostFluid) && default_sets(PassSet::VolumeCorrection));
    let counts = |storage_buffers, uniform_buffers, bindings| LayoutCounts {
        storage_buffers,
        uniform_buffers,
        bindings,
    };
    assert_eq!(
        widest_layout(|s| s == PassSet::Step),
        counts(9, 2, 11),
        "the step"
    );
    assert_eq!(
        widest_layout(|s| s == PassSet::GhostFluid),
        counts(7, 3, 10),
        "the ghost fluid"
    );
    assert_eq!(widest_layout(default_sets), counts(9, 3, 11), "the default");
    assert_eq!(need, 9);
    assert!(
        need > wgpu::Limits::downlevel_defaults().max_storage_buffers_per_shader_stage,
        "the step needs more than wgpu's baseline, so the figure is Surge's own: {need}"
    );
    let short = wgpu::Limits {
        max_storage_buffers_per_shader_stage: need - 1,
        ..step.clone()
    };
    let (device, queue) = app_device(&adapter, short);
    assert_eq!(
        device.limits().max_storage_buffers_per_shader_stage,
        need - 1
    );
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let e = GpuSimulation::new(&device, &queue, &scene)
        .err()
        .expect("refused");
    let message = e.to_string();
    eprintln!("{message}");
    assert!(
        matches!(
            e,
            GpuError::Limit {
                what: "max_storage_buffers_per_shader_stage",
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        message.contains("max_storage_buffers_per_shader_stage")
            && message.contains(&format!("allows {}", need - 1))
            && message.contains(&format!("needs {need} storage buffers")),
        "{message}"
    );
    let e = Pipelines::new(&device).expect_err("refused");
    assert!(matches!(e, GpuError::Limit { .. }), "{e:?}");
    assert!(
        pollster::block_on(scope.pop()).is_none(),
        "nothing reached wgpu's validation"
    );

    // Exactly the step's figure: the plain scene's check passes, the emitters' fails.
    let (device, queue) = app_device(&adapter, step);
    let mut emitting = tiny();
    emitting.emitter = everything().emitter;
    let e = GpuSimulation::new(&device, &queue, &emitting)
        .err()
        .expect("refused");
    let message = e.to_string();
    eprintln!("{message}");
    assert!(
        message.contains("max_storage_buffers_per_shader_stage") && message.contains("emit.wgsl"),
        "{message}"
    );
}

/// Every optional pass compiled (a scene with all of them, and the surface reconstruction): no
/// bind group layout the crate created is wider than the table the limits come from, and the
/// widest is what the table says, so `required_limits` is neither short nor loose. A frame of that
/// scene runs on a device with exactly its `required_limits_for_scene`.
#[test]
fn no_layout_is_wider_than_the_limits_say() {
    let Some(adapter) = adapter() else { return };
    let scene = everything();
    let limits = surge_gpu::required_limits_for_scene(&adapter, &scene).expect("holds it");
    let (device, queue) = app_device(&adapter, limits);
    let mut sim = GpuSimulation::new(&device, &queue, &scene).expect("accepted");
    // The step and the six optional sets of a simulation (the surface reconstruction is not part
    // of one).
    assert_eq!(
        sim.pipelines().compiled(),
        [
            PassSet::Step,
            PassSet::Viscosity,
            PassSet::VolumeCorrection,
            PassSet::Emitters,
            PassSet::Obstacles,
            PassSet::GhostFluid,
            PassSet::SurfaceTension
        ]
    );
    sim.pipelines()
        .prepare(PassSet::Surface)
        .expect("the surface");
    sim.frame(&device, &queue, None).expect("a frame runs");
    assert_eq!(widest_layout_created(), widest_layout(|_| true));
    let plain = widest_layout(|s| s == PassSet::Step);
    assert!(plain.storage_buffers < widest_layout(|_| true).storage_buffers);
}
