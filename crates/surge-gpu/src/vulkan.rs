//! Surge on a Vulkan device it did not create: an app that owns a `VkInstance`, `VkDevice` and
//! queue (a renderer written with ash, or in C through `surge-capi`) hands them to
//! [`context_from_raw`], which wraps them with wgpu's hal interop into a [`GpuContext`] that
//! every [`crate::GpuSimulation`] call takes as it takes any wgpu device. The particles stay in
//! Surge's buffers; [`particle_buffers`] gives their raw `VkBuffer` handles for the app's own
//! copies, vertex input or descriptor sets.
//!
//! # Creating the device
//! wgpu compiles its shaders for the Vulkan features it believes the device has, so the app
//! creates its device with what [`device_requirements`] lists for its physical device: the device
//! extensions, the core `VkPhysicalDeviceFeatures` and the features of the `pNext` chain wgpu
//! relies on where the device has them (`timelineSemaphore`, `shaderZeroInitializeWorkgroupMemory`,
//! `robustBufferAccess2`, `robustImageAccess2`, `robustImageAccess`), on an instance of Vulkan 1.1
//! or newer. It then tells [`context_from_raw`] what it enabled
//! ([`RawVulkan`]); a device short of a requirement, or of Surge's limits (the physical device's,
//! checked against what every Surge pass needs, see [`crate::required_limits`]), is refused with
//! a [`VulkanError`] naming what is missing, before wgpu touches it. Vulkan cannot be asked which
//! features a device was created with: what the app declares is trusted.
//!
//! # Ownership
//! Surge never destroys the app's instance or device. The app keeps them alive until every
//! [`crate::GpuSimulation`] made on the context and the [`GpuContext`] itself are dropped; wgpu
//! waits for its own work to finish when the context is dropped.
//!
//! # Synchronisation
//! - **The queue.** Surge submits its work on the queue the app named (`queue_family_index`,
//!   `queue_index`), through wgpu, from the thread that calls [`crate::GpuSimulation`]'s methods.
//!   Vulkan requires that no two threads submit to one `VkQueue` at once: the app must not call
//!   `vkQueueSubmit` (or present) on that queue from another thread while a Surge call runs.
//! - **Visibility.** Surge's writes to the particle buffers are complete when a frame call
//!   ([`crate::GpuSimulation::frame`], [`crate::GpuSimulation::finish_frame`] or
//!   [`crate::GpuSimulation::poll_frame`] returning the frame) has returned: those wait for the
//!   frame's submission. Work the app submits afterwards on the same queue is ordered after
//!   Surge's in submission order; it still needs a pipeline barrier (or the implicit one of a
//!   queue submission) from `VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT`/`VK_ACCESS_SHADER_WRITE_BIT` to
//!   its own stage and access, as for any earlier submission. Work on another queue waits with a
//!   semaphore or fence of the app's, or runs after `device.poll(wgpu::PollType::wait…)` returned.
//! - **What the app must not do.** It must not free, write, or bind the buffers for writing;
//!   reading them (copies, vertex and storage reads) between Surge's frames is the intended use.
//!   The app's reads must have finished before it calls the next Surge frame, which overwrites the
//!   buffers: wait on the app's own fence, or submit the reads on the same queue before the call.
//! - **Lifetime.** The handles stay valid for the life of the simulation (the buffers are never
//!   reallocated); they dangle once it is dropped.
//!
//! # Speed
//! wgpu 30 gives a device wrapped from raw handles its default instance flags, whatever
//! [`crate::instance_flags`] says: `VALIDATION_INDIRECT_CALL` stays on, and wgpu puts a validation
//! dispatch of its own before every indirect dispatch of the pressure solve. Results are the
//! same; frames are slower (about 20 times on lavapipe: a 1152-particle dam break ran 20 frames in
//! 6.8 s on a device of Surge's own, 144 s with the flag set). wgpu offers no way to clear the
//! flag on such a device.

#![allow(unsafe_code)]

use std::ffi::CStr;

/// The ash version Surge links (wgpu-hal's), for apps that want the very same types.
pub use ash;

use ash::vk;
use wgpu::hal;
use wgpu::hal::api::Vulkan;

use crate::{GpuContext, GpuError, GpuSimulation};

