//! Filling the uniform block from a scene.

use surge_core::gpu::{
    GpuParams, KERNEL_LINEAR, KERNEL_QUADRATIC, TRANSFER_APIC, TRANSFER_FLIP, TRANSFER_PIC,
};
use surge_core::{Grid, Kernel, Scene, Transfer};

/// The parameter block of `scene` on `grid` for `particles` live particles and a substep of `dt` s.
pub fn gpu_params(scene: &Scene, grid: &Grid, particles: u32, dt: f32) -> GpuParams {
    let [nx, ny, nz] = grid.dims.map(|d| d as u32);
    let fc = [0, 1, 2].map(|a| grid.face_count(a) as u32);
    let g = scene.physics.gravity.map(|x| x as f32);
    GpuParams {
        dims: [nx, ny, nz, nx * ny * nz],
        face_counts: [fc[0], fc[1], fc[2], fc[0] + fc[1] + fc[2]],
        gravity_dt: [g[0], g[1], g[2], dt],
        dx: grid.dx,
        inv_dx: 1.0 / grid.dx,
        flip_ratio: if scene.solver.transfer == Transfer::Flip {
            scene.solver.flip_ratio as f32
        } else {
            0.0
        },
        density: scene.physics.density as f32,
        particle_count: particles,
        kernel: match scene.solver.kernel {
            Kernel::Linear => KERNEL_LINEAR,
            Kernel::Quadratic => KERNEL_QUADRATIC,
        },
        transfer: match scene.solver.transfer {
            Transfer::Pic => TRANSFER_PIC,
            Transfer::Flip => TRANSFER_FLIP,
            Transfer::Apic => TRANSFER_APIC,
        },
        // Set per frame from Δt by the simulation (`GpuSimulation::begin_frame`); 0: no bound.
        runaway_speed: 0.0,
    }
}
