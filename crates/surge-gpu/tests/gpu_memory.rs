//! The device memory estimate (`surge_gpu::memory::device_estimate`, what `surge run` checks
//! against the device's limits and `--max-memory` before allocating) against the bytes the
//! simulation and its frame ring really create (`surge_gpu::alloc::created_bytes`), for scenes
//! that exercise every optional part: APIC, viscosity, static and moving obstacles, the ghost-fluid
//! surface and surface tension with an obstacle, emitters.
//! One test function, so that no other test creates buffers while the counter is read.

use std::path::Path;

use surge_gpu::readback::FrameRing;
use surge_gpu::testing::test_context;
use surge_gpu::{GpuSimulation, alloc, memory};

const BASE: &str = "\
[domain]
size = [0.32, 0.16, 0.08]
cell_size = 0.01
[time]
fps = 30
frames = 2
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.08]
";

const EXTRAS: [(&str, &str); 6] = [
    ("flip", ""),
    (
        "apic, viscous",
        "[solver]\ntransfer = \"apic\"\n[physics]\nviscosity = 0.01\n",
    ),
    (
        "static obstacle",
        "[[obstacle]]\nshape = \"box\"\ncenter = [0.2, 0.04, 0.04]\nsize = [0.04, 0.08, 0.04]\n",
    ),
    (
        "moving obstacle",
        "[[obstacle]]\nshape = \"sphere\"\nradius = 0.02\ncenter = [0.2, 0.04, 0.04]\n\
         [[obstacle.keyframe]]\ntime = 0.0\n[[obstacle.keyframe]]\ntime = 1.0\nposition = [0.25, 0.04, 0.04]\n",
    ),
    (
        "ghost fluid and surface tension with an obstacle",
        "[[obstacle]]\nshape = \"box\"\ncenter = [0.2, 0.04, 0.04]\nsize = [0.04, 0.08, 0.04]\n\
         [solver]\nfree_surface = \"ghost_fluid\"\n[physics]\nsurface_tension = 0.07\n",
    ),
    (
        "emitter and sink",
        "[[emitter]]\nmin = [0.2, 0.1, 0.02]\nmax = [0.22, 0.12, 0.04]\nvelocity = [0.0, -0.5, 0.0]\n\
         [[sink]]\nmin = [0.3, 0.0, 0.0]\nmax = [0.32, 0.02, 0.08]\n",
    ),
];

const RING_SLOTS: usize = 3;

#[test]
fn device_estimate_is_within_ten_percent_of_the_buffers_created() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let limits = device.limits();
    for (name, extra) in EXTRAS {
        let text = format!("{BASE}{extra}");
        let scene = surge_core::parse_scene(&text, Path::new("memory.toml"), None)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let before = alloc::created_bytes();
        let sim = GpuSimulation::new(device, queue, &scene).expect("simulation");
        let ring = FrameRing::new(device, sim.particles(), RING_SLOTS);
        let created = alloc::created_bytes() - before;
        // The capacity the simulation allocated for: the seeded particles, or with emitters
        // the CPU backend's capacity (what the CLI's estimate bounds from above).
        let capacity: u64 = sim.particles().iter().map(|c| u64::from(c.count)).sum();
        let estimate = memory::device_estimate(&scene, capacity, &limits, RING_SLOTS);
        let total = estimate.total();
        let ratio = total as f64 / created as f64;
        eprintln!(
            "{name}: {capacity} particles, estimate {total} B, created {created} B, ratio {ratio:.4}\n  {}",
            estimate.describe()
        );
        assert!(
            (0.9..=1.1).contains(&ratio),
            "{name}: estimate {total} B vs {created} B created ({})",
            estimate.describe()
        );
        // The scene's own capacity bound (what the CLI passes before seeding) is at least that.
        assert!(scene.max_particles() >= capacity, "{name}");
        drop((ring, sim));
    }
}
