//! The C entry points and the types they exchange (what `include/surge.h` declares).
//!
//! The Vulkan types (`VkInstance`, `VkBuffer`, `VkPhysicalDeviceFeatures`,
//! `PFN_vkGetInstanceProcAddr`, …) are Vulkan's own: the header includes `<vulkan/vulkan.h>`, and
//! the aliases here have their ABI (dispatchable handles are pointers, `VkBuffer` a 64-bit
//! handle, the features struct ash's `#[repr(C)]` copy of Vulkan's).

// Raw pointers from C and `#[unsafe(no_mangle)]` symbols: `unsafe` is allowed in this module only.
#![allow(unsafe_code)]

use std::ffi::{CStr, c_char, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

use surge_gpu::GpuContext;
use surge_gpu::vulkan::{self, EnabledFeatures, RawDevice, RawVulkan, ash, ash::vk};

use crate::registry;
use crate::{Error, Source};

/// `VkInstance`.
pub type VkInstance = *mut c_void;
/// `VkPhysicalDevice`.
pub type VkPhysicalDevice = *mut c_void;
/// `VkDevice`.
pub type VkDevice = *mut c_void;
/// `VkBuffer`.
pub type VkBuffer = u64;
/// `VkPhysicalDeviceFeatures`.
pub type VkPhysicalDeviceFeatures = vk::PhysicalDeviceFeatures;
/// `PFN_vkGetInstanceProcAddr` (may be null where a function pointer is optional).
#[allow(
    non_camel_case_types,
    reason = "Vulkan's own name, which the header uses"
)]
pub type PFN_vkGetInstanceProcAddr = Option<vk::PFN_vkGetInstanceProcAddr>;

/// What an entry point did.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurgeStatus {
    /// Success.
    Ok = 0,
    /// A required pointer argument was null.
    NullPointer = 1,
    /// A string argument was not valid UTF-8.
    InvalidUtf8 = 2,
    /// The scene could not be read, parsed or validated, or uses what the GPU backend lacks.
    InvalidScene = 3,
    /// The Vulkan instance or device lacks what Surge needs (an extension, a feature, a limit,
    /// the queue), or no device could be created.
    UnsuitableDevice = 4,
    /// The handle names no live simulation (destroyed, or never created).
    InvalidHandle = 5,
    /// A caller's array is too small.
    BufferTooSmall = 6,
    /// An index (particle chunk, obstacle) is out of range.
    OutOfRange = 7,
    /// The simulation's device is not a Vulkan device (no `VkBuffer`s to give).
    NotVulkan = 8,
    /// The simulation became unstable (NaN/Inf, runaway time step).
    Unstable = 9,
    /// Another GPU failure (device lost, validation, readback).
    Gpu = 10,
    /// A panic inside Surge was caught at the boundary.
    Panic = 11,
}

/// A simulation: an opaque id, never a pointer. 0 is never a live simulation.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SurgeSimulation {
    /// The id.
    pub id: u64,
}

/// The app's Vulkan instance and the physical device its device runs on.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct SurgeVulkanInstance {
    /// The loader's `vkGetInstanceProcAddr` (from `libvulkan`, or the app's loader).
    pub get_instance_proc_addr: PFN_vkGetInstanceProcAddr,
    /// The instance.
    pub instance: VkInstance,
    /// `VkApplicationInfo::apiVersion` the instance was created with (1.1 or newer).
    pub api_version: u32,
    /// The instance extensions the app enabled (`extension_count` names; may be null when 0).
    pub extensions: *const *const c_char,
    /// How many.
    pub extension_count: u32,
    /// The physical device.
    pub physical_device: VkPhysicalDevice,
}

