//! Every pipeline the host builds translates with naga to SPIR-V, MSL and HLSL, so the shaders are
//! known to be portable without the hardware: lavapipe only ever runs the Vulkan path, and a shader
//! that validates as WGSL can still fail in a backend writer (a construct one target lacks, an
//! override that no longer resolves). Each module is built as the host builds it (the preludes of
//! `surge_gpu::shader`, `render.wgsl` bare), every entry point with the override values the host
//! sets, and each pipeline goes through `process_overrides` and the writer with the options wgpu
//! uses for that backend. The SPIR-V is also checked by `spirv-val` against the Vulkan version it
//! was written for: naga's writer alone would not notice SPIR-V that a driver rejects.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use naga::back::{hlsl, msl, spv};
use naga::{AddressSpace, ResourceBinding, ShaderStage, StorageAccess};
use rayon::prelude::*;
use surge_gpu::passes::bin::MAX_SCAN_LEVELS;
use surge_gpu::shader::pass_source;

fn shader_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shaders")
}

/// The WGSL text the host hands wgpu for pass file `file`: `render.rs` compiles `render.wgsl` on its
/// own, every other pass goes through `shader::compile_pass` (`pass_module!`), the composition
/// [`pass_source`] names.
fn host_source(file: &str, body: &str) -> String {
    if file == "render.wgsl" {
        body.to_owned()
    } else {
        pass_source(file, body)
    }
}

/// Pipeline-overridable constants by name, as `PipelineCompilationOptions::constants` takes them.
type Constants = Vec<(&'static str, f64)>;

/// Override values the host sets (`PipelineCompilationOptions::constants`), by file and entry
/// point: `passes/bin.rs` builds `scan` and `add` of `bin_scan.wgsl` at each `LEVEL` above 0,
/// `passes/g2p.rs` the fault-hook G2P. Every entry point is also built with none set.
fn host_constants() -> Vec<(&'static str, &'static str, Constants)> {
    let mut sets = vec![("g2p.wgsl", "main", vec![("FAULT_HOOK", 1.0)])];
    for level in 1..MAX_SCAN_LEVELS {
        for entry in ["scan", "add"] {
            sets.push(("bin_scan.wgsl", entry, vec![("LEVEL", level as f64)]));
        }
    }
    sets
}

/// A vertex buffer of a render pipeline, as `render.rs` lays it out: step mode, stride and
/// (location, offset, format) per attribute. Metal pulls vertices in the shader, so its writer
/// needs these.
struct VertexBuffer {
    step: msl::VertexBufferStepMode,
    stride: u32,
    attributes: &'static [(u32, u32, naga_types::VertexFormat)],
}

/// The render pipelines of `render.rs` and `live.rs`: vertex entry, fragment entry, the vertex
/// buffers in slot order.
fn render_pipelines() -> Vec<(&'static str, &'static str, Vec<VertexBuffer>)> {
    use naga_types::VertexFormat::{Float32, Float32x3, Float32x4};
    let mesh = || VertexBuffer {
        step: msl::VertexBufferStepMode::ByVertex,
        stride: 40,
        attributes: &[
            (0, 0, Float32x3),
            (1, 12, Float32x3),
            (2, 24, Float32x3),
            (3, 36, Float32),
        ],
    };
    let particles = |location| VertexBuffer {
        step: msl::VertexBufferStepMode::ByInstance,
        stride: 16,
        attributes: if location == 0 {
            &[(0, 0, Float32x4)]
        } else {
            &[(1, 0, Float32x4)]
        },
    };
    vec![
        (
            "sphere_vs",
            "sphere_fs",
            vec![VertexBuffer {
                step: msl::VertexBufferStepMode::ByInstance,
                stride: 16,
                attributes: &[(0, 0, Float32x3), (1, 12, Float32)],
            }],
        ),
        ("mesh_vs", "mesh_fs", vec![mesh()]),
        ("mesh_vs", "water_fs", vec![mesh()]),
        (
            "line_vs",
            "line_fs",
            vec![VertexBuffer {
                step: msl::VertexBufferStepMode::ByVertex,
                stride: 28,
                attributes: &[(0, 0, Float32x3), (1, 12, Float32x4)],
            }],
        ),
        (
            "live_sphere_vs",
            "sphere_fs",
            vec![particles(0), particles(1)],
        ),
        ("surface_vs", "surface_fs", Vec::new()),
    ]
}

/// A Vulkan target: the SPIR-V version wgpu writes for that API version (the highest the API
/// accepts) and the device features that change the code, from the most basic device to a
/// robust Vulkan 1.3 one.
struct SpvTarget {
    env: &'static str,
    version: (u8, u8),
    zero_init: spv::ZeroInitializeWorkgroupMemoryMode,
    buffer_checks: naga::proc::BoundsCheckPolicy,
}

const SPV_TARGETS: [SpvTarget; 3] = [
    SpvTarget {
        env: "vulkan1.0",
        version: (1, 0),
        zero_init: spv::ZeroInitializeWorkgroupMemoryMode::Polyfill,
        buffer_checks: naga::proc::BoundsCheckPolicy::Restrict,
    },
    SpvTarget {
        env: "vulkan1.1",
        version: (1, 3),
        zero_init: spv::ZeroInitializeWorkgroupMemoryMode::Polyfill,
        buffer_checks: naga::proc::BoundsCheckPolicy::Restrict,
    },
    SpvTarget {
        env: "vulkan1.3",
        version: (1, 6),
        zero_init: spv::ZeroInitializeWorkgroupMemoryMode::Native,
        buffer_checks: naga::proc::BoundsCheckPolicy::Unchecked,
    },
];

/// Metal Shading Language versions: macOS 10.13's (the oldest Metal 2) and macOS 13's.
const MSL_VERSIONS: [(u8, u8); 2] = [(2, 0), (3, 0)];

/// HLSL shader models: FXC's last (5.1) and DXC's first (6.0).
const HLSL_MODELS: [hlsl::ShaderModel; 2] = [hlsl::ShaderModel::V5_1, hlsl::ShaderModel::V6_0];

/// One pipeline: a module's entry point with the constants it is built with.
struct Pipeline<'a> {
    file: &'a str,
    module: &'a naga::Module,
    info: &'a naga::valid::ModuleInfo,
    entry: String,
    stage: ShaderStage,
    constants: Constants,
}

