//! Pass 11: extrapolate known face velocities into unknown faces, layer by layer in Jacobi order
//! (`shaders/extrapolate.wgsl`; CPU twin `surge_cpu::extrapolate::extrapolate_velocity`).

use crate::buffers::{FieldBuffers, ScratchBuffers};
use crate::kernel::{Binding, ComputeKernel};
use crate::timestamps::Encoder;
use crate::pass_module;

/// The one bind group layout of every entry point of `extrapolate.wgsl`, in `@binding` order:
/// params, source velocity and flags (read), destination velocity and flags (written).
pub(crate) const BINDINGS: [Binding; 5] = [
    Binding::Uniform,
    Binding::ReadOnly,
    Binding::ReadOnly,
    Binding::ReadWrite,
    Binding::ReadWrite,
];

/// Pipelines of the extrapolation pass.
#[derive(Debug)]
pub struct ExtrapolatePass {
    layer: ComputeKernel,
    last_layer: ComputeKernel,
    zero_unknown: ComputeKernel,
}

/// The two ping-pong bind groups (built once) and the buffers the final copy needs.
#[derive(Debug)]
pub struct ExtrapolateBindings {
    /// Reads the field's velocity/valid, writes the scratch pair.
    forward: wgpu::BindGroup,
    /// Reads the scratch pair, writes the field's velocity/valid.
    backward: wgpu::BindGroup,
    field_velocity: wgpu::Buffer,
    field_valid: wgpu::Buffer,
    scratch_values: wgpu::Buffer,
    scratch_valid: wgpu::Buffer,
}

impl ExtrapolatePass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = pass_module!(device, "extrapolate");
        let kernel = |entry| ComputeKernel::new(device, &module, "extrapolate", entry, &BINDINGS);
        Self {
            layer: kernel("layer"),
            last_layer: kernel("last_layer"),
            zero_unknown: kernel("zero_unknown"),
        }
    }

    /// Binds params, `field.velocity`/`field.valid` (read and written: the result lands there) and
    /// the ping-pong pair `scratch.extrapolate_values`/`scratch.extrapolate_valid` (overwritten).
    /// The entry points share one layout (group-equivalent in WebGPU's terms), so two bind groups
    /// serve them all.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: &wgpu::Buffer,
        field: &FieldBuffers,
        scratch: &ScratchBuffers,
    ) -> ExtrapolateBindings {
        let (fv, fo) = (&field.velocity, &field.valid);
        let (sv, so) = (&scratch.extrapolate_values, &scratch.extrapolate_valid);
        ExtrapolateBindings {
            forward: self.layer.bind(device, &[params, fv, fo, sv, so]),
            backward: self.layer.bind(device, &[params, sv, so, fv, fo]),
            field_velocity: fv.clone(),
            field_valid: fo.clone(),
            scratch_values: sv.clone(),
            scratch_valid: so.clone(),
        }
    }

    /// Records `layers` layers over `faces` faces (u + v + w; the host uses ceil(cfl) + 2): each
    /// unknown face with a known neighbour in its own lattice takes their average and becomes known,
    /// each layer reading the previous one; then faces still unknown get velocity 0. The result is
    /// in `field.velocity`/`field.valid`. All layers run: the CPU twin stops early once a layer
    /// changes nothing, which gives the same result.
    pub fn record(
        &self,
        encoder: &mut impl Encoder,
        bindings: &ExtrapolateBindings,
        faces: u32,
        layers: u32,
    ) {
        if faces == 0 {
            return;
        }
        let encoder = &mut encoder.timed();
        let b = bindings;
        // Both ping-pong pairs hold one u32/f32 word per face.
        let bytes = u64::from(faces) * 4;
        if layers == 0 {
            // Only the zeroing, which cannot run in place: copy out, then zero back in.
            encoder.copy_buffer_to_buffer(&b.field_velocity, 0, &b.scratch_values, 0, bytes);
            encoder.copy_buffer_to_buffer(&b.field_valid, 0, &b.scratch_valid, 0, bytes);
            self.zero_unknown.record(encoder, &b.backward, faces);
            return;
        }
        for l in 0..layers {
            // Even layers read the field and write scratch; odd layers the reverse.
            let bind_group = if l % 2 == 0 { &b.forward } else { &b.backward };
            let kernel = if l + 1 == layers {
                &self.last_layer
            } else {
                &self.layer
            };
            kernel.record(encoder, bind_group, faces);
        }
        if layers % 2 == 1 {
            // The last layer wrote scratch.
            encoder.copy_buffer_to_buffer(&b.scratch_values, 0, &b.field_velocity, 0, bytes);
            encoder.copy_buffer_to_buffer(&b.scratch_valid, 0, &b.field_valid, 0, bytes);
        }
    }
}
