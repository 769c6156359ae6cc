//! Scenes split into particle chunks: on a device whose `max_storage_buffer_binding_size`
//! is lowered to 64 KiB, a small dam break needs several chunks and runs; its particles stay within
//! a stated tolerance of the same run on the adapter's own limits (one chunk), and frames leave the
//! GPU through a staging ring split across buffers.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_chunks -- --nocapture`.

use surge_core::{FluidBox, Kernel, Scene, Transfer};
use surge_gpu::buffers::Sizes;
use surge_gpu::readback::FrameRing;
use surge_gpu::testing::{test_context, test_context_with_buffer_limits};
use surge_gpu::{GpuContext, GpuSimulation};

/// The lowered `max_storage_buffer_binding_size`: 4096 particles a chunk without APIC, 1280 with.
const BINDING: u64 = 64 << 10;
/// The lowered `max_buffer_size`. It cannot go down to 64 KiB: the frame block the host reads once
/// a frame (`MAX_SUBSTEPS_PER_FRAME` = 10 000 rows of 32 bytes, 313 KiB) is one buffer.
const MAX_BUFFER: u64 = 384 << 10;

/// A dam break on 32 × 16 × 8 cells of 2 cm (13 184 faces: the face buffers fit 64 KiB) with a
/// 15 × 14 × 8-cell column: 13 440 particles, 3 full chunks and 1152 without APIC, 10 and 640 with.
fn scene(transfer: Transfer, kernel: Kernel) -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.64, 0.32, 0.16];
    s.domain.cell_size = 0.02;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.30, 0.28, 0.16],
    }];
    s.solver.transfer = transfer;
    s.solver.kernel = kernel;
    s
}

fn lowered() -> Option<GpuContext> {
    test_context_with_buffer_limits(BINDING, MAX_BUFFER)
}

/// The lowered device really has the lowered limits, and refuses a buffer beyond them.
#[test]
fn the_lowered_device_has_the_lowered_limits() {
    let Some(ctx) = lowered() else { return };
    let limits = ctx.device.limits();
    assert_eq!(limits.max_storage_buffer_binding_size, BINDING);
    assert_eq!(limits.max_buffer_size, MAX_BUFFER);
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let _too_big = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("too big"),
        size: MAX_BUFFER + 16,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let error = pollster::block_on(scope.pop());
    assert!(
        error.is_some(),
        "a buffer beyond max_buffer_size was accepted"
    );
}