impl Pipeline<'_> {
    fn name(&self) -> String {
        let constants: Vec<String> = self
            .constants
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        if constants.is_empty() {
            format!("{}:{}", self.file, self.entry)
        } else {
            format!("{}:{} [{}]", self.file, self.entry, constants.join(", "))
        }
    }
}

/// The group-0 resources of `module` in binding order: (binding, is a uniform, is written).
/// Every pass declares exactly the bindings its kernel's layout lists, so the module stands for
/// the layout the backends map.
fn bindings(module: &naga::Module) -> Vec<(ResourceBinding, bool, bool)> {
    let mut out: Vec<_> = module
        .global_variables
        .iter()
        .filter_map(|(_, var)| {
            let binding = var.binding?;
            match var.space {
                AddressSpace::Uniform => Some((binding, true, false)),
                AddressSpace::Storage { access } => {
                    Some((binding, false, access.contains(StorageAccess::STORE)))
                }
                _ => None,
            }
        })
        .collect();
    out.sort_by_key(|(b, _, _)| (b.group, b.binding));
    out
}

/// `spv::Options` as wgpu's Vulkan backend sets them for a device without optional features: the
/// layout's entries numbered densely in binding order.
fn spv_options(module: &naga::Module, target: &SpvTarget) -> spv::Options<'static> {
    use spv::Capability as C;
    // The capabilities every Vulkan device has; Surge asks for no feature that adds one.
    let capabilities = [
        C::Shader,
        C::Matrix,
        C::Sampled1D,
        C::Image1D,
        C::ImageQuery,
        C::DerivativeControl,
        C::StorageImageExtendedFormats,
    ];
    let binding_map = bindings(module)
        .into_iter()
        .enumerate()
        .map(|(i, (binding, _, _))| {
            let info = spv::BindingInfo {
                descriptor_set: binding.group,
                binding: i as u32,
                binding_array_size: None,
            };
            (binding, info)
        })
        .collect();
    spv::Options {
        lang_version: target.version,
        binding_map,
        flags: spv::WriterFlags::LABEL_VARYINGS | spv::WriterFlags::FORCE_POINT_SIZE,
        capabilities: Some(capabilities.into_iter().collect()),
        bounds_check_policies: naga::proc::BoundsCheckPolicies {
            index: naga::proc::BoundsCheckPolicy::Restrict,
            buffer: target.buffer_checks,
            image_load: naga::proc::BoundsCheckPolicy::Restrict,
            binding_array: naga::proc::BoundsCheckPolicy::Unchecked,
        },
        zero_initialize_workgroup_memory: target.zero_init,
        use_storage_input_output_16: false,
        fake_missing_bindings: false,
        ..Default::default()
    }
}