/// The lowest Vulkan version Surge runs on: 1.1 (wgpu's Vulkan backend relies on its promoted
/// `vkGetPhysicalDeviceProperties2`, maintenance1 and storage buffer storage class).
pub const MIN_API_VERSION: u32 = vk::API_VERSION_1_1;

/// Why an app's Vulkan device cannot carry Surge.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VulkanError {
    /// The instance or physical device is older than [`MIN_API_VERSION`].
    #[error("Surge needs Vulkan {need} but the {what} is Vulkan {have}")]
    ApiVersion {
        /// `instance` or `physical device`.
        what: &'static str,
        /// The version needed, `major.minor`.
        need: String,
        /// The version it has, `major.minor`.
        have: String,
    },
    /// A device extension Surge (wgpu) needs was not enabled on the device.
    #[error("the device was created without the extension {0}, which Surge needs")]
    MissingExtension(String),
    /// A Vulkan feature Surge (wgpu) needs was not enabled on the device.
    #[error("the device was created without the Vulkan feature {0}, which Surge needs")]
    MissingFeature(&'static str),
    /// The physical device's limits fall short of what Surge's passes need (a wgpu limit).
    #[error("Surge needs {need} but the device allows {limit} ({what})")]
    Limit {
        /// Which limit (wgpu's name of it).
        what: &'static str,
        /// Surge's need.
        need: String,
        /// The device's limit.
        limit: String,
    },
    /// The queue named does not exist on the physical device.
    #[error("the physical device has no queue {queue_index} in family {family_index}")]
    NoQueue {
        /// The queue family asked for.
        family_index: u32,
        /// The queue within it.
        queue_index: u32,
    },
    /// The queue family cannot run compute work.
    #[error("queue family {0} has no VK_QUEUE_COMPUTE_BIT")]
    NotCompute(u32),
    /// wgpu's Vulkan backend cannot use the physical device (it reports no adapter for it).
    #[error("wgpu's Vulkan backend cannot use this physical device")]
    Unusable,
    /// A Vulkan call Surge made to inspect the device failed.
    #[error("{call} failed: {result}")]
    Call {
        /// The Vulkan function.
        call: &'static str,
        /// Its result code.
        result: vk::Result,
    },
    /// wgpu refused the handles.
    #[error("wgpu cannot wrap the device: {0}")]
    Wgpu(String),
}

impl From<GpuError> for VulkanError {
    fn from(e: GpuError) -> Self {
        match e {
            GpuError::Limit { what, need, limit } => Self::Limit { what, need, limit },
            other => Self::Wgpu(other.to_string()),
        }
    }
}

/// What Surge needs the app's device to be created with (see the module docs).
#[derive(Clone, Debug)]
pub struct DeviceRequirements {
    /// Device extensions to enable (`VK_KHR_swapchain` among them where the device has it: wgpu
    /// asks for it on every device).
    pub extensions: Vec<&'static CStr>,
    /// The features to enable: the core ones in `VkDeviceCreateInfo::pEnabledFeatures`, the
    /// others in its `pNext` chain (each in its own structure) where they are `true`.
    pub features: EnabledFeatures,
}

/// The Vulkan features a device was created with, as far as Surge cares.
#[derive(Clone, Copy, Debug, Default)]
pub struct EnabledFeatures {
    /// `VkDeviceCreateInfo::pEnabledFeatures` (or `VkPhysicalDeviceFeatures2::features`).
    pub core: vk::PhysicalDeviceFeatures,
    /// `VkPhysicalDeviceTimelineSemaphoreFeatures::timelineSemaphore` (Vulkan 1.2).
    pub timeline_semaphore: bool,
    /// `VkPhysicalDeviceZeroInitializeWorkgroupMemoryFeatures::shaderZeroInitializeWorkgroupMemory`
    /// (Vulkan 1.3).
    pub zero_initialize_workgroup_memory: bool,
    /// `VkPhysicalDeviceRobustness2FeaturesEXT::robustBufferAccess2` (`VK_EXT_robustness2`).
    pub robust_buffer_access2: bool,
    /// `VkPhysicalDeviceRobustness2FeaturesEXT::robustImageAccess2` (`VK_EXT_robustness2`).
    pub robust_image_access2: bool,
    /// `VkPhysicalDeviceImageRobustnessFeatures::robustImageAccess` (Vulkan 1.3).
    pub robust_image_access: bool,
}

