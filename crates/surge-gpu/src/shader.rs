//! WGSL sources: every pass is one file in `shaders/`, compiled with the shared prelude
//! `shaders/shared/common.wgsl` prepended (WGSL has no includes) and, after it, the headers of
//! `shaders/shared/` that [`headers`] names for the file: the surface header for the surface
//! passes, the pressure header (stencil weights, double-float helpers) for the pressure solvers,
//! the Krylov reductions for every pass that reduces across workgroups, and the CG steps for the
//! two conjugate-gradient solvers (pressure and viscosity).

/// The shared prelude.
pub const COMMON: &str = include_str!("../../../shaders/shared/common.wgsl");

/// The surface passes' header (the `Surface` uniform block and its helpers).
pub const SURFACE: &str = include_str!("../../../shaders/shared/surface.wgsl");

/// The pressure solvers' header (the `Solver` uniform block, the face weights of the stencil and
/// the double-float helpers).
pub const PRESSURE: &str = include_str!("../../../shaders/shared/pressure.wgsl");

/// The Krylov solvers' reductions: the workgroup tree, the level layout of the partials, the
/// non-finite tests. Names no binding.
pub const KRYLOV: &str = include_str!("../../../shaders/shared/krylov.wgsl");

/// The conjugate-gradient steps (α, β, the direction, the stop on the done word), after
/// [`KRYLOV`]; the pass declares `scalars` and the `CG_*` words.
pub const CG: &str = include_str!("../../../shaders/shared/cg.wgsl");

/// The headers composed, in this order, between the prelude and the pass file `file_name`
/// (`pressure_pcg.wgsl`, …); empty for a pass that needs none.
pub fn headers(file_name: &str) -> &'static [&'static str] {
    match file_name {
        "pressure_control.wgsl" => &[PRESSURE, KRYLOV],
        "pressure_jacobi.wgsl" | "pressure_rbgs.wgsl" => &[PRESSURE],
        "pressure_pcg.wgsl" => &[PRESSURE, KRYLOV, CG],
        "viscosity.wgsl" => &[KRYLOV, CG],
        "reduce.wgsl" => &[KRYLOV],
        f if f.starts_with("surface_") => &[SURFACE],
        _ => &[],
    }
}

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

/// Compiles the pass file `shaders/<name>.wgsl`, embedded at compile time and composed by
/// [`pass_source`], into a module labelled `surge.<name>` (crate-private; `crate::pass_module!`).
macro_rules! pass_module {
    ($device:expr, $name:literal) => {
        $crate::shader::compile_pass(
            $device,
            $name,
            include_str!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../shaders/",
                $name,
                ".wgsl"
            )),
        )
    };
}
pub(crate) use pass_module;

/// The full text naga and the driver see for a shader without headers: the prelude, then `body`.
pub fn with_prelude(body: &str) -> String {
    format!("{COMMON}\n{body}")
}

/// The full text of the pass file `file_name` (`solid.wgsl`, …) with `body`: the prelude, the
/// file's [`headers`], the body.
pub fn pass_source(file_name: &str, body: &str) -> String {
    let mut source = String::from(COMMON);
    for header in headers(file_name) {
        source.push('\n');
        source.push_str(header);
    }
    source.push('\n');
    source.push_str(body);
    source
}

/// Compiles the pass `name` (the file stem: `pressure_pcg`) with its WGSL `body`, composed by
/// [`pass_source`], into a module labelled `surge.<name>`.
pub fn compile_pass(device: &wgpu::Device, name: &str, body: &str) -> wgpu::ShaderModule {
    compile(device, name, pass_source(&format!("{name}.wgsl"), body))
}

fn compile(device: &wgpu::Device, label: &str, source: String) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(&format!("surge.{label}")),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    })
}
