//! Embedding Surge in a raw Vulkan application (ash): the app creates its own instance and
//! device, with what `surge_gpu::vulkan::device_requirements` lists, hands them to Surge
//! (`surge_gpu::vulkan::context_from_raw`), steps a few frames, then copies Surge's particle
//! positions out of Surge's own `VkBuffer`s with a `vkCmdCopyBuffer` of its own into a
//! host-visible buffer it allocated, and checks them against `GpuSimulation::read_particles`.
//!
//! The synchronisation it follows (the `surge_gpu::vulkan` module docs): Surge submits on the
//! app's queue; once `GpuSimulation::frame` has returned, the frame's writes are done, and the
//! app's copy, submitted afterwards on the same queue behind a barrier from compute writes to
//! transfer reads, sees them. The app waits for its copy (a fence) before the next Surge frame.
//!
//! `cargo run --release --example ash_embed -- [SCENE.toml] [FRAMES]` (default: a small dam
//! break, 20 frames). The test `tests/ash_embed.rs` runs it.

// The app's side of Vulkan is raw ash calls: `unsafe` is allowed in this module only.
#![allow(unsafe_code)]

use std::ffi::CStr;

use anyhow::{Context, bail, ensure};
use surge::core::Scene;
use surge::gpu::GpuSimulation;
use surge::gpu::vulkan::{self, DeviceRequirements, EnabledFeatures, RawDevice, RawVulkan};

use ash::vk;

/// The app's own Vulkan objects: instance, physical device, device and one compute queue.
pub struct App {
    /// The loader.
    pub entry: ash::Entry,
    /// The instance (Vulkan 1.3 at most, no extensions: headless).
    pub instance: ash::Instance,
    /// The instance's API version.
    pub api_version: u32,
    /// The physical device used.
    pub physical_device: vk::PhysicalDevice,
    /// The device.
    pub device: ash::Device,
    /// The extensions the device was created with.
    pub extensions: Vec<&'static CStr>,
    /// The features the device was created with.
    pub features: EnabledFeatures,
    /// A queue family with compute and transfer.
    pub queue_family: u32,
    /// Queue 0 of that family.
    pub queue: vk::Queue,
}

impl App {
    /// Creates the instance and, on the first physical device with a compute queue, a device with
    /// Surge's requirements as `adjust` changes them (a test leaves a feature out).
    pub fn new(adjust: impl FnOnce(&mut DeviceRequirements)) -> anyhow::Result<Self> {
        // SAFETY: loading the system's Vulkan loader; nothing else runs its initialisation.
        let entry = unsafe { ash::Entry::load() }.context("no Vulkan loader (libvulkan.so.1)")?;
        // SAFETY: a global Vulkan command with no arguments.
        let loader =
            unsafe { entry.try_enumerate_instance_version() }?.unwrap_or(vk::API_VERSION_1_0);
        let api_version = loader.min(vk::API_VERSION_1_3);
        let app_info = vk::ApplicationInfo::default()
            .application_name(c"surge ash_embed")
            .api_version(api_version);
        let info = vk::InstanceCreateInfo::default().application_info(&app_info);
        // SAFETY: a valid create info without extensions or layers.
        let instance = unsafe { entry.create_instance(&info, None) }?;
        // On failure `on_instance` destroys the instance.
        Self::on_instance(entry, instance, api_version, adjust)
    }