/// The app's Vulkan objects, borrowed for [`device_requirements`] and [`context_from_raw`].
#[derive(Clone, Copy)]
pub struct RawVulkan<'a> {
    /// The loader the instance was created with.
    pub entry: &'a ash::Entry,
    /// The instance.
    pub instance: &'a ash::Instance,
    /// `VkApplicationInfo::apiVersion` the instance was created with.
    pub api_version: u32,
    /// The instance extensions the app enabled.
    pub instance_extensions: &'a [&'a CStr],
    /// The physical device the device was created on.
    pub physical_device: vk::PhysicalDevice,
}

/// The app's device, for [`context_from_raw`].
#[derive(Clone, Copy)]
pub struct RawDevice<'a> {
    /// The device.
    pub device: &'a ash::Device,
    /// The device extensions it was created with.
    pub extensions: &'a [&'a CStr],
    /// The features it was created with.
    pub features: EnabledFeatures,
    /// The queue family of the queue Surge submits on.
    pub queue_family_index: u32,
    /// The queue's index in its family.
    pub queue_index: u32,
}

/// Whether every feature `need` asks for is on in `have`; else the first missing one's name.
fn missing_core_feature(
    need: &vk::PhysicalDeviceFeatures,
    have: &vk::PhysicalDeviceFeatures,
) -> Option<&'static str> {
    macro_rules! check {
        ($($field:ident => $name:literal),* $(,)?) => {
            $(
                if need.$field != vk::FALSE && have.$field == vk::FALSE {
                    return Some($name);
                }
            )*
        };
    }
    check!(
        robust_buffer_access => "robustBufferAccess",
        full_draw_index_uint32 => "fullDrawIndexUint32",
        image_cube_array => "imageCubeArray",
        independent_blend => "independentBlend",
        geometry_shader => "geometryShader",
        sample_rate_shading => "sampleRateShading",
        dual_src_blend => "dualSrcBlend",
        multi_draw_indirect => "multiDrawIndirect",
        draw_indirect_first_instance => "drawIndirectFirstInstance",
        depth_clamp => "depthClamp",
        fill_mode_non_solid => "fillModeNonSolid",
        sampler_anisotropy => "samplerAnisotropy",
        texture_compression_etc2 => "textureCompressionETC2",
        texture_compression_astc_ldr => "textureCompressionASTC_LDR",
        texture_compression_bc => "textureCompressionBC",
        pipeline_statistics_query => "pipelineStatisticsQuery",
        vertex_pipeline_stores_and_atomics => "vertexPipelineStoresAndAtomics",
        fragment_stores_and_atomics => "fragmentStoresAndAtomics",
        shader_uniform_buffer_array_dynamic_indexing => "shaderUniformBufferArrayDynamicIndexing",
        shader_sampled_image_array_dynamic_indexing => "shaderSampledImageArrayDynamicIndexing",
        shader_storage_buffer_array_dynamic_indexing => "shaderStorageBufferArrayDynamicIndexing",
        shader_clip_distance => "shaderClipDistance",
        shader_float64 => "shaderFloat64",
        shader_int64 => "shaderInt64",
        shader_int16 => "shaderInt16",
    );
    None
}

fn version(v: u32) -> String {
    format!("{}.{}", vk::api_version_major(v), vk::api_version_minor(v))
}

/// A wgpu-hal instance on the app's `VkInstance`, which wgpu will not destroy.
fn hal_instance(raw: &RawVulkan<'_>) -> Result<hal::vulkan::Instance, VulkanError> {
    if raw.api_version < MIN_API_VERSION {
        return Err(VulkanError::ApiVersion {
            what: "instance",
            need: version(MIN_API_VERSION),
            have: version(raw.api_version),
        });
    }
    let flags = crate::instance_flags(wgpu::InstanceFlags::from_build_config().with_env());
    // wgpu uses the instance extensions of its own list that the app enabled (their names must be
    // `'static`, and wgpu's are).
    let desired = hal::vulkan::Instance::desired_extensions(raw.entry, raw.api_version, flags)
        .map_err(|e| VulkanError::Wgpu(e.to_string()))?;
    let extensions = desired
        .into_iter()
        .filter(|d| raw.instance_extensions.contains(d))
        .collect();
    // SAFETY: the instance was created from `entry` with `api_version` and these extensions (a
    // subset of the ones the app enabled; the debug-utils messenger is not created, so none
    // beyond). The drop callback makes wgpu leave the instance alone when it drops it: the app,
    // which created it, destroys it after Surge's objects are gone (module docs, "Ownership").
    unsafe {
        hal::vulkan::Instance::from_raw(
            raw.entry.clone(),
            raw.instance.clone(),
            raw.api_version,
            0,
            None,
            extensions,
            flags,
            wgpu::MemoryBudgetThresholds::default(),
            false,
            Some(Box::new(|| {})),
        )
    }
    .map_err(|e| VulkanError::Wgpu(e.to_string()))
}