/// The app's device and the queue Surge submits on.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct SurgeVulkanDevice {
    /// The device.
    pub device: VkDevice,
    /// The device extensions it was created with (`extension_count` names; may be null when 0).
    pub extensions: *const *const c_char,
    /// How many.
    pub extension_count: u32,
    /// `VkDeviceCreateInfo::pEnabledFeatures` it was created with.
    pub features: VkPhysicalDeviceFeatures,
    /// Non-zero when `VkPhysicalDeviceTimelineSemaphoreFeatures::timelineSemaphore` was enabled.
    pub timeline_semaphore: u32,
    /// Non-zero when `shaderZeroInitializeWorkgroupMemory` was enabled.
    pub zero_initialize_workgroup_memory: u32,
    /// Non-zero when `VkPhysicalDeviceRobustness2FeaturesEXT::robustBufferAccess2` was enabled.
    pub robust_buffer_access2: u32,
    /// Non-zero when `VkPhysicalDeviceRobustness2FeaturesEXT::robustImageAccess2` was enabled.
    pub robust_image_access2: u32,
    /// Non-zero when `VkPhysicalDeviceImageRobustnessFeatures::robustImageAccess` was enabled.
    pub robust_image_access: u32,
    /// The queue family of Surge's queue.
    pub queue_family_index: u32,
    /// The queue's index in its family.
    pub queue_index: u32,
}

/// What the app's device must be created with (`surge_vulkan_device_requirements`).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct SurgeDeviceRequirements {
    /// Device extension names to enable: static strings, valid for the life of the process.
    pub extensions: *const *const c_char,
    /// How many.
    pub extension_count: u32,
    /// The core features to enable (`pEnabledFeatures`).
    pub features: VkPhysicalDeviceFeatures,
    /// Non-zero: chain `VkPhysicalDeviceTimelineSemaphoreFeatures` with `timelineSemaphore`.
    pub timeline_semaphore: u32,
    /// Non-zero: chain `VkPhysicalDeviceZeroInitializeWorkgroupMemoryFeatures` with
    /// `shaderZeroInitializeWorkgroupMemory`.
    pub zero_initialize_workgroup_memory: u32,
    /// Non-zero: chain `VkPhysicalDeviceRobustness2FeaturesEXT` with `robustBufferAccess2`.
    pub robust_buffer_access2: u32,
    /// Non-zero: chain `VkPhysicalDeviceRobustness2FeaturesEXT` with `robustImageAccess2`.
    pub robust_image_access2: u32,
    /// Non-zero: chain `VkPhysicalDeviceImageRobustnessFeatures` with `robustImageAccess`.
    pub robust_image_access: u32,
}

/// A frame's statistics (Surge's `FrameStats`, without the per-pass timings).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SurgeFrameStats {
    /// Frame number; frame 0 is the initial state.
    pub frame: u32,
    /// Substeps taken to reach this frame from the previous one.
    pub substeps: u32,
    /// Simulated time at the end of the frame, seconds.
    pub time: f64,
    /// Particles alive at the end of the frame.
    pub particles: u64,
    /// Particles the emitters added during the frame.
    pub particles_emitted: u64,
    /// Particles the sinks removed during the frame.
    pub particles_removed: u64,
    /// Largest particle speed at the end of the frame, m/s.
    pub max_speed: f64,
    /// Largest |∇·u| over fluid cells after projection, over the frame's substeps, 1/s.
    pub max_divergence: f64,
    /// Pressure iterations summed over the frame's substeps.
    pub pressure_iterations: u64,
    /// Largest final relative pressure residual over the frame's substeps.
    pub pressure_residual: f64,
    /// Substeps whose pressure solve did not meet its stopping rule.
    pub pressure_unconverged: u32,
    /// Substeps whose viscosity solve did not meet its tolerance.
    pub viscosity_unconverged: u32,
    /// Most particles found inside an obstacle or outside the domain at the end of a substep.
    pub particles_in_solid: u64,
    /// Viscosity CG iterations summed over the frame's substeps.
    pub viscosity_iterations: u64,
    /// Largest final relative viscosity residual over the frame's substeps.
    pub viscosity_residual: f64,
    /// Wall-clock time spent simulating the frame, milliseconds.
    pub wall_ms: f64,
}

impl From<&surge_core::FrameStats> for SurgeFrameStats {
    fn from(s: &surge_core::FrameStats) -> Self {
        Self {
            frame: s.frame,
            substeps: s.substeps,
            time: s.time,
            particles: s.particles,
            particles_emitted: s.particles_emitted,
            particles_removed: s.particles_removed,
            max_speed: s.max_speed,
            max_divergence: s.max_divergence,
            pressure_iterations: s.pressure_iterations,
            pressure_residual: s.pressure_residual,
            pressure_unconverged: s.pressure_unconverged,
            viscosity_unconverged: s.viscosity_unconverged,
            particles_in_solid: s.particles_in_solid,
            viscosity_iterations: s.viscosity_iterations,
            viscosity_residual: s.viscosity_residual,
            wall_ms: s.wall_ms,
        }
    }
}