    fn on_instance(
        entry: ash::Entry,
        instance: ash::Instance,
        api_version: u32,
        adjust: impl FnOnce(&mut DeviceRequirements),
    ) -> anyhow::Result<Self> {
        let picked = (|| -> anyhow::Result<_> {
            // SAFETY: the instance is valid.
            let devices = unsafe { instance.enumerate_physical_devices() }?;
            for pd in devices {
                // SAFETY: `pd` was enumerated from this instance.
                let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
                if let Some(f) = families
                    .iter()
                    .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
                {
                    return Ok((pd, f as u32));
                }
            }
            bail!("no Vulkan physical device with a compute queue")
        })();
        let (physical_device, queue_family) = match picked {
            Ok(p) => p,
            Err(e) => {
                // SAFETY: nothing was created from the instance.
                unsafe { instance.destroy_instance(None) };
                return Err(e);
            }
        };
        let raw = RawVulkan {
            entry: &entry,
            instance: &instance,
            api_version,
            instance_extensions: &[],
            physical_device,
        };
        let mut requirements = match vulkan::device_requirements(&raw) {
            Ok(r) => r,
            Err(e) => {
                // SAFETY: nothing was created from the instance.
                unsafe { instance.destroy_instance(None) };
                return Err(e.into());
            }
        };
        adjust(&mut requirements);
        let names: Vec<_> = requirements.extensions.iter().map(|e| e.as_ptr()).collect();
        let priorities = [1.0];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family)
            .queue_priorities(&priorities)];
        let features = requirements.features;
        let mut timeline =
            vk::PhysicalDeviceTimelineSemaphoreFeatures::default().timeline_semaphore(true);
        let mut zero = vk::PhysicalDeviceZeroInitializeWorkgroupMemoryFeatures::default()
            .shader_zero_initialize_workgroup_memory(true);
        let mut robustness2 = vk::PhysicalDeviceRobustness2FeaturesEXT::default()
            .robust_buffer_access2(features.robust_buffer_access2)
            .robust_image_access2(features.robust_image_access2);
        let mut image_robustness = vk::PhysicalDeviceImageRobustnessFeatures::default()
            .robust_image_access(features.robust_image_access);
        let mut info = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .enabled_extension_names(&names)
            .enabled_features(&features.core);
        if features.timeline_semaphore {
            info = info.push_next(&mut timeline);
        }
        if features.zero_initialize_workgroup_memory {
            info = info.push_next(&mut zero);
        }
        if features.robust_buffer_access2 || features.robust_image_access2 {
            info = info.push_next(&mut robustness2);
        }
        if features.robust_image_access {
            info = info.push_next(&mut image_robustness);
        }
        // SAFETY: the physical device belongs to the instance; the extensions and features are
        // ones it reported (Surge's requirements list only those it has).
        let device = match unsafe { instance.create_device(physical_device, &info, None) } {
            Ok(d) => d,
            Err(e) => {
                // SAFETY: nothing else was created from the instance.
                unsafe { instance.destroy_instance(None) };
                return Err(e.into());
            }
        };
        // SAFETY: queue 0 of the family was created with the device.
        let queue = unsafe { device.get_device_queue(queue_family, 0) };
        Ok(Self {
            entry,
            instance,
            api_version,
            physical_device,
            device,
            extensions: requirements.extensions,
            features,
            queue_family,
            queue,
        })
    }

    /// What Surge is told about the instance.
    pub fn raw(&self) -> RawVulkan<'_> {
        RawVulkan {
            entry: &self.entry,
            instance: &self.instance,
            api_version: self.api_version,
            instance_extensions: &[],
            physical_device: self.physical_device,
        }
    }

    /// What Surge is told about the device.
    pub fn raw_device(&self) -> RawDevice<'_> {
        RawDevice {
            device: &self.device,
            extensions: &self.extensions,
            features: self.features,
            queue_family_index: self.queue_family,
            queue_index: 0,
        }
    }

    /// Surge's context on the app's instance and device, submitting on queue `queue_index` of the
    /// app's queue family (0, the queue the app created; a test names one that does not exist,
    /// which Surge refuses before wgpu is given the device).
    pub fn surge_context(
        &self,
        queue_index: u32,
    ) -> Result<surge::gpu::GpuContext, vulkan::VulkanError> {
        let device = RawDevice {
            queue_index,
            ..self.raw_device()
        };
        // SAFETY: the app created the instance and device with what `raw` and `device` declare
        // (Surge checks that the queue exists), and `Drop` destroys them only after the context
        // and every simulation on it are gone (the caller drops those first). Only this thread
        // submits to the queue.
        unsafe { vulkan::context_from_raw(&self.raw(), &device) }
    }

    /// A host-visible, host-coherent buffer of `size` bytes that transfers write into.
    fn host_buffer(&self, size: u64) -> anyhow::Result<(vk::Buffer, vk::DeviceMemory)> {
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(vk::BufferUsageFlags::TRANSFER_DST)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: a valid create info on the app's device.
        let buffer = unsafe { self.device.create_buffer(&info, None) }?;
        // SAFETY: `buffer` was just created on this device.
        let needs = unsafe { self.device.get_buffer_memory_requirements(buffer) };
        // SAFETY: the physical device belongs to the instance.
        let memory = unsafe {
            self.instance
                .get_physical_device_memory_properties(self.physical_device)
        };
        let wanted = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let Some(index) = (0..memory.memory_type_count).find(|&i| {
            needs.memory_type_bits & (1 << i) != 0
                && memory.memory_types[i as usize]
                    .property_flags
                    .contains(wanted)
        }) else {
            // SAFETY: the buffer is unused.
            unsafe { self.device.destroy_buffer(buffer, None) };
            bail!("no host-visible coherent memory type");
        };
        let alloc = vk::MemoryAllocateInfo::default()
            .allocation_size(needs.size)
            .memory_type_index(index);
        // SAFETY: a valid allocation of a type the buffer accepts; bound at offset 0.
        let memory = unsafe { self.device.allocate_memory(&alloc, None) }?;
        // SAFETY: as above.
        unsafe { self.device.bind_buffer_memory(buffer, memory, 0) }?;
        Ok((buffer, memory))
    }

    /// Copies `regions` (source buffer, source offset, bytes) one after the other into a new
    /// host buffer, on the app's queue after a barrier from Surge's compute writes, waits on a
    /// fence and returns the bytes.
    pub fn copy_to_host(&self, regions: &[(vk::Buffer, u64, u64)]) -> anyhow::Result<Vec<u8>> {
        let total: u64 = regions.iter().map(|r| r.2).sum();
        ensure!(total > 0, "nothing to copy");
        let (target, memory) = self.host_buffer(total)?;
        let pool_info = vk::CommandPoolCreateInfo::default().queue_family_index(self.queue_family);
        // SAFETY: valid create infos on the app's device; every object made here is destroyed
        // below, after the fence says the GPU is done with them.
        let bytes = unsafe {
            let pool = self.device.create_command_pool(&pool_info, None)?;
            let alloc = vk::CommandBufferAllocateInfo::default()
                .command_pool(pool)
                .level(vk::CommandBufferLevel::PRIMARY)
                .command_buffer_count(1);
            let cmd = self.device.allocate_command_buffers(&alloc)?[0];
            self.device.begin_command_buffer(
                cmd,
                &vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )?;
            // Surge's shader and transfer writes, made available and visible to this copy.
            let before = [vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE)
                .dst_access_mask(vk::AccessFlags::TRANSFER_READ)];
            self.device.cmd_pipeline_barrier(
                cmd,
                vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::TRANSFER,
                vk::PipelineStageFlags::TRANSFER,
                vk::DependencyFlags::empty(),
                &before,
                &[],
                &[],
            );
            let mut at = 0;
            for &(source, offset, size) in regions {
                let region = [vk::BufferCopy::default()
                    .src_offset(offset)
                    .dst_offset(at)
                    .size(size)];
                self.device.cmd_copy_buffer(cmd, source, target, &region);
                at += size;
            }
            // The copy, visible to the host's read after the fence.
            let after = [vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
                .dst_access_mask(vk::AccessFlags::HOST_READ)];
            self.device.cmd_pipeline_barrier(
                cmd,
                vk::PipelineStageFlags::TRANSFER,
                vk::PipelineStageFlags::HOST,
                vk::DependencyFlags::empty(),
                &after,
                &[],
                &[],
            );
            self.device.end_command_buffer(cmd)?;
            let fence = self
                .device
                .create_fence(&vk::FenceCreateInfo::default(), None)?;
            let cmds = [cmd];
            let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
            self.device.queue_submit(self.queue, &submit, fence)?;
            self.device.wait_for_fences(&[fence], true, u64::MAX)?;
            let ptr = self
                .device
                .map_memory(memory, 0, total, vk::MemoryMapFlags::empty())?;
            let bytes = std::slice::from_raw_parts(ptr.cast::<u8>(), total as usize).to_vec();
            self.device.unmap_memory(memory);
            self.device.destroy_fence(fence, None);
            self.device.destroy_command_pool(pool, None);
            self.device.destroy_buffer(target, None);
            self.device.free_memory(memory, None);
            bytes
        };
        Ok(bytes)
    }
}