/// What [`device_requirements`] works out, with the wgpu objects the check goes on with.
struct Inspected {
    instance: wgpu::Instance,
    adapter: wgpu::Adapter,
    requirements: DeviceRequirements,
}

fn inspect(raw: &RawVulkan<'_>) -> Result<Inspected, VulkanError> {
    let instance = hal_instance(raw)?;
    // SAFETY: `physical_device` was enumerated from this instance (the caller's contract).
    let properties = unsafe {
        raw.instance
            .get_physical_device_properties(raw.physical_device)
    };
    let device_version = properties.api_version;
    if device_version < MIN_API_VERSION {
        return Err(VulkanError::ApiVersion {
            what: "physical device",
            need: version(MIN_API_VERSION),
            have: version(device_version),
        });
    }
    let exposed = instance
        .expose_adapter(raw.physical_device)
        .ok_or(VulkanError::Unusable)?;
    // SAFETY: the hal instance is a valid instance of the Vulkan backend, built above.
    let instance = unsafe { wgpu::Instance::from_hal::<Vulkan>(instance) };
    // SAFETY: `exposed` comes from this instance's hal instance.
    let adapter = unsafe { instance.create_adapter_from_hal::<Vulkan>(exposed) };
    let features = crate::required_features();
    let (extensions, core) = {
        // SAFETY: the guard is only read and dropped here; nothing is destroyed through it.
        let hal_adapter = unsafe { adapter.as_hal::<Vulkan>() }.ok_or(VulkanError::Unusable)?;
        let extensions = hal_adapter.required_device_extensions(features);
        let core = hal_adapter
            .physical_device_features(&extensions, features)
            .get_core();
        (extensions, core)
    };
    // The features of the pNext chain that wgpu uses wherever the physical device has them:
    // timeline semaphores (its fences), zero-initialised workgroup memory (its shaders then leave
    // out their own zeroing, which Surge's scans rely on) and robust buffer and image access
    // (its shaders then leave out their own bounds checks).
    let mut timeline = vk::PhysicalDeviceTimelineSemaphoreFeatures::default();
    let mut zero = vk::PhysicalDeviceZeroInitializeWorkgroupMemoryFeatures::default();
    let mut robustness2 = vk::PhysicalDeviceRobustness2FeaturesEXT::default();
    let mut image_robustness = vk::PhysicalDeviceImageRobustnessFeatures::default();
    let has_timeline = device_version >= vk::API_VERSION_1_2
        || extensions.contains(&ash::khr::timeline_semaphore::NAME);
    let has_zero = device_version >= vk::API_VERSION_1_3
        || extensions.contains(&ash::khr::zero_initialize_workgroup_memory::NAME);
    let has_robustness2 = extensions.contains(&ash::ext::robustness2::NAME);
    let has_image_robustness = device_version >= vk::API_VERSION_1_3
        || extensions.contains(&ash::ext::image_robustness::NAME);
    {
        let mut features2 = vk::PhysicalDeviceFeatures2::default();
        if has_timeline {
            features2 = features2.push_next(&mut timeline);
        }
        if has_zero {
            features2 = features2.push_next(&mut zero);
        }
        if has_robustness2 {
            features2 = features2.push_next(&mut robustness2);
        }
        if has_image_robustness {
            features2 = features2.push_next(&mut image_robustness);
        }
        // SAFETY: Vulkan 1.1 (checked above) has vkGetPhysicalDeviceFeatures2; the chain holds
        // structures of the device's version or of extensions it supports.
        unsafe {
            raw.instance
                .get_physical_device_features2(raw.physical_device, &mut features2)
        };
    }
    let requirements = DeviceRequirements {
        extensions,
        features: EnabledFeatures {
            core,
            timeline_semaphore: has_timeline && timeline.timeline_semaphore == vk::TRUE,
            zero_initialize_workgroup_memory: has_zero
                && zero.shader_zero_initialize_workgroup_memory == vk::TRUE,
            robust_buffer_access2: has_robustness2 && robustness2.robust_buffer_access2 == vk::TRUE,
            robust_image_access2: has_robustness2 && robustness2.robust_image_access2 == vk::TRUE,
            robust_image_access: has_image_robustness
                && image_robustness.robust_image_access == vk::TRUE,
        },
    };
    Ok(Inspected {
        instance,
        adapter,
        requirements,
    })
}