/// `msl::Options` as wgpu's Metal backend sets them: buffers in binding order from slot 0, then
/// the buffer-sizes slot (for storage buffers and vertex pulling).
fn msl_options(p: &Pipeline<'_>, module: &naga::Module, version: (u8, u8)) -> msl::Options {
    let mut resources = msl::BindingMap::default();
    let mut slot = 0;
    let mut has_storage = false;
    for (binding, uniform, written) in bindings(module) {
        has_storage |= !uniform;
        let target = msl::BindTarget {
            buffer: Some(slot),
            mutable: written,
            ..Default::default()
        };
        resources.insert(binding, target);
        slot += 1;
    }
    let sizes_buffer = (has_storage || p.stage == ShaderStage::Vertex).then_some(slot);
    let entry = msl::EntryPointResources {
        resources,
        immediates_buffer: None,
        sizes_buffer,
    };
    msl::Options {
        lang_version: version,
        fake_missing_bindings: false,
        per_entry_point_map: [(p.entry.clone(), entry)].into_iter().collect(),
        bounds_check_policies: naga::proc::BoundsCheckPolicies {
            index: naga::proc::BoundsCheckPolicy::Restrict,
            buffer: naga::proc::BoundsCheckPolicy::Restrict,
            image_load: naga::proc::BoundsCheckPolicy::Restrict,
            binding_array: naga::proc::BoundsCheckPolicy::Unchecked,
        },
        ..Default::default()
    }
}

/// `hlsl::Options` as wgpu's DX12 backend sets them: uniforms in CBV registers, read-only storage
/// in SRVs, written storage in UAVs, each counted from 0 in binding order, and the special
/// constants (first vertex, workgroup count) in the CBV after the last.
fn hlsl_options(module: &naga::Module, model: hlsl::ShaderModel) -> hlsl::Options {
    let mut binding_map = hlsl::BindingMap::default();
    let (mut cbv, mut srv, mut uav) = (0, 0, 0);
    for (binding, uniform, written) in bindings(module) {
        let counter = match (uniform, written) {
            (true, _) => &mut cbv,
            (false, false) => &mut srv,
            (false, true) => &mut uav,
        };
        let target = hlsl::BindTarget {
            space: 0,
            register: *counter,
            binding_array_size: None,
            dynamic_storage_buffer_offsets_index: None,
            restrict_indexing: false,
        };
        *counter += 1;
        binding_map.insert(binding, target);
    }
    hlsl::Options {
        shader_model: model,
        binding_map,
        fake_missing_bindings: false,
        special_constants_binding: Some(hlsl::BindTarget {
            space: 0,
            register: cbv,
            binding_array_size: None,
            dynamic_storage_buffer_offsets_index: None,
            restrict_indexing: false,
        }),
        ..Default::default()
    }
}

/// Fails, saying how to install it, unless `spirv-val` runs: a missing validator must not pass as
/// validated SPIR-V.
fn require_spirv_val() {
    let found = Command::new("spirv-val")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        found,
        "spirv-val not found: install SPIRV-Tools (on Debian/Ubuntu: apt-get install spirv-tools; \
         scripts/test installs it when run as root)"
    );
}

