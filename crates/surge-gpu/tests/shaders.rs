//! Every WGSL file in `shaders/` parses and validates with naga (preludes prepended as the host
//! does), and every Rust struct shared with WGSL matches naga's reflected size and member offsets
//! (shared structs are checked, not trusted). The test fails if it found no shader to check.

use std::path::{Path, PathBuf};

use surge_core::gpu::GpuParams;
use surge_gpu::buffers::ChunkUniform;
use surge_gpu::shader::{CG, COMMON, PRESSURE, SURFACE, pass_source, with_prelude};

fn shader_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shaders")
}

fn wgsl_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            wgsl_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "wgsl") {
            out.push(path);
        }
    }
}

fn validate(name: &str, source: &str) -> Result<naga::Module, String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| format!("{name}: {}", e.emit_to_string(source)))?;
    Ok(module)
}

#[test]
fn every_shader_parses_and_validates() {
    let mut files = Vec::new();
    wgsl_files(&shader_dir(), &mut files);
    files.sort();
    let passes: Vec<_> = files
        .iter()
        .filter(|p| !p.starts_with(shader_dir().join("shared")))
        .collect();
    assert!(
        !passes.is_empty(),
        "no pass shaders found under {}",
        shader_dir().display()
    );
    let mut failures = Vec::new();
    for path in &files {
        let body = std::fs::read_to_string(path).expect("readable shader");
        let first = body.lines().next().unwrap_or("");
        if !first.starts_with("//") {
            failures.push(format!(
                "{}: must open with a one-line comment saying what it computes",
                path.display()
            ));
        }
        // The prelude validates on its own, the surface header after it; passes validate with
        // their preludes prepended, as the host builds them.
        let file_name = path
            .file_name()
            .and_then(|n| n.to_str())
            .expect("utf-8 name");
        let source = if !path.starts_with(shader_dir().join("shared")) {
            pass_source(file_name, &body)
        } else if body == COMMON {
            body
        } else if body == PRESSURE || body == CG {
            // The pressure and CG headers name bindings their passes declare: they are validated
            // within each of them.
            continue;
        } else {
            with_prelude(&body)
        };
        if let Err(e) = validate(&path.display().to_string(), &source) {
            failures.push(e);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    eprintln!("validated {} shaders", files.len());
}

/// Asserts that struct `name` of `source` (called `what` in messages) has Rust's `size` and, in
/// order, `members` at their Rust offsets.
fn assert_layout(what: &str, source: &str, name: &str, size: usize, members: &[(&str, usize)]) {
    let module = validate(what, source).expect("validates");
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("struct {name} in {what}"));
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).expect("layout");
    let naga::TypeInner::Struct {
        members: wgsl,
        span,
    } = &ty.inner
    else {
        panic!("{name} is not a struct")
    };
    assert_eq!(*span as usize, size, "{what}: {name}: size");
    assert_eq!(layouter[handle].size as usize, size, "{what}: {name}: size");
    assert_eq!(wgsl.len(), members.len(), "{what}: {name}: member count");
    for (m, (member, offset)) in wgsl.iter().zip(members) {
        assert_eq!(
            m.name.as_deref(),
            Some(*member),
            "{what}: {name}: member order"
        );
        assert_eq!(
            m.offset as usize, *offset,
            "{what}: {name}: offset of {member}"
        );
    }
}

/// [`assert_layout`] of struct `name` in the prelude.
fn assert_prelude_layout(name: &str, size: usize, members: &[(&str, usize)]) {
    assert_layout("common.wgsl", COMMON, name, size, members);
}

#[test]
fn params_struct_matches_wgsl_layout() {
    let rust = [
        ("dims", std::mem::offset_of!(GpuParams, dims)),
        ("face_counts", std::mem::offset_of!(GpuParams, face_counts)),
        ("gravity_dt", std::mem::offset_of!(GpuParams, gravity_dt)),
        ("dx", std::mem::offset_of!(GpuParams, dx)),
        ("inv_dx", std::mem::offset_of!(GpuParams, inv_dx)),
        ("flip_ratio", std::mem::offset_of!(GpuParams, flip_ratio)),
        ("density", std::mem::offset_of!(GpuParams, density)),
        (
            "particle_count",
            std::mem::offset_of!(GpuParams, particle_count),
        ),
        ("kernel", std::mem::offset_of!(GpuParams, kernel)),
        ("transfer", std::mem::offset_of!(GpuParams, transfer)),
        (
            "runaway_speed",
            std::mem::offset_of!(GpuParams, runaway_speed),
        ),
    ];
    assert_prelude_layout("Params", std::mem::size_of::<GpuParams>(), &rust);
}