/// One buffer: `size` bytes from `offset` of `buffer`, a particle every `stride` bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SurgeBuffer {
    /// The buffer.
    pub buffer: VkBuffer,
    /// Where the data starts, bytes.
    pub offset: u64,
    /// Bytes from `offset`.
    pub size: u64,
    /// Bytes from one particle to the next.
    pub stride: u64,
}

/// One particle chunk: slots `first .. first + count` of the simulation.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SurgeParticleChunk {
    /// Positions: 4 floats per slot, xyz world metres, w = 1.
    pub positions: SurgeBuffer,
    /// Velocities: 4 floats per slot, xyz m/s, w = 0.
    pub velocities: SurgeBuffer,
    /// Global index of the chunk's first slot.
    pub first: u32,
    /// Slots in the chunk (those below the particle count are live).
    pub count: u32,
}

fn buffer(b: vulkan::VulkanBuffer) -> SurgeBuffer {
    use ash::vk::Handle;
    SurgeBuffer {
        buffer: b.buffer.as_raw(),
        offset: b.offset,
        size: b.size,
        stride: b.stride,
    }
}

/// Runs one entry point: clears the thread's error, catches panics, turns errors into a status
/// and a message.
fn guard(f: impl FnOnce() -> Result<(), Error>) -> SurgeStatus {
    registry::clear_error();
    let result = match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".to_owned());
            Err(Error::Panic(message))
        }
    };
    match result {
        Ok(()) => SurgeStatus::Ok,
        Err(e) => {
            registry::set_error(&e.to_string());
            e.status()
        }
    }
}

/// `&*p`, or [`Error::Null`] naming the argument.
///
/// # Safety
/// A non-null `p` points to a valid `T` for the call.
unsafe fn arg<'a, T>(p: *const T, name: &'static str) -> Result<&'a T, Error> {
    // SAFETY: the caller's contract: `p` is null or valid.
    unsafe { p.as_ref() }.ok_or(Error::Null(name))
}

/// `&mut *p`, or [`Error::Null`] naming the argument.
///
/// # Safety
/// A non-null `p` points to a valid, writable `T` for the call.
unsafe fn out<'a, T>(p: *mut T, name: &'static str) -> Result<&'a mut T, Error> {
    // SAFETY: the caller's contract: `p` is null or valid and writable.
    unsafe { p.as_mut() }.ok_or(Error::Null(name))
}

/// A C string argument.
///
/// # Safety
/// A non-null `p` is NUL-terminated and valid for the call.
unsafe fn string<'a>(p: *const c_char, name: &'static str) -> Result<&'a CStr, Error> {
    if p.is_null() {
        return Err(Error::Null(name));
    }
    // SAFETY: non-null and NUL-terminated (the caller's contract).
    Ok(unsafe { CStr::from_ptr(p) })
}

/// `count` C strings.
///
/// # Safety
/// When `count > 0`, `p` points to `count` valid NUL-terminated strings.
unsafe fn strings<'a>(
    p: *const *const c_char,
    count: u32,
    name: &'static str,
) -> Result<Vec<&'a CStr>, Error> {
    if count == 0 {
        return Ok(Vec::new());
    }
    if p.is_null() {
        return Err(Error::Null(name));
    }
    // SAFETY: `count` pointers (the caller's contract).
    let pointers = unsafe { std::slice::from_raw_parts(p, count as usize) };
    pointers
        .iter()
        // SAFETY: each a valid string (the caller's contract); null ones are refused.
        .map(|&s| unsafe { string(s, name) })
        .collect()
}

/// The ash objects of the app's instance.
struct AppInstance<'a> {
    entry: ash::Entry,
    instance: ash::Instance,
    extensions: Vec<&'a CStr>,
    desc: &'a SurgeVulkanInstance,
}

