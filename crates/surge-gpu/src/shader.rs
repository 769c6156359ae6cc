//! WGSL sources: every pass is one file in `shaders/`, compiled with the shared prelude
//! `shaders/shared/common.wgsl` prepended (WGSL has no includes); the surface passes
//! (`shaders/surface_*.wgsl`) get `shaders/shared/surface.wgsl` after it, and the pressure solvers
//! that share the stencil and the double-float helpers ([`PRESSURE_PASSES`]) get
//! `shaders/shared/pressure.wgsl`.

/// The shared prelude.
pub const COMMON: &str = include_str!("../../../shaders/shared/common.wgsl");

/// The surface passes' header (the `Surface` uniform block and its helpers), after [`COMMON`].
pub const SURFACE: &str = include_str!("../../../shaders/shared/surface.wgsl");

/// The pressure solvers' header (the `Solver` uniform block, the face weights of the stencil and
/// the double-float helpers), after [`COMMON`], for the files of [`PRESSURE_PASSES`].
pub const PRESSURE: &str = include_str!("../../../shaders/shared/pressure.wgsl");

/// The pass files composed with [`PRESSURE`].
pub const PRESSURE_PASSES: [&str; 4] = [
    "pressure_control.wgsl",
    "pressure_jacobi.wgsl",
    "pressure_rbgs.wgsl",
    "pressure_pcg.wgsl",
];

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

/// The full text of a pressure pass of [`PRESSURE_PASSES`]: the prelude, the pressure header, the
/// pass.
pub fn with_pressure_prelude(body: &str) -> String {
    with_prelude(&format!("{PRESSURE}\n{body}"))
}

/// The full text of the pass file `file_name` (`solid.wgsl`, …) with `body`: [`with_surface_prelude`]
/// for the surface passes, [`with_pressure_prelude`] for [`PRESSURE_PASSES`], [`with_prelude`] for
/// the others.
pub fn pass_source(file_name: &str, body: &str) -> String {
    if file_name.starts_with("surface_") {
        with_surface_prelude(body)
    } else if PRESSURE_PASSES.contains(&file_name) {
        with_pressure_prelude(body)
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

/// Compiles a pressure pass's WGSL (prelude and pressure header prepended) into a module labelled
/// `surge.<label>`.
pub fn pressure_module(device: &wgpu::Device, label: &str, body: &str) -> wgpu::ShaderModule {
    compile(device, label, with_pressure_prelude(body))
}

fn compile(device: &wgpu::Device, label: &str, source: String) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(&format!("surge.{label}")),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    })
}
