//! A device of Surge's own, for the CLI and tests (embedders bring theirs).

use crate::GpuError;

/// An adapter, device and queue created headless.
pub struct GpuContext {
    /// The adapter the device runs on.
    pub adapter: wgpu::Adapter,
    /// The device, with the limits of [`Self::limits_for`] (unless made by
    /// [`Self::headless_with_limits`]).
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
}

impl GpuContext {
    /// Picks an adapter (honouring `WGPU_BACKEND` and `WGPU_ADAPTER_NAME`, else the high-performance
    /// one) and creates a device with the limits of [`Self::limits_for`].
    pub fn headless() -> Result<Self, GpuError> {
        Self::headless_with_limits(|limits| limits)
    }

    /// The limits Surge's own devices ask for: [`crate::required_limits`] (buffers as large as the
    /// adapter allows: wgpu's defaults of 256 MiB would refuse scenes that fit), each figure no
    /// better than the adapter's, so that an adapter short of one still gives a device and only
    /// the scenes that need more are refused ([`GpuError::Limit`]); and the adapter's own 2D
    /// texture size, which [`crate::render`] needs for large preview images.
    pub fn limits_for(adapter: &wgpu::Adapter) -> wgpu::Limits {
        let own = adapter.limits();
        wgpu::Limits {
            max_texture_dimension_2d: own.max_texture_dimension_2d,
            ..crate::required_limits(adapter).or_worse_values_from(&own)
        }
    }

    /// [`Self::headless`] with the device's limits set by `limits` from [`Self::limits_for`]'s:
    /// tests use it to lower `max_storage_buffer_binding_size`, `max_buffer_size` or another limit
    /// (limits may only be lowered; wgpu refuses a device asking for more than the adapter has).
    pub fn headless_with_limits(
        limits: impl FnOnce(wgpu::Limits) -> wgpu::Limits,
    ) -> Result<Self, GpuError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        // No validation dispatch before each indirect dispatch (see `crate::instance_flags`).
        desc.flags = crate::instance_flags(desc.flags);
        let backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let adapter = match std::env::var("WGPU_ADAPTER_NAME") {
            // wgpu's own helper panics when no adapter matches; say so instead.
            Ok(wanted) => {
                let wanted = wanted.to_lowercase();
                pollster::block_on(instance.enumerate_adapters(backends))
                    .into_iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(&wanted))
                    .ok_or(GpuError::NoMatchingAdapter(wanted))?
            }
            Err(_) => pollster::block_on(
                instance.request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::from_env()
                        .unwrap_or(wgpu::PowerPreference::HighPerformance),
                    ..Default::default()
                }),
            )
            .map_err(|_| GpuError::NoAdapter)?,
        };
        let limits = limits(Self::limits_for(&adapter));
        Self::on(adapter, limits, crate::required_features())
    }

    /// A new device on the same adapter with the same limits and, besides, the optional
    /// `features` the adapter offers (those it lacks are left out, not refused: read
    /// `device.features()`). `surge bench` asks for [`crate::timestamps::TIMESTAMP_FEATURES`].
    pub fn with_features(self, features: wgpu::Features) -> Result<Self, GpuError> {
        let limits = self.device.limits();
        let features = self.device.features() | (features & self.adapter.features());
        let adapter = self.adapter.clone();
        drop(self);
        Self::on(adapter, limits, features)
    }

    /// Creates the device on `adapter`.
    fn on(
        adapter: wgpu::Adapter,
        limits: wgpu::Limits,
        features: wgpu::Features,
    ) -> Result<Self, GpuError> {
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("surge.device"),
            required_features: features,
            required_limits: limits,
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