/// What the app's device must be created with on `raw.physical_device` for Surge (see the module
/// docs). Errors for an instance or physical device older than [`MIN_API_VERSION`], or one wgpu
/// cannot use.
pub fn device_requirements(raw: &RawVulkan<'_>) -> Result<DeviceRequirements, VulkanError> {
    inspect(raw).map(|i| i.requirements)
}

/// Checks a device against Surge's requirements: every required extension and feature enabled
/// (`device`), and the physical device's `limits` and wgpu `features` enough for every Surge pass
/// ([`crate::required_limits`]). The first shortfall, named.
pub fn check_device(
    requirements: &DeviceRequirements,
    extensions: &[&CStr],
    features: &EnabledFeatures,
    limits: &wgpu::Limits,
    wgpu_features: wgpu::Features,
) -> Result<(), VulkanError> {
    if let Some(missing) = requirements
        .extensions
        .iter()
        .find(|e| !extensions.contains(e))
    {
        return Err(VulkanError::MissingExtension(
            missing.to_string_lossy().into_owned(),
        ));
    }
    let need = &requirements.features;
    if let Some(name) = missing_core_feature(&need.core, &features.core) {
        return Err(VulkanError::MissingFeature(name));
    }
    let chained = [
        (
            need.timeline_semaphore,
            features.timeline_semaphore,
            "timelineSemaphore",
        ),
        (
            need.zero_initialize_workgroup_memory,
            features.zero_initialize_workgroup_memory,
            "shaderZeroInitializeWorkgroupMemory",
        ),
        (
            need.robust_buffer_access2,
            features.robust_buffer_access2,
            "robustBufferAccess2",
        ),
        (
            need.robust_image_access2,
            features.robust_image_access2,
            "robustImageAccess2",
        ),
        (
            need.robust_image_access,
            features.robust_image_access,
            "robustImageAccess",
        ),
    ];
    if let Some((_, _, name)) = chained.iter().find(|(need, have, _)| *need && !*have) {
        return Err(VulkanError::MissingFeature(name));
    }
    crate::limits::check_all(limits, wgpu_features)?;
    Ok(())
}

/// Wraps the app's instance and device into a [`GpuContext`] for Surge, after checking them
/// ([`check_device`]); the device gets the limits Surge asks of its own devices
/// ([`GpuContext::limits_for`]). Surge submits on the app's queue `device.queue_index` of
/// `device.queue_family_index`; see the module docs for ownership and synchronisation.
///
/// # Safety
/// - `raw.instance` was created from `raw.entry` with `raw.api_version` and
///   `raw.instance_extensions` enabled; `raw.physical_device` was enumerated from it.
/// - `device.device` was created on `raw.physical_device` with `device.extensions` and
///   `device.features` enabled and a queue `device.queue_index` in `device.queue_family_index`.
/// - The instance and device outlive the context and every simulation made on it, and the app
///   follows the queue rules of the module docs.
pub unsafe fn context_from_raw(
    raw: &RawVulkan<'_>,
    device: &RawDevice<'_>,
) -> Result<GpuContext, VulkanError> {
    let Inspected {
        instance,
        adapter,
        requirements,
    } = inspect(raw)?;
    // SAFETY: `physical_device` belongs to the instance (the caller's contract).
    let families = unsafe {
        raw.instance
            .get_physical_device_queue_family_properties(raw.physical_device)
    };
    let family = families
        .get(device.queue_family_index as usize)
        .filter(|f| device.queue_index < f.queue_count)
        .ok_or(VulkanError::NoQueue {
            family_index: device.queue_family_index,
            queue_index: device.queue_index,
        })?;
    if !family.queue_flags.contains(vk::QueueFlags::COMPUTE) {
        return Err(VulkanError::NotCompute(device.queue_family_index));
    }
    check_device(
        &requirements,
        device.extensions,
        &device.features,
        &adapter.limits(),
        adapter.features(),
    )?;
    let features = crate::required_features();
    let limits = GpuContext::limits_for(&adapter);
    let open = {
        // SAFETY: the guard is dropped at the end of this block, before the adapter is used.
        let hal_adapter = unsafe { adapter.as_hal::<Vulkan>() }.ok_or(VulkanError::Unusable)?;
        // SAFETY: the device was created on this adapter's physical device with the queue family
        // named and every extension and feature of `requirements` (checked above; the caller
        // vouches for what it declared). wgpu is told only the required extensions, all enabled.
        // The drop callback leaves the device to the app, which outlives Surge's use of it.
        unsafe {
            hal_adapter.device_from_raw(
                device.device.clone(),
                Some(Box::new(|| {})),
                &requirements.extensions,
                features,
                &limits,
                &wgpu::MemoryHints::Performance,
                device.queue_family_index,
                device.queue_index,
            )
        }
        .map_err(|e| VulkanError::Wgpu(e.to_string()))?
    };
    // SAFETY: `open` was made from this adapter's hal adapter, and Surge's features (none) are
    // a subset of any device's.
    let (wgpu_device, queue) = unsafe {
        adapter.create_device_from_hal::<Vulkan>(
            open,
            &wgpu::DeviceDescriptor {
                label: Some("surge.vulkan_device"),
                required_features: features,
                required_limits: limits,
                ..Default::default()
            },
        )
    }
    .map_err(|e| VulkanError::Wgpu(e.to_string()))?;
    drop(instance);
    Ok(GpuContext {
        adapter,
        device: wgpu_device,
        queue,
    })
}

