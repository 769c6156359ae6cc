//! One compute pipeline with its bind group layout, declared once as a short list of bindings in
//! `@binding` order (no layout entries repeated by hand per pass), the 1D/2D dispatch every pass
//! uses, and the per-chunk bind groups and dispatches of the particle passes.

use std::sync::atomic::{AtomicU64, Ordering};

use surge_core::gpu::{ROW_GROUPS, WORKGROUP_SIZE};

use crate::buffers::ParticleChunk;
use crate::timestamps::Encoder;

static PIPELINES_CREATED: AtomicU64 = AtomicU64::new(0);

/// Compute pipelines this crate has created in this process so far (every pass, variant and scan
/// level, dropped ones included): tests read it to tell that simulations sharing
/// [`crate::Pipelines`] compile nothing of their own.
pub fn pipelines_created() -> u64 {
    PIPELINES_CREATED.load(Ordering::Relaxed)
}

/// Entry point `entry` of `module` as a compute pipeline on bind group `layout` (group 0), with the
/// pipeline-overridable `constants`: the one place the crate creates compute pipelines, counted by
/// [`pipelines_created`].
pub(crate) fn create_pipeline(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    module: &wgpu::ShaderModule,
    entry: &str,
    constants: &[(&str, f64)],
) -> wgpu::ComputePipeline {
    PIPELINES_CREATED.fetch_add(1, Ordering::Relaxed);
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&pipeline_layout),
        module,
        entry_point: Some(entry),
        compilation_options: wgpu::PipelineCompilationOptions {
            constants,
            ..Default::default()
        },
        cache: None,
    })
}

/// What a binding of group 0 holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Binding {
    /// `var<uniform>`.
    Uniform,
    /// `var<storage, read>`.
    ReadOnly,
    /// `var<storage, read_write>`.
    ReadWrite,
}

/// A particle pass's bind group for one chunk ([`ParticleChunk`]), with the chunk's particle count.
#[derive(Debug)]
pub struct ChunkBindGroup {
    /// The bind group.
    pub group: wgpu::BindGroup,
    /// Particles in the chunk (threads of a per-particle dispatch).
    pub count: u32,
}

/// A compute pipeline and the layout of its single bind group.
#[derive(Debug)]
pub struct ComputeKernel {
    /// Label, `surge.<pass>.<entry>`.
    pub label: String,
    /// The pipeline.
    pub pipeline: wgpu::ComputePipeline,
    /// Layout of bind group 0.
    pub layout: wgpu::BindGroupLayout,
}

impl ComputeKernel {
    /// Builds entry point `entry` of `module` with group 0 laid out as `bindings` (binding i = entry i).
    pub fn new(
        device: &wgpu::Device,
        module: &wgpu::ShaderModule,
        pass: &str,
        entry: &str,
        bindings: &[Binding],
    ) -> Self {
        let label = format!("surge.{pass}.{entry}");
        crate::limits::note_layout(bindings);
        let entries: Vec<wgpu::BindGroupLayoutEntry> = bindings
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupLayoutEntry {
                binding: i as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match b {
                        Binding::Uniform => wgpu::BufferBindingType::Uniform,
                        Binding::ReadOnly => wgpu::BufferBindingType::Storage { read_only: true },
                        Binding::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(&label),
            entries: &entries,
        });
        let pipeline = create_pipeline(device, &label, &layout, module, entry, &[]);
        Self {
            label,
            pipeline,
            layout,
        }
    }

    /// Entry point `entry` of `module` again, with the pipeline-overridable constants
    /// `constants` set, on this kernel's bind group layout: the bind groups made for this kernel
    /// serve the variant too.
    pub fn variant(
        &self,
        device: &wgpu::Device,
        module: &wgpu::ShaderModule,
        entry: &str,
        constants: &[(&str, f64)],
    ) -> Self {
        let label = format!("{}+{}", self.label, constants.len());
        let pipeline = create_pipeline(device, &label, &self.layout, module, entry, constants);
        Self {
            label,
            pipeline,
            layout: self.layout.clone(),
        }
    }

    /// Compiles the pass `pass` (file stem) from its WGSL `source`, composed as
    /// [`crate::shader::pass_source`] does, and builds its single entry point `main`: what every
    /// one-kernel pass needs.
    pub fn single(device: &wgpu::Device, pass: &str, source: &str, bindings: &[Binding]) -> Self {
        let module = crate::shader::compile_pass(device, pass, source);
        Self::new(device, &module, pass, "main", bindings)
    }

    /// A bind group with `buffers[i]` (whole) at binding i.
    pub fn bind(&self, device: &wgpu::Device, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry<'_>> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&self.label),
            layout: &self.layout,
            entries: &entries,
        })
    }

    /// One bind group per chunk: `buffers(chunk)` lists chunk `c`'s bindings in `@binding` order.
    pub fn bind_chunks<'a>(
        &self,
        device: &wgpu::Device,
        chunks: &'a [ParticleChunk],
        buffers: impl Fn(&'a ParticleChunk) -> Vec<&'a wgpu::Buffer>,
    ) -> Vec<ChunkBindGroup> {
        chunks
            .iter()
            .map(|chunk| ChunkBindGroup {
                group: self.bind(device, &buffers(chunk)),
                count: chunk.count,
            })
            .collect()
    }

    /// Records one labelled pass per chunk, each over the chunk's particles (with one chunk: the
    /// single dispatch of [`Self::record`]).
    pub fn record_chunks(&self, encoder: &mut impl Encoder, groups: &[ChunkBindGroup]) {
        for g in groups {
            self.record(encoder, &g.group, g.count);
        }
    }

    /// Dispatches enough workgroups for `threads` threads (1D, or rows of [`ROW_GROUPS`] workgroups
    /// beyond 65535 · 256); shaders bound-check `thread_index(gid) < n` themselves.
    pub fn dispatch(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        bind_group: &wgpu::BindGroup,
        threads: u32,
    ) {
        if threads == 0 {
            return;
        }
        let (x, y) = workgroups(threads);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Dispatches the workgroups that the (x, y, z) words at byte `offset` of `args` hold when the
    /// dispatch runs (an `INDIRECT` buffer a gate kernel writes: `passes::pressure`,
    /// `passes::viscosity`).
    pub fn dispatch_indirect(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        bind_group: &wgpu::BindGroup,
        args: &wgpu::Buffer,
        offset: u64,
    ) {
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bind_group, &[]);
        pass.dispatch_workgroups_indirect(args, offset);
    }

    /// Records this kernel as its own labelled compute pass (one pass per dispatch keeps wgpu's
    /// barriers between dependent dispatches explicit and gives per-pass labels to debuggers),
    /// with timestamps when `encoder` carries a [`crate::timestamps::PassTimer`].
    pub fn record(&self, encoder: &mut impl Encoder, bind_group: &wgpu::BindGroup, threads: u32) {
        let mut pass = encoder.compute_pass(&self.label);
        self.dispatch(&mut pass, bind_group, threads);
    }
}

/// Workgroup counts (x, y) covering `threads` threads.
pub fn workgroups(threads: u32) -> (u32, u32) {
    let groups = threads.div_ceil(WORKGROUP_SIZE);
    if groups <= 65535 {
        (groups, 1)
    } else {
        (ROW_GROUPS, groups.div_ceil(ROW_GROUPS))
    }
}