impl AppInstance<'_> {
    fn raw(&self) -> RawVulkan<'_> {
        RawVulkan {
            entry: &self.entry,
            instance: &self.instance,
            api_version: self.desc.api_version,
            instance_extensions: &self.extensions,
            physical_device: vk::Handle::from_raw(self.desc.physical_device as u64),
        }
    }
}

/// Loads the app's instance functions.
///
/// # Safety
/// `desc` holds a valid instance and its loader's `vkGetInstanceProcAddr`, and valid strings.
unsafe fn app_instance(desc: &SurgeVulkanInstance) -> Result<AppInstance<'_>, Error> {
    let get = desc
        .get_instance_proc_addr
        .ok_or(Error::Null("instance->get_instance_proc_addr"))?;
    if desc.instance.is_null() {
        return Err(Error::Null("instance->instance"));
    }
    if desc.physical_device.is_null() {
        return Err(Error::Null("instance->physical_device"));
    }
    // SAFETY: the app's loader entry point, valid for the life of the process (the caller's
    // contract).
    let entry = unsafe {
        ash::Entry::from_static_fn(ash::StaticFn {
            get_instance_proc_addr: get,
        })
    };
    let handle: vk::Instance = vk::Handle::from_raw(desc.instance as u64);
    // SAFETY: a valid instance created through this loader (the caller's contract).
    let instance = unsafe { ash::Instance::load(entry.static_fn(), handle) };
    // SAFETY: the caller's contract.
    let extensions = unsafe {
        strings(
            desc.extensions,
            desc.extension_count,
            "instance->extensions",
        )
    }?;
    Ok(AppInstance {
        entry,
        instance,
        extensions,
        desc,
    })
}

/// Surge's context on the app's handles.
///
/// # Safety
/// As [`surge_simulation_create`]'s.
unsafe fn app_context(
    instance: &SurgeVulkanInstance,
    device: &SurgeVulkanDevice,
) -> Result<GpuContext, Error> {
    // SAFETY: the caller's contract.
    let app = unsafe { app_instance(instance) }?;
    if device.device.is_null() {
        return Err(Error::Null("device->device"));
    }
    let handle: vk::Device = vk::Handle::from_raw(device.device as u64);
    // SAFETY: a valid device created from this instance (the caller's contract).
    let ash_device = unsafe { ash::Device::load(app.instance.fp_v1_0(), handle) };
    // SAFETY: the caller's contract.
    let extensions = unsafe {
        strings(
            device.extensions,
            device.extension_count,
            "device->extensions",
        )
    }?;
    let raw_device = RawDevice {
        device: &ash_device,
        extensions: &extensions,
        features: EnabledFeatures {
            core: device.features,
            timeline_semaphore: device.timeline_semaphore != 0,
            zero_initialize_workgroup_memory: device.zero_initialize_workgroup_memory != 0,
            robust_buffer_access2: device.robust_buffer_access2 != 0,
            robust_image_access2: device.robust_image_access2 != 0,
            robust_image_access: device.robust_image_access != 0,
        },
        queue_family_index: device.queue_family_index,
        queue_index: device.queue_index,
    };
    // SAFETY: the caller vouches for the handles and what it declares, and for their lifetime
    // (they outlive the simulation: `surge_simulation_destroy` comes first).
    Ok(unsafe { vulkan::context_from_raw(&app.raw(), &raw_device) }?)
}

/// Creates a simulation of `source`, on the app's device or one of Surge's own.
///
/// # Safety
/// As [`surge_simulation_create`]'s.
unsafe fn create(
    source: Source<'_>,
    instance: *const SurgeVulkanInstance,
    device: *const SurgeVulkanDevice,
    simulation: *mut SurgeSimulation,
) -> Result<(), Error> {
    // SAFETY: null or valid (the caller's contract).
    let simulation = unsafe { out(simulation, "simulation") }?;
    simulation.id = 0;
    // Both null (Surge's own device) or both given: checked before the scene is read.
    let app = if instance.is_null() && device.is_null() {
        None
    } else {
        // SAFETY: null or valid (the caller's contract).
        let instance = unsafe { arg(instance, "instance") }?;
        // SAFETY: as above.
        let device = unsafe { arg(device, "device") }?;
        Some((instance, device))
    };
    let scene = crate::load(source)?;
    let context = match app {
        None => GpuContext::headless()?,
        // SAFETY: the caller's contract.
        Some((instance, device)) => unsafe { app_context(instance, device) }?,
    };
    let sim = crate::simulate(&scene, context)?;
    simulation.id = registry::insert(sim);
    Ok(())
}