#[test]
fn chunk_struct_matches_wgsl_layout() {
    let rust = [
        ("first", std::mem::offset_of!(ChunkUniform, first)),
        ("count", std::mem::offset_of!(ChunkUniform, count)),
        ("index", std::mem::offset_of!(ChunkUniform, index)),
        ("chunks", std::mem::offset_of!(ChunkUniform, chunks)),
    ];
    assert_prelude_layout("Chunk", std::mem::size_of::<ChunkUniform>(), &rust);
}

/// The `Surface` block of `shared/surface.wgsl` matches `GpuSurfaceParams` in every surface shader,
/// each built as the host builds it (prelude, surface header, pass).
#[test]
fn surface_struct_matches_wgsl_layout_in_every_surface_shader() {
    use surge_core::gpu_surface::GpuSurfaceParams as S;
    let rust = [
        ("nodes", std::mem::offset_of!(S, nodes)),
        ("bins", std::mem::offset_of!(S, bins)),
        ("origin_spacing", std::mem::offset_of!(S, origin_spacing)),
        ("domain_radius", std::mem::offset_of!(S, domain_radius)),
        ("bin_size_kernel", std::mem::offset_of!(S, bin_size_kernel)),
        ("particle_count", std::mem::offset_of!(S, particle_count)),
        ("smoothing", std::mem::offset_of!(S, smoothing)),
        ("keep", std::mem::offset_of!(S, keep)),
        (
            "smoothing_weight",
            std::mem::offset_of!(S, smoothing_weight),
        ),
    ];
    assert!(
        SURFACE.contains("struct Surface {"),
        "shared/surface.wgsl declares Surface"
    );
    let mut checked = 0;
    for name in ["surface_bin.wgsl", "surface_phi.wgsl", "surface_mesh.wgsl"] {
        let body = std::fs::read_to_string(shader_dir().join(name)).expect("surface shader");
        assert!(
            !body.contains("struct Surface"),
            "{name}: Surface comes from the header"
        );
        let source = pass_source(name, &body);
        assert_layout(name, &source, "Surface", std::mem::size_of::<S>(), &rust);
        checked += 1;
    }
    assert_eq!(checked, 3);
}

#[test]
fn volume_struct_matches_wgsl_layout() {
    use surge_core::gpu::VolumeParams;
    let rust = [
        ("kappa", std::mem::offset_of!(VolumeParams, kappa)),
        (
            "particles_per_cell",
            std::mem::offset_of!(VolumeParams, particles_per_cell),
        ),
        ("has_solids", std::mem::offset_of!(VolumeParams, has_solids)),
        ("reserved", std::mem::offset_of!(VolumeParams, reserved)),
    ];
    let body = std::fs::read_to_string(shader_dir().join("volume.wgsl")).expect("volume shader");
    assert_layout(
        "volume.wgsl",
        &with_prelude(&body),
        "Volume",
        std::mem::size_of::<VolumeParams>(),
        &rust,
    );
}

