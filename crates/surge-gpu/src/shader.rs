//! WGSL sources: every pass is one file in `shaders/`, compiled with the shared prelude
//! `shaders/shared/common.wgsl` prepended (WGSL has no includes).

/// The shared prelude.
pub const COMMON: &str = include_str!("../../../shaders/shared/common.wgsl");

/// Embeds `shaders/<name>` at compile time.
#[macro_export]
macro_rules! shader_source {
    ($name:literal) => {
        include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../shaders/",
            $name
        ))
    };
}

/// The full text naga and the driver see for a pass: the prelude, then the pass.
pub fn with_prelude(body: &str) -> String {
    format!("{COMMON}\n{body}")
}

/// Compiles a pass's WGSL (prelude prepended) into a module labelled `surge.<label>`.
pub fn module(device: &wgpu::Device, label: &str, body: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(&format!("surge.{label}")),
        source: wgpu::ShaderSource::Wgsl(with_prelude(body).into()),
    })
}