/// The calling thread's message for the last entry point that did not return `SURGE_OK` (an
/// empty string after one that did). Valid until this thread's next call into Surge; never null.
#[unsafe(no_mangle)]
pub extern "C" fn surge_last_error_message() -> *const c_char {
    registry::last_error()
}

/// What the app's device must be created with for Surge on `instance->physical_device`: the
/// device extensions (static strings), the core features and the `pNext` features to chain.
///
/// # Safety
/// `instance` is null or points to a valid description of a live instance; `requirements` is
/// null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_vulkan_device_requirements(
    instance: *const SurgeVulkanInstance,
    requirements: *mut SurgeDeviceRequirements,
) -> SurgeStatus {
    guard(|| {
        // SAFETY: null or valid (the caller's contract).
        let requirements = unsafe { out(requirements, "requirements") }?;
        // SAFETY: as above.
        let instance = unsafe { arg(instance, "instance") }?;
        // SAFETY: as above.
        let app = unsafe { app_instance(instance) }?;
        let needs = vulkan::device_requirements(&app.raw())?;
        // The extension names are wgpu's `&'static CStr`s; the array of pointers to them is kept
        // for the life of the process, one per distinct list (the same device gives the same).
        let names: Vec<usize> = needs
            .extensions
            .iter()
            .map(|e| e.as_ptr() as usize)
            .collect();
        let pointer = static_list(names);
        *requirements = SurgeDeviceRequirements {
            extensions: pointer as *const *const c_char,
            extension_count: needs.extensions.len() as u32,
            features: needs.features.core,
            timeline_semaphore: needs.features.timeline_semaphore.into(),
            zero_initialize_workgroup_memory: needs
                .features
                .zero_initialize_workgroup_memory
                .into(),
            robust_buffer_access2: needs.features.robust_buffer_access2.into(),
            robust_image_access2: needs.features.robust_image_access2.into(),
            robust_image_access: needs.features.robust_image_access.into(),
        };
        Ok(())
    })
}

/// A process-lifetime copy of `names` (pointers as addresses), shared by equal lists.
fn static_list(names: Vec<usize>) -> *const usize {
    use std::sync::{Mutex, OnceLock};
    static LISTS: OnceLock<Mutex<Vec<&'static [usize]>>> = OnceLock::new();
    let mut lists = LISTS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(list) = lists.iter().find(|l| **l == &names[..]) {
        return list.as_ptr();
    }
    let list: &'static [usize] = Box::leak(names.into_boxed_slice());
    lists.push(list);
    list.as_ptr()
}

/// Creates a simulation of the scene file `scene_path` (TOML; relative paths in it are relative
/// to the file). With `instance` and `device` both null, Surge creates a device of its own;
/// otherwise both describe the app's, which Surge checks (`SURGE_UNSUITABLE_DEVICE` with the
/// message naming what is missing) and submits on. On success `*simulation` is the new handle;
/// on failure its id is 0.
///
/// # Safety
/// Every non-null pointer is valid for the call (strings NUL-terminated). The app's instance,
/// physical device and device are live, were created with what `instance` and `device` declare,
/// and outlive the simulation (destroy it first); only one thread submits to the queue at a time.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_create(
    scene_path: *const c_char,
    instance: *const SurgeVulkanInstance,
    device: *const SurgeVulkanDevice,
    simulation: *mut SurgeSimulation,
) -> SurgeStatus {
    guard(|| {
        // SAFETY: null or a valid string (the caller's contract).
        let path = unsafe { string(scene_path, "scene_path") }?;
        // SAFETY: the caller's contract.
        unsafe { create(Source::File(path), instance, device, simulation) }
    })
}

/// [`surge_simulation_create`] from TOML text instead of a file.
///
/// # Safety
/// As [`surge_simulation_create`]'s.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_create_from_toml(
    scene_toml: *const c_char,
    instance: *const SurgeVulkanInstance,
    device: *const SurgeVulkanDevice,
    simulation: *mut SurgeSimulation,
) -> SurgeStatus {
    guard(|| {
        // SAFETY: null or a valid string (the caller's contract).
        let text = unsafe { string(scene_toml, "scene_toml") }?;
        // SAFETY: the caller's contract.
        unsafe { create(Source::Toml(text), instance, device, simulation) }
    })
}