impl Drop for App {
    fn drop(&mut self) {
        // SAFETY: everything Surge made on the device is gone (the app drops its simulation and
        // context first); nothing of the app's is still running once the device is idle.
        unsafe {
            let _ = self.device.device_wait_idle();
            self.device.destroy_device(None);
            self.instance.destroy_instance(None);
        }
    }
}

/// What a run found.
#[derive(Debug)]
pub struct Outcome {
    /// Live particles at the end.
    pub particles: u32,
    /// Particle chunks.
    pub chunks: usize,
    /// The last frame's statistics.
    pub last: surge::core::FrameStats,
}

/// The default scene: a dam break of 16 × 8 × 4 cells of 1 cm (1152 particles).
pub fn small_scene() -> Scene {
    surge::core::parse_scene(
        "[domain]\nsize = [0.16, 0.08, 0.04]\ncell_size = 0.01\n[time]\nfps = 30\nframes = 20\n\
         [[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.06, 0.06, 0.04]\n",
        std::path::Path::new("ash_embed.toml"),
        None,
    )
    .expect("the built-in scene parses")
}

/// Runs `frames` frames of `scene` on the app's own device, then checks that the app's copy of
/// Surge's position buffers, put in the original order with its copy of the ids buffer, holds
/// exactly the bytes `read_particles` returns (and w = 1 in every slot).
pub fn run(scene: &Scene, frames: u32) -> anyhow::Result<Outcome> {
    let app = App::new(|_| {})?;
    // Dropped (with `sim`) before `app`, which destroys the device.
    let context = app.surge_context(0)?;
    let (device, queue) = (&context.device, &context.queue);
    let mut sim = GpuSimulation::new(device, queue, scene)?;
    let mut last = sim.initial_stats();
    for _ in 0..frames {
        last = sim.frame(device, queue, None)?;
        ensure!(
            last.max_speed.is_finite(),
            "frame {}: non-finite speed",
            last.frame
        );
    }
    // Surge's frame has returned: its writes are done. The app's copy goes on the same queue.
    let chunks = vulkan::particle_buffers(&sim).context("not a Vulkan device")?;
    let ids = vulkan::ids_buffer(&sim).context("not a Vulkan device")?;
    let n = sim.particle_count();
    let mut regions = Vec::new();
    for c in &chunks {
        let live = n.saturating_sub(c.first).min(c.count);
        if live > 0 {
            let p = c.positions;
            regions.push((p.buffer, p.offset, u64::from(live) * p.stride));
        }
    }
    regions.push((ids.buffer, ids.offset, u64::from(n) * ids.stride));
    let bytes = app.copy_to_host(&regions)?;
    let (slots, id_bytes) = bytes.split_at(n as usize * 16);
    let word = |b: &[u8]| u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let mut copied = vec![[0u32; 3]; n as usize];
    for (slot, (x, id)) in slots.chunks(16).zip(id_bytes.chunks(4)).enumerate() {
        let id = word(id) as usize;
        ensure!(id < copied.len(), "slot {slot} names particle {id} of {n}");
        ensure!(
            f32::from_bits(word(&x[12..])) == 1.0,
            "slot {slot}: w is not 1"
        );
        copied[id] = [word(x), word(&x[4..]), word(&x[8..])];
    }
    let (positions, _) = sim.read_particles(device, queue)?;
    ensure!(positions.len() == copied.len(), "particle counts differ");
    for (i, (p, c)) in positions.iter().zip(&copied).enumerate() {
        let read = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        ensure!(
            read == *c,
            "particle {i}: the app's copy {c:?} differs from read_particles {read:?}"
        );
    }
    let chunks = chunks.len();
    drop(sim);
    drop(context);
    Ok(Outcome {
        particles: n,
        chunks,
        last,
    })
}

#[allow(
    dead_code,
    reason = "the test includes this file as a module and calls `run` itself"
)]
fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let scene = match args.next() {
        Some(path) => surge::core::load_scene(std::path::Path::new(&path), None)?,
        None => small_scene(),
    };
    let frames = match args.next() {
        Some(f) => f.parse().context("FRAMES must be a number")?,
        None => 20,
    };
    let out = run(&scene, frames)?;
    println!(
        "{} particles in {} chunk(s) after {frames} frames: the app's vkCmdCopyBuffer of Surge's \
         positions equals read_particles",
        out.particles, out.chunks
    );
    Ok(())
}