/// Writes `p`'s SPIR-V for `target` to a file under `dir` and runs `spirv-val` on it; the file is
/// kept on failure for a closer look.
fn check_spirv(
    p: &Pipeline<'_>,
    module: &naga::Module,
    info: &naga::valid::ModuleInfo,
    target: &SpvTarget,
    dir: &Path,
    index: usize,
) -> Result<(), String> {
    let options = spv_options(module, target);
    let pipeline = spv::PipelineOptions {
        shader_stage: p.stage,
        entry_point: p.entry.clone(),
    };
    let words =
        spv::write_vec(module, info, &options, Some(&pipeline)).map_err(|e| format!("{e}"))?;
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let stem = p.file.trim_end_matches(".wgsl");
    let path = dir.join(format!("{stem}.{}.{index}.{}.spv", p.entry, target.env));
    std::fs::write(&path, bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    let out = Command::new("spirv-val")
        .args(["--target-env", target.env])
        .arg(&path)
        .output()
        .map_err(|e| format!("spirv-val: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "spirv-val --target-env {} {}:\n{}{}",
            target.env,
            path.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    std::fs::remove_file(&path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Every backend translation of one pipeline; the errors, each naming pipeline and backend.
fn translate(p: &Pipeline<'_>, dir: &Path, index: usize) -> Vec<String> {
    let mut errors = Vec::new();
    let mut fail =
        |backend: String, e: String| errors.push(format!("{}: {backend}: {e}", p.name()));
    let mut constants = naga::back::PipelineConstants::default();
    for (name, value) in &p.constants {
        constants.insert((*name).to_owned(), *value);
    }
    let (module, info) = match naga::back::pipeline_constants::process_overrides(
        p.module,
        p.info,
        Some((p.stage, &p.entry)),
        &constants,
    ) {
        Ok(resolved) => resolved,
        Err(e) => return vec![format!("{}: process_overrides: {e}", p.name())],
    };

    for target in &SPV_TARGETS {
        if let Err(e) = check_spirv(p, &module, &info, target, dir, index) {
            fail(format!("SPIR-V {}", target.env), e);
        }
    }

    let render = render_pipelines();
    let vertex = render.iter().find(|(vs, _, _)| *vs == p.entry);
    for version in MSL_VERSIONS {
        let options = msl_options(p, &module, version);
        let vertex_buffer_mappings = vertex
            .map(|(_, _, buffers)| {
                buffers
                    .iter()
                    .enumerate()
                    .map(|(slot, buffer)| msl::VertexBufferMapping {
                        // wgpu counts vertex buffers down from Metal's last buffer slot (30).
                        id: 30 - slot as u32,
                        stride: buffer.stride,
                        step_mode: buffer.step,
                        attributes: buffer
                            .attributes
                            .iter()
                            .map(|&(shader_location, offset, format)| msl::AttributeMapping {
                                shader_location,
                                offset,
                                format,
                            })
                            .collect(),
                    })
                    .collect()
            })
            .unwrap_or_default();
        let pipeline = msl::PipelineOptions {
            entry_point: Some((p.stage, p.entry.clone())),
            allow_and_force_point_size: false,
            vertex_pulling_transform: true,
            vertex_buffer_mappings,
            ..Default::default()
        };
        if let Err(e) = msl::write_string(&module, &info, &options, &pipeline) {
            fail(format!("MSL {}.{}", version.0, version.1), format!("{e}"));
        }
    }

    // The vertex stage writes only the varyings its fragment stage reads; wgpu looks the fragment
    // entry up in the module as compiled, before the vertex stage's overrides trimmed it.
    let fragment = vertex.and_then(|(_, fs, _)| hlsl::FragmentEntryPoint::new(p.module, fs));
    for model in HLSL_MODELS {
        let options = hlsl_options(&module, model);
        let pipeline = hlsl::PipelineOptions {
            entry_point: Some((p.stage, p.entry.clone())),
        };
        let mut out = String::new();
        let result = hlsl::Writer::new(&mut out, &options, &pipeline).write(
            &module,
            &info,
            fragment.as_ref(),
        );
        if let Err(e) = result {
            fail(format!("HLSL SM {}", model.to_str()), format!("{e}"));
        }
    }
    errors
}

#[test]
fn every_pipeline_translates_to_spirv_msl_and_hlsl() {
    let t0 = Instant::now();
    require_spirv_val();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("shader_targets");
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));

    let mut files: Vec<String> = std::fs::read_dir(shader_dir())
        .expect("shaders/")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .map(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .expect("utf-8")
                .to_owned()
        })
        .collect();
    files.sort();
    assert!(
        files.len() > 20,
        "pass shaders in {}",
        shader_dir().display()
    );

    let mut failures = Vec::new();
    let mut modules = Vec::new();
    for file in &files {
        let body = std::fs::read_to_string(shader_dir().join(file)).expect("readable shader");
        let source = host_source(file, &body);
        let module = match naga::front::wgsl::parse_str(&source) {
            Ok(m) => m,
            Err(e) => {
                failures.push(format!("{file}: {}", e.emit_to_string(&source)));
                continue;
            }
        };
        let info = match naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        {
            Ok(info) => info,
            Err(e) => {
                failures.push(format!("{file}: {}", e.emit_to_string(&source)));
                continue;
            }
        };
        modules.push((file.as_str(), module, info));
    }

    // Every override a module declares must have the host's values here, and every value here
    // must name a live entry point and override: else the test would skip what the host builds.
    let sets = host_constants();
    for (file, module, _) in &modules {
        for (_, o) in module.overrides.iter() {
            let name = o.name.as_deref().unwrap_or("<unnamed>");
            let known = sets
                .iter()
                .any(|(f, _, set)| f == file && set.iter().any(|(k, _)| *k == name));
            if !known {
                failures.push(format!(
                    "{file}: override {name} is not in host_constants(): add the values the \
                     host sets"
                ));
            }
        }
    }
    for (file, entry, set) in &sets {
        let module = modules.iter().find(|(f, _, _)| f == file);
        let live = module.is_some_and(|(_, m, _)| {
            m.entry_points.iter().any(|ep| ep.name == *entry)
                && set.iter().all(|(k, _)| {
                    m.overrides
                        .iter()
                        .any(|(_, o)| o.name.as_deref() == Some(*k))
                })
        });
        if !live {
            failures.push(format!(
                "host_constants(): {file}:{entry} {set:?} names no entry point or override"
            ));
        }
    }

    let mut pipelines = Vec::new();
    for (file, module, info) in &modules {
        for ep in &module.entry_points {
            let variants = std::iter::once(Vec::new()).chain(
                sets.iter()
                    .filter(|(f, e, _)| f == file && *e == ep.name)
                    .map(|(_, _, set)| set.clone()),
            );
            for constants in variants {
                pipelines.push(Pipeline {
                    file,
                    module,
                    info,
                    entry: ep.name.clone(),
                    stage: ep.stage,
                    constants,
                });
            }
        }
    }
    let render = render_pipelines();
    for (vs, fs, _) in &render {
        for entry in [vs, fs] {
            assert!(
                pipelines
                    .iter()
                    .any(|p| p.file == "render.wgsl" && p.entry == *entry),
                "render.wgsl: entry point {entry}"
            );
        }
    }

    failures.par_extend(
        pipelines
            .par_iter()
            .enumerate()
            .flat_map_iter(|(i, p)| translate(p, &dir, i)),
    );
    assert!(
        failures.is_empty(),
        "{} failure(s):\n\n{}",
        failures.len(),
        failures.join("\n\n")
    );
    eprintln!(
        "{} modules, {} pipelines: SPIR-V ({}) validated by spirv-val, MSL {:?}, HLSL {:?}, in {:.1} s",
        modules.len(),
        pipelines.len(),
        SPV_TARGETS.map(|t| t.env).join(", "),
        MSL_VERSIONS,
        HLSL_MODELS.map(|m| m.to_str()),
        t0.elapsed().as_secs_f64()
    );
}