/// Simulates the next frame (blocking until it is done: its writes to the particle buffers are
/// then complete) and writes its statistics to `stats` (may be null).
///
/// # Safety
/// `stats` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_step(
    simulation: SurgeSimulation,
    stats: *mut SurgeFrameStats,
) -> SurgeStatus {
    guard(|| {
        registry::with(simulation.id, |s| {
            let frame = s.sim.frame(&s.context.device, &s.context.queue, None)?;
            s.last = frame;
            // SAFETY: null or writable (the caller's contract).
            if let Some(out) = unsafe { stats.as_mut() } {
                *out = SurgeFrameStats::from(&s.last);
            }
            Ok(())
        })
    })
}

/// The statistics of the last frame simulated (frame 0's before the first step).
///
/// # Safety
/// `stats` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_stats(
    simulation: SurgeSimulation,
    stats: *mut SurgeFrameStats,
) -> SurgeStatus {
    guard(|| {
        // SAFETY: null or writable (the caller's contract).
        let stats = unsafe { out(stats, "stats") }?;
        registry::with(simulation.id, |s| {
            *stats = SurgeFrameStats::from(&s.last);
            Ok(())
        })
    })
}

/// The live particle count.
///
/// # Safety
/// `count` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_particle_count(
    simulation: SurgeSimulation,
    count: *mut u32,
) -> SurgeStatus {
    guard(|| {
        // SAFETY: null or writable (the caller's contract).
        let count = unsafe { out(count, "count") }?;
        registry::with(simulation.id, |s| {
            *count = s.sim.particle_count();
            Ok(())
        })
    })
}

/// How many particle chunks the simulation has (1 unless the particles outgrow the device's
/// buffer limits).
///
/// # Safety
/// `count` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_chunk_count(
    simulation: SurgeSimulation,
    count: *mut u32,
) -> SurgeStatus {
    guard(|| {
        // SAFETY: null or writable (the caller's contract).
        let count = unsafe { out(count, "count") }?;
        registry::with(simulation.id, |s| {
            *count = s.sim.particles().len() as u32;
            Ok(())
        })
    })
}

/// Particle chunk `index`'s `VkBuffer`s (positions and velocities, in slot order: while the
/// particles are reordered, slot i holds the particle that `surge_simulation_ids_buffer`'s i-th
/// `uint32_t` names). The handles are valid until the simulation is destroyed; the app must not
/// destroy or write them, and reads them only between Surge's frames (see the README,
/// "Embedding").
///
/// # Safety
/// `chunk` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_chunk(
    simulation: SurgeSimulation,
    index: u32,
    chunk: *mut SurgeParticleChunk,
) -> SurgeStatus {
    guard(|| {
        // SAFETY: null or writable (the caller's contract).
        let chunk = unsafe { out(chunk, "chunk") }?;
        registry::with(simulation.id, |s| {
            let chunks = crate::chunks(s)?;
            let c = chunks.get(index as usize).ok_or(Error::NoChunk {
                index,
                count: chunks.len(),
            })?;
            *chunk = SurgeParticleChunk {
                positions: buffer(c.positions),
                velocities: buffer(c.velocities),
                first: c.first,
                count: c.count,
            };
            Ok(())
        })
    })
}

/// The ids buffer: one `uint32_t` per slot, the original index of the particle stored there.
///
/// # Safety
/// `ids` is null or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_ids_buffer(
    simulation: SurgeSimulation,
    ids: *mut SurgeBuffer,
) -> SurgeStatus {
    guard(|| {
        // SAFETY: null or writable (the caller's contract).
        let ids = unsafe { out(ids, "ids") }?;
        registry::with(simulation.id, |s| {
            *ids = buffer(vulkan::ids_buffer(&s.sim).ok_or(Error::NotVulkan)?);
            Ok(())
        })
    })
}

