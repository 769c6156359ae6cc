//! WGSL sources: every pass is one file in `shaders/`, compiled with the shared prelude
//! `shaders/shared/common.wgsl` prepended (WGSL has no includes); the surface passes
//! (`shaders/surface_*.wgsl`) get `shaders/shared/surface.wgsl` after it.

/// The shared prelude.
pub const COMMON: &str = include_str!("../../../shaders/shared/common.wgsl");

/// The surface passes' header (the `Surface` uniform block and its helpers), after [`COMMON`].
pub const SURFACE: &str = include_str!("../../../shaders/shared/surface.wgsl");

/// Embeds `shaders/<name>` at compile time (crate-private; `crate::shader_source!`).
macro_rules! shader_source {
    ($name:literal) => {
        include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../shaders/",
            $name
        ))
    };
}
pub(crate) use shader_source;

/// The full text naga and the driver see for a pass: the prelude, then the pass.
pub fn with_prelude(body: &str) -> String {
    format!("{COMMON}\n{body}")
}

/// The full text of a surface pass (`surface_*.wgsl`): the prelude, the surface header, the pass.
pub fn with_surface_prelude(body: &str) -> String {
    with_prelude(&format!("{SURFACE}\n{body}"))
}

/// The full text of the pass file `file_name` (`solid.wgsl`, …) with `body`: [`with_surface_prelude`]
/// for the surface passes, [`with_prelude`] for the others.
pub fn pass_source(file_name: &str, body: &str) -> String {
    if file_name.starts_with("surface_") {
        with_surface_prelude(body)
    } else {
        with_prelude(body)
    }
}

/// Compiles a pass's WGSL (prelude prepended) into a module labelled `surge.<label>`.
pub fn module(device: &wgpu::Device, label: &str, body: &str) -> wgpu::ShaderModule {
    compile(device, label, with_prelude(body))
}

/// Compiles a surface pass's WGSL (prelude and surface header prepended) into a module labelled
/// `surge.<label>`.
pub fn surface_module(device: &wgpu::Device, label: &str, body: &str) -> wgpu::ShaderModule {
    compile(device, label, with_surface_prelude(body))
}

fn compile(device: &wgpu::Device, label: &str, source: String) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(&format!("surge.{label}")),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    })
}