/// The pipeline figures `surge_gpu::required_limits` is computed from ([`surge_gpu::limits::SHADERS`])
/// against naga's reflection of the WGSL: every compute shader the simulation and the surface
/// reconstruction build is listed; each listed file's bindings match its layout's kinds exactly (a
/// uniform where the layout has one, `read` storage where it is read-only, `read_write` where it
/// is read-write), fit in it, and leave no layout entry without a variable; every entry point runs at most 256×1×1 threads; and the table's workgroup memory is
/// that of the file's most demanding entry point, to the byte.
#[test]
fn limit_table_matches_the_shaders() {
    use surge_gpu::kernel::Binding;
    use surge_gpu::limits::SHADERS;
    let wg = surge_core::gpu::WORKGROUP_SIZE;
    // Compute shaders that are not part of a simulation or a surface: `surge bench`'s bandwidth
    // probe (two bindings) and the preview renderer (a render pipeline).
    let tools = ["bandwidth_copy", "render"];
    let mut files = Vec::new();
    wgsl_files(&shader_dir(), &mut files);
    for path in files
        .iter()
        .filter(|p| !p.starts_with(shader_dir().join("shared")))
    {
        let stem = path.file_stem().and_then(|s| s.to_str()).expect("name");
        assert!(
            tools.contains(&stem) || SHADERS.iter().any(|s| s.shader == stem),
            "{stem}.wgsl is missing from surge_gpu::limits::SHADERS"
        );
    }
    let mut failures = Vec::new();
    for entry in SHADERS {
        let file = format!("{}.wgsl", entry.shader);
        let body = std::fs::read_to_string(shader_dir().join(&file)).expect("readable shader");
        let source = pass_source(&file, &body);
        let module = naga::front::wgsl::parse_str(&source).expect("parses");
        let info = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .expect("validates");
        let mut declared = vec![false; entry.bindings.len()];
        for (_, var) in module.global_variables.iter() {
            let Some(rb) = &var.binding else { continue };
            let name = var.name.as_deref().unwrap_or("?");
            assert_eq!(rb.group, 0, "{file}: {name} is not in group 0");
            let Some(layout) = entry.bindings.get(rb.binding as usize) else {
                failures.push(format!(
                    "{file}: {name} at binding {} beyond the layout",
                    rb.binding
                ));
                continue;
            };
            declared[rb.binding as usize] = true;
            // Exactly the access the shader declares: `read` is read-only, `read_write` is
            // read-write (a read-write layout entry for a `read` variable would hide a binding
            // list that is out of order).
            let ok = match (var.space, layout) {
                (naga::AddressSpace::Uniform, Binding::Uniform) => true,
                (naga::AddressSpace::Storage { access }, Binding::ReadOnly) => {
                    !access.contains(naga::StorageAccess::STORE)
                }
                (naga::AddressSpace::Storage { access }, Binding::ReadWrite) => {
                    access.contains(naga::StorageAccess::STORE)
                }
                _ => false,
            };
            if !ok {
                failures.push(format!(
                    "{file}: {name} ({:?}) at binding {} is {layout:?} in the layout",
                    var.space, rb.binding
                ));
            }
        }
        for (b, _) in declared.iter().enumerate().filter(|(_, d)| !**d) {
            failures.push(format!(
                "{file}: the layout has binding {b} ({:?}), the shader declares none",
                entry.bindings[b]
            ));
        }
        let mut most = 0;
        for (i, ep) in module.entry_points.iter().enumerate() {
            let [x, y, z] = ep.workgroup_size;
            if x > wg || y > 1 || z > 1 {
                failures.push(format!("{file}: {} runs {x}×{y}×{z} threads", ep.name));
            }
            let uses = info.get_entry_point(i);
            let bytes: u32 = module
                .global_variables
                .iter()
                .filter(|(h, v)| v.space == naga::AddressSpace::WorkGroup && !uses[*h].is_empty())
                .map(|(_, v)| module.types[v.ty].inner.size(module.to_ctx()))
                .sum();
            most = most.max(bytes);
        }
        if most != entry.workgroup_bytes {
            failures.push(format!(
                "{file}: its entry points use up to {most} bytes of workgroup memory, the table says {}",
                entry.workgroup_bytes
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The `u32` constants of a composed shader, by name.
fn u32_constants(module: &naga::Module) -> Vec<(String, u32)> {
    module
        .constants
        .iter()
        .filter_map(|(_, c)| {
            let name = c.name.clone()?;
            match module.global_expressions[c.init] {
                naga::Expression::Literal(naga::Literal::U32(v)) => Some((name, v)),
                _ => None,
            }
        })
        .collect()
}

/// The words of the solvers' scalar blocks, which the host reads and writes by index, are the
/// shaders' own: every `SCALAR_*` and `METHOD_*` constant of the pressure shaders (their prelude
/// included) equals the constant of that name in `surge_gpu::passes::pressure` (or, for the
/// prelude's report words 0..3, the row layout `frame_block_stats` reads), and the viscosity
/// shader's `V_*` report words equal `surge_gpu::passes::viscosity`'s `SCALAR_*`. A word a shader
/// declares that the table does not know fails too, so none goes unchecked.
#[test]
fn solver_words_match_the_host() {
    use surge_gpu::passes::{pressure as p, viscosity as v};
    let pressure: &[(&str, u32)] = &[
        ("METHOD_JACOBI", p::METHOD_JACOBI),
        ("METHOD_RBGS", p::METHOD_RBGS),
        ("METHOD_PCG", p::METHOD_PCG),
        ("METHOD_MGPCG", p::METHOD_MGPCG),
        ("COARSEST_SWEEPS", p::COARSEST_SWEEPS),
        // The report words of the prelude: the frame block's row, words 0..3 (sim.rs).
        ("SCALAR_ITERATIONS", 0),
        ("SCALAR_RESIDUAL", 1),
        ("SCALAR_CONVERGED", 2),
        ("SCALAR_MAX_DIVERGENCE", 3),
        ("SCALAR_DONE", p::SCALAR_DONE),
        ("SCALAR_BNORM", p::SCALAR_BNORM),
        ("SCALAR_B_MEAN", p::SCALAR_B_MEAN),
        ("SCALAR_RHO", p::SCALAR_RHO),
        ("SCALAR_ALPHA", p::SCALAR_ALPHA),
        ("SCALAR_BETA", p::SCALAR_BETA),
        ("SCALAR_OPEN", p::SCALAR_OPEN),
        ("SCALAR_UNKNOWNS", p::SCALAR_UNKNOWNS),
        ("SCALAR_SINGULAR", p::SCALAR_SINGULAR),
        ("SCALAR_X_MEAN", p::SCALAR_X_MEAN),
        ("SCALAR_BEST", p::SCALAR_BEST),
        ("SCALAR_STALE", p::SCALAR_STALE),
        ("SCALAR_Z_MEAN", p::SCALAR_Z_MEAN),
        ("SCALAR_OVER", p::SCALAR_OVER),
        ("SCALAR_GATE", p::SCALAR_GATE),
    ];
    let viscosity: &[(&str, u32)] = &[
        ("V_ITERATIONS", v::SCALAR_ITERATIONS as u32),
        ("V_RESIDUAL", v::SCALAR_RESIDUAL as u32),
        ("V_CONVERGED", v::SCALAR_CONVERGED as u32),
        ("V_DONE", v::SCALAR_DONE as u32),
    ];
    let word = |name: &str| name.starts_with("SCALAR_") || name.starts_with("METHOD_");
    let mut failures = Vec::new();
    let mut checked = 0;
    let mut files = Vec::new();
    wgsl_files(&shader_dir(), &mut files);
    for path in files
        .iter()
        .filter(|p| !p.starts_with(shader_dir().join("shared")))
    {
        let file = path.file_name().and_then(|n| n.to_str()).expect("utf-8");
        // The pressure shaders' every word is known; the viscosity shader's report words are.
        let (table, strict) = if file.starts_with("pressure_") {
            (pressure, true)
        } else if file == "viscosity.wgsl" {
            (viscosity, false)
        } else {
            continue;
        };
        let body = std::fs::read_to_string(path).expect("readable shader");
        let module = validate(file, &pass_source(file, &body)).expect("valid shader");
        for (name, value) in u32_constants(&module) {
            match table.iter().find(|&&(k, _)| k == name) {
                Some(&(_, host)) => {
                    checked += 1;
                    if host != value {
                        failures.push(format!("{file}: {name} is {value}, the host's is {host}"));
                    }
                }
                None if strict && word(&name) => {
                    failures.push(format!("{file}: {name} = {value} has no host constant"))
                }
                None => {}
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(checked >= 40, "only {checked} words checked");
    eprintln!("{checked} solver words match the host's");
}

/// The ghost-fluid level set's step limit beside obstacles is the host's: `ghost_phi.wgsl`'s
/// `GHOST_EXTEND_STEPS` equals `surge_core::surface::GHOST_EXTEND_STEPS`, which the CPU twin uses.
#[test]
fn ghost_extension_steps_match_the_host() {
    let file = "ghost_phi.wgsl";
    let body = std::fs::read_to_string(shader_dir().join(file)).expect("readable shader");
    let module = validate(file, &pass_source(file, &body)).expect("valid shader");
    let steps = u32_constants(&module)
        .into_iter()
        .find(|(name, _)| name == "GHOST_EXTEND_STEPS")
        .map(|(_, v)| v);
    assert_eq!(steps, Some(surge_core::surface::GHOST_EXTEND_STEPS));
}