/// Copies the particles to `positions` and `velocities` (either may be null to skip it): 3
/// floats per particle (x, y, z), in the original order (particle i is the i-th seeded), for
/// `capacity` particles at most. Blocking. `*count` (may be null) is set to the particle count
/// even when `capacity` is too small (`SURGE_BUFFER_TOO_SMALL`, nothing copied).
///
/// # Safety
/// Non-null `positions` and `velocities` hold `3 * capacity` writable floats; `count` is null or
/// writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_read_particles(
    simulation: SurgeSimulation,
    positions: *mut f32,
    velocities: *mut f32,
    capacity: usize,
    count: *mut u32,
) -> SurgeStatus {
    guard(|| {
        registry::with(simulation.id, |s| {
            let n = s.sim.particle_count();
            // SAFETY: null or writable (the caller's contract).
            if let Some(count) = unsafe { count.as_mut() } {
                *count = n;
            }
            if (n as usize) > capacity {
                return Err(Error::TooSmall {
                    what: "capacity",
                    given: capacity,
                    needed: n as usize,
                });
            }
            let (x, v) = s.sim.read_particles(&s.context.device, &s.context.queue)?;
            for (target, values) in [(positions, &x), (velocities, &v)] {
                if target.is_null() {
                    continue;
                }
                // SAFETY: `3 * capacity` writable floats (the caller's contract), and
                // `values.len() <= capacity`.
                let target = unsafe { std::slice::from_raw_parts_mut(target, 3 * values.len()) };
                for (t, p) in target.chunks_exact_mut(3).zip(values.iter()) {
                    t.copy_from_slice(&p.to_array());
                }
            }
            Ok(())
        })
    })
}

/// Moves obstacle `index` (scene order) to `position` (3 doubles, world metres) and `rotation`
/// (3 doubles, Euler angles in degrees) over the next frame (Surge's `move_obstacle`).
/// `SURGE_OUT_OF_RANGE` when the scene has no such obstacle.
///
/// # Safety
/// `position` and `rotation` are null or point to 3 readable doubles each.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn surge_simulation_move_obstacle(
    simulation: SurgeSimulation,
    index: u32,
    position: *const f64,
    rotation: *const f64,
) -> SurgeStatus {
    guard(|| {
        // SAFETY: null or 3 doubles (the caller's contract).
        let position = unsafe { arg(position.cast::<[f64; 3]>(), "position") }?;
        // SAFETY: as above.
        let rotation = unsafe { arg(rotation.cast::<[f64; 3]>(), "rotation") }?;
        registry::with(simulation.id, |s| {
            s.sim
                .move_obstacle(&s.context.device, index as usize, *position, *rotation)?;
            Ok(())
        })
    })
}

/// Destroys the simulation (and the device Surge made for it, if it made one; never the app's).
/// The handle is invalid afterwards: using it again gives `SURGE_INVALID_HANDLE`.
#[unsafe(no_mangle)]
pub extern "C" fn surge_simulation_destroy(simulation: SurgeSimulation) -> SurgeStatus {
    guard(|| registry::remove(simulation.id))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A panic inside an entry point stops at the boundary: a status and the panic's message.
    #[test]
    fn a_panic_becomes_a_status_and_a_message() {
        let status = guard(|| panic!("boom"));
        assert_eq!(status, SurgeStatus::Panic);
        // SAFETY: the message is a NUL-terminated string owned by this thread until its next call.
        let message = unsafe { CStr::from_ptr(surge_last_error_message()) };
        assert_eq!(message.to_str(), Ok("a panic inside Surge: boom"));
        assert_eq!(guard(|| Ok(())), SurgeStatus::Ok);
        // SAFETY: as above.
        let message = unsafe { CStr::from_ptr(surge_last_error_message()) };
        assert_eq!(message.to_bytes(), b"");
    }

    /// A handle that was never made is refused without touching anything.
    #[test]
    fn an_unknown_handle_is_refused() {
        let status = surge_simulation_destroy(SurgeSimulation { id: u64::MAX });
        assert_eq!(status, SurgeStatus::InvalidHandle);
        // SAFETY: as above.
        let message = unsafe { CStr::from_ptr(surge_last_error_message()) };
        assert_eq!(
            message.to_str(),
            Ok(
                "no live simulation has the handle 18446744073709551615 (destroyed, or never created)"
            )
        );
    }
}