/// Two frames of the dam break with a lowered binding limit (several chunks) and with the adapter's
/// limits (one chunk), for FLIP and APIC with both kernels.
///
/// Tolerance: velocities within 1e-4 m/s and positions within 1e-5 m of the one-chunk run
/// (measured on lavapipe: 7e-7 m/s and 6e-8 m). The two runs differ only in the order P2G adds each
/// face's terms (chunk by chunk: ~5e-7 m/s on the faces, see `gpu_particles.rs`); the pressure
/// solve stops at a relative residual of 1e-5, so on another adapter those roundings may come out
/// of it as differences up to the tolerance times the velocity scale (1e-5 × 1.3 m/s per substep,
/// 7 substeps: ~1e-4 m/s), and positions move by that times Δt (~8 ms a substep: ~1e-5 m in all).
/// Any indexing error (a particle read from the wrong chunk, a chunk skipped or added twice in
/// P2G) moves particles by centimetres and m/s instead.
#[test]
fn chunked_dam_break_matches_one_chunk() {
    let Some(full) = test_context() else { return };
    let Some(small) = lowered() else { return };
    let cases = [
        (Transfer::Flip, Kernel::Linear),
        (Transfer::Flip, Kernel::Quadratic),
        (Transfer::Apic, Kernel::Linear),
        (Transfer::Apic, Kernel::Quadratic),
    ];
    for (transfer, kernel) in cases {
        let case = format!("{transfer:?} {kernel:?}");
        let scene = scene(transfer, kernel);
        let mut one = GpuSimulation::new(&full.device, &full.queue, &scene).expect("one chunk");
        let mut split = GpuSimulation::new(&small.device, &small.queue, &scene).expect("chunks");
        let n = one.particle_count();
        assert_eq!(n, 13_440, "{case}: particles");
        assert_eq!(split.particle_count(), n, "{case}: particle count");
        assert_eq!(
            one.particles().len(),
            1,
            "{case}: one chunk on the adapter's limits"
        );
        let chunks = split.particles();
        let (want, capacity) = if transfer == Transfer::Apic {
            (11, 1280)
        } else {
            (4, 4096)
        };
        assert_eq!(chunks.len(), want, "{case}: chunks");
        let last = chunks.last().expect("a chunk");
        assert_eq!(last.range().end, n, "{case}: chunks cover the particles");
        assert_ne!(last.count % 256, 0, "{case}: last chunk partial");
        for (c, chunk) in chunks.iter().enumerate() {
            assert_eq!(chunk.first, c as u32 * capacity, "{case}: chunk {c}");
            assert!(
                chunk.positions.size() <= BINDING,
                "{case}: chunk {c} buffer"
            );
            if transfer == Transfer::Apic {
                assert!(chunk.affine.size() <= BINDING, "{case}: chunk {c} affine");
            }
        }

        // The ring on the small device needs more than one staging buffer per frame.
        let mut ring = FrameRing::new(&small.device, split.particles(), 2);
        assert!(ring.staging_buffers() >= 2, "{case}: staging split");
        let (mut dx, mut dv) = (0.0f32, 0.0f32);
        for frame in 1..=2 {
            let a = one.frame(&full.device, &full.queue, None).expect("stable");
            let b = split
                .frame(&small.device, &small.queue, Some(&mut ring))
                .expect("stable in chunks");
            assert_eq!(a.particles, b.particles);
            let (xa, va) = one.read_particles(&full.device, &full.queue).expect("read");
            let (xb, vb) = split
                .read_particles(&small.device, &small.queue)
                .expect("read");
            assert_eq!(xb.len(), n as usize, "{case}: particles read back");
            let ringed = ring.finish(&small.device).expect("ring");
            assert_eq!(ringed.len(), 1, "{case}: one frame in the ring");
            assert_eq!(ringed[0].frame, frame);
            assert_eq!(
                ringed[0].positions, xb,
                "{case}: ring positions = read_particles"
            );
            assert_eq!(
                ringed[0].velocities, vb,
                "{case}: ring velocities = read_particles"
            );
            for p in 0..n as usize {
                dx = dx.max((xa[p] - xb[p]).abs().max_element());
                dv = dv.max((va[p] - vb[p]).abs().max_element());
            }
            let speed = va.iter().map(|v| v.length()).fold(0.0, f32::max);
            eprintln!(
                "{case} frame {frame}: {} substeps (one chunk) / {} (chunks), max speed {speed:.3} m/s, max |dx| {dx:e} m, max |dv| {dv:e} m/s",
                a.substeps, b.substeps
            );
            assert!(speed > 0.3, "{case}: the column collapses ({speed} m/s)");
        }
        assert!(dx <= 1e-5, "{case}: positions differ by {dx} m");
        assert!(dv <= 1e-4, "{case}: velocities differ by {dv} m/s");
    }
}

/// The chunk capacities on this device's own limits for the default scene and for 16M particles
/// (printed for the record); the default scene is one chunk and every chunk fits the limits.
#[test]
fn chunk_capacities_on_this_device() {
    let Some(ctx) = test_context() else { return };
    let limits = ctx.device.limits();
    let scene = Scene::dam_break();
    let grid = scene.grid();
    let n = surge_cpu::seed::seed_particles(&scene).len() as u64;
    for apic in [false, true] {
        let sizes = Sizes::new(&grid, n).with_affine(apic).with_limits(&limits);
        sizes.check(&limits).expect("the default scene fits");
        assert_eq!(sizes.chunk_count(), 1, "the default scene is one chunk");
        eprintln!(
            "default scene ({n} particles, apic {apic}): {} chunk(s) of {}",
            sizes.chunk_count(),
            sizes.chunk_capacity()
        );
        for big in [16_000_000, 1 << 24] {
            let sizes = Sizes::new(&grid, big)
                .with_affine(apic)
                .with_limits(&limits);
            let fits = sizes.chunk_capacity() * sizes.chunk_bytes_per_particle();
            assert!(
                fits <= limits
                    .max_storage_buffer_binding_size
                    .min(limits.max_buffer_size)
            );
            eprintln!(
                "{big} particles (apic {apic}): {} chunks of {} (last {}), check: {:?}",
                sizes.chunk_count(),
                sizes.chunk_capacity(),
                sizes.chunk_ranges().last().map_or(0, |r| r.end - r.start),
                sizes.check(&limits).map_err(|e| e.to_string())
            );
        }
    }
    eprintln!(
        "limits: max_storage_buffer_binding_size {} B, max_buffer_size {} B",
        limits.max_storage_buffer_binding_size, limits.max_buffer_size
    );
}
