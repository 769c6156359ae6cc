//! A device of Surge's own, for the CLI and tests (embedders bring theirs).

use crate::GpuError;

/// An adapter, device and queue created headless.
pub struct GpuContext {
    /// The adapter the device runs on.
    pub adapter: wgpu::Adapter,
    /// The device, with the adapter's full limits.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
}

impl GpuContext {
    /// Picks an adapter (honouring `WGPU_BACKEND` and `WGPU_ADAPTER_NAME`, else the high-performance
    /// one) and creates a device with the adapter's own limits: wgpu's defaults (256 MiB buffers)
    /// would refuse scenes that fit.
    pub fn headless() -> Result<Self, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
            &instance, None,
        ))
        .map_err(|_| GpuError::NoAdapter)?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("surge.device"),
            required_features: wgpu::Features::empty(),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device {
            adapter: info.name.clone(),
            reason: e.to_string(),
        })?;
        Ok(Self {
            adapter,
            device,
            queue,
        })
    }

    /// Adapter name and backend, for messages (`llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)`).
    pub fn describe(&self) -> String {
        let info = self.adapter.get_info();
        format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
    }
}