/// One buffer as the app's Vulkan code addresses it: `size` bytes from `offset` of `buffer`, one
/// particle every `stride` bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VulkanBuffer {
    /// The `VkBuffer`.
    pub buffer: vk::Buffer,
    /// Where the data starts in it, bytes.
    pub offset: u64,
    /// Bytes from `offset` (the whole buffer: room for the chunk's `count` particles, sometimes
    /// more).
    pub size: u64,
    /// Bytes from one particle to the next.
    pub stride: u64,
}

/// One particle chunk ([`crate::ParticleChunk`]) as raw Vulkan buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VulkanChunk {
    /// Positions: `vec4<f32>` per particle, xyz world metres, w = 1.
    pub positions: VulkanBuffer,
    /// Velocities: `vec4<f32>` per particle, xyz m/s, w = 0.
    pub velocities: VulkanBuffer,
    /// Global index of the chunk's first slot.
    pub first: u32,
    /// Slots of the chunk (live particles are those below [`GpuSimulation::particle_count`]).
    pub count: u32,
}

/// The raw `VkBuffer` of a wgpu buffer made on a Vulkan device.
fn raw_buffer(buffer: &wgpu::Buffer, stride: u64) -> Option<VulkanBuffer> {
    // SAFETY: the handle is only read; Surge keeps the buffer (never destroyed while the
    // simulation lives), and the app is told not to destroy it (module docs).
    let hal_buffer = unsafe { buffer.as_hal::<Vulkan>() }?;
    // SAFETY: as above: the handle is not destroyed by anyone but Surge's own buffer.
    let handle = unsafe { hal_buffer.raw_handle() };
    Some(VulkanBuffer {
        buffer: handle,
        offset: 0,
        size: buffer.size(),
        stride,
    })
}

/// The particle chunks of `sim` as raw Vulkan buffers, in slot order (see
/// [`GpuSimulation::particles`]: while particles are reordered, slot i holds particle `ids[i]`,
/// [`ids_buffer`]). `None` when the simulation's device is not a Vulkan one.
pub fn particle_buffers(sim: &GpuSimulation) -> Option<Vec<VulkanChunk>> {
    const VEC4: u64 = 16;
    sim.particles()
        .iter()
        .map(|c| {
            Some(VulkanChunk {
                positions: raw_buffer(&c.positions, VEC4)?,
                velocities: raw_buffer(&c.velocities, VEC4)?,
                first: c.first,
                count: c.count,
            })
        })
        .collect()
}

/// [`GpuSimulation::ids`] as a raw Vulkan buffer: one `u32` per slot, the original index of the
/// particle stored there. `None` when the simulation's device is not a Vulkan one.
pub fn ids_buffer(sim: &GpuSimulation) -> Option<VulkanBuffer> {
    raw_buffer(sim.ids(), 4)
}
