//! The scene file boundary: TOML text to a validated [`Scene`], with every problem located by file,
//! key and line.
//!
//! Parsing uses serde with `deny_unknown_fields` on spanned raw structs; the spans of every key are kept
//! so that the semantic checks of [`Scene::validate`] can point at the line that holds the value.

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

mod emitters;

use crate::scene::{
    Domain, FluidBox, FreeSurface, Kernel, Physics, PressureSolver, Problem, Scene, SolverSettings,
    TimeSettings, Transfer, WallSlip,
};

/// One located problem of a scene file.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneError {
    /// Dotted key path (`domain.cell_size`), or empty where the problem is not a key's (syntax).
    pub key: String,
    /// 1-based line, where the problem has one.
    pub line: Option<usize>,
    /// 1-based column, where the problem has one.
    pub column: Option<usize>,
    /// What is wrong.
    pub message: String,
}

/// Why a scene file was refused: every problem found, each naming the file, key and line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneFileError {
    /// The file could not be read.
    #[error("{path}: cannot read scene file: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file was read but is not a valid scene.
    #[error("{}", format_problems(.path, .problems))]
    Invalid {
        /// The file (or `<scene>` for text without a file).
        path: PathBuf,
        /// Every problem, in file order.
        problems: Vec<SceneError>,
    },
}

fn format_problems(path: &Path, problems: &[SceneError]) -> String {
    let mut out = String::new();
    for (n, p) in problems.iter().enumerate() {
        if n > 0 {
            out.push('\n');
        }
        out.push_str(&path.display().to_string());
        if let Some(line) = p.line {
            out.push_str(&format!(":{line}"));
            if let Some(col) = p.column {
                out.push_str(&format!(":{col}"));
            }
        }
        out.push_str(": ");
        if !p.key.is_empty() {
            out.push_str(&p.key);
            out.push_str(": ");
        }
        out.push_str(&p.message);
    }
    out
}

/// Reads, parses and validates a scene file. `memory_budget` as in [`Scene::validate`].
pub fn load_scene(path: &Path, memory_budget: Option<u64>) -> Result<Scene, SceneFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| SceneFileError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse_scene(&text, path, memory_budget)
}

/// Parses and validates scene text; `path` only names it in messages.
pub fn parse_scene(
    text: &str,
    path: &Path,
    memory_budget: Option<u64>,
) -> Result<Scene, SceneFileError> {
    let invalid = |problems| SceneFileError::Invalid {
        path: path.to_owned(),
        problems,
    };
    let raw: RawScene = match toml::from_str(text) {
        Ok(raw) => raw,
        Err(e) => {
            let (line, column, key) = match e.span() {
                Some(span) => {
                    let (l, c) = line_col(text, span.start);
                    (Some(l), Some(c), key_path_at(text, span.start))
                }
                None => (None, None, String::new()),
            };
            let message = e.message().trim().to_owned();
            return Err(invalid(vec![SceneError {
                key,
                line,
                column,
                message,
            }]));
        }
    };
    let mut spans = HashMap::new();
    // OBJ files of mesh obstacles are named relative to the scene file.
    let base = path.parent().unwrap_or(Path::new(""));
    // Problems of the file's shape that the scene model cannot hold (a sphere's key on a box).
    let mut structural = Vec::new();
    let (scene, obstacle_problems) = raw.into_scene(&mut spans, base, &mut structural);
    let problems = if structural.is_empty() {
        // An obstacle whose tables did not convert holds placeholders: report its conversion
        // problems only.
        let broken: Vec<String> = obstacle_problems
            .iter()
            .map(|p| obstacle_prefix(&p.key))
            .collect();
        let mut problems = obstacle_problems;
        problems.extend(
            scene
                .validate(memory_budget)
                .into_iter()
                .filter(|p| !broken.contains(&obstacle_prefix(&p.key))),
        );
        problems
    } else {
        structural.extend(obstacle_problems);
        structural
    };
    if problems.is_empty() {
        return Ok(scene);
    }
    let mut located: Vec<SceneError> = problems
        .into_iter()
        .map(|Problem { key, message }| {
            let span = spans
                .get(&key)
                .cloned()
                .or_else(|| key.split('.').next().and_then(|t| spans.get(t).cloned()))
                // A missing table (`[[fluid]]`) has no span: point at the end of the file,
                // where it would go.
                .or(Some(text.len()..text.len()));
            let (line, column) = match span {
                Some(s) => {
                    let (l, c) = line_col(text, s.start);
                    (Some(l), Some(c))
                }
                None => (None, None),
            };
            SceneError {
                key,
                line,
                column,
                message,
            }
        })
        .collect();
    located.sort_by_key(|e| e.line.unwrap_or(usize::MAX));
    Err(invalid(located))
}

/// `obstacle[n]` of a key under an obstacle table, else the empty string.
fn obstacle_prefix(key: &str) -> String {
    match key.split_once(']') {
        Some((head, _)) if head.starts_with("obstacle[") => format!("{head}]"),
        _ => String::new(),
    }
}

/// 1-based line and column of byte `offset` in `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// The dotted key path of the `key = value` line holding byte `offset`: the nearest table header above
/// it and the key before `=`. Used to name the key of a serde error, whose message may not.
fn key_path_at(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[offset..].find('\n').map_or(text.len(), |i| offset + i);
    let line = text[line_start..line_end].trim();
    let table = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_owned());
    if line.starts_with('[') {
        return line
            .trim_matches(|c| c == '[' || c == ']')
            .trim()
            .to_owned();
    }
    let key = line.split('=').next().unwrap_or("").trim();
    let key = if key.contains(' ') || key.starts_with('#') {
        ""
    } else {
        key
    };
    match (table, key.is_empty()) {
        (Some(t), false) => format!("{t}.{key}"),
        (Some(t), true) => t,
        (None, _) => key.to_owned(),
    }
}

type S<T> = Spanned<T>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    domain: S<RawDomain>,
    #[serde(default)]
    time: Option<S<RawTime>>,
    #[serde(default)]
    physics: Option<S<RawPhysics>>,
    #[serde(default)]
    solver: Option<S<RawSolver>>,
    #[serde(default)]
    fluid: Vec<S<RawFluid>>,
    #[serde(default)]
    obstacle: Vec<S<crate::obstacle_file::RawObstacle>>,
    #[serde(default)]
    emitter: Vec<S<emitters::RawEmitter>>,
    #[serde(default)]
    sink: Vec<S<emitters::RawSink>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDomain {
    size: S<[f64; 3]>,
    cell_size: S<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTime {
    fps: Option<S<f64>>,
    frames: Option<S<u32>>,
    cfl: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPhysics {
    gravity: Option<S<[f64; 3]>>,
    density: Option<S<f64>>,
    viscosity: Option<S<f64>>,
    viscous_walls: Option<S<RawWallSlip>>,
    volume_correction: Option<S<f64>>,
    surface_tension: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSolver {
    transfer: Option<S<RawTransfer>>,
    flip_ratio: Option<S<f64>>,
    kernel: Option<S<RawKernel>>,
    pressure: Option<S<RawPressure>>,
    tolerance: Option<S<f64>>,
    max_iterations: Option<S<u32>>,
    sor_omega: Option<S<f64>>,
    free_surface: Option<S<RawFreeSurface>>,
    particles_per_cell: Option<S<u32>>,
    jitter_surface: Option<S<bool>>,
    seed: Option<S<u64>>,
    max_particles: Option<S<u64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFluid {
    min: S<[f64; 3]>,
    max: S<[f64; 3]>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum RawFreeSurface {
    CellCentre,
    GhostFluid,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum RawTransfer {
    Pic,
    Flip,
    Apic,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum RawWallSlip {
    NoSlip,
    FreeSlip,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum RawKernel {
    Linear,
    Quadratic,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum RawPressure {
    Jacobi,
    Rbgs,
    Pcg,
    Mgpcg,
    Auto,
}

/// Records the span of `key` and returns the value.
pub(crate) fn take<T>(spans: &mut HashMap<String, Range<usize>>, key: &str, v: S<T>) -> T {
    spans.insert(key.to_owned(), v.span());
    v.into_inner()
}

/// Like [`take`] for an optional key, falling back to `default`.
fn take_or<T>(
    spans: &mut HashMap<String, Range<usize>>,
    key: &str,
    v: Option<S<T>>,
    default: T,
) -> T {
    v.map_or(default, |v| take(spans, key, v))
}

impl RawScene {
    fn into_scene(
        self,
        spans: &mut HashMap<String, Range<usize>>,
        base: &Path,
        structural: &mut Vec<Problem>,
    ) -> (Scene, Vec<Problem>) {
        let d = take(spans, "domain", self.domain);
        let domain = Domain {
            size: take(spans, "domain.size", d.size),
            cell_size: take(spans, "domain.cell_size", d.cell_size),
        };

        let td = TimeSettings::default();
        let time = match self.time.map(|t| take(spans, "time", t)) {
            Some(t) => TimeSettings {
                fps: take_or(spans, "time.fps", t.fps, td.fps),
                frames: take_or(spans, "time.frames", t.frames, td.frames),
                cfl: take_or(spans, "time.cfl", t.cfl, td.cfl),
            },
            None => td,
        };

        let pd = Physics::default();
        let physics = match self.physics.map(|t| take(spans, "physics", t)) {
            Some(p) => Physics {
                gravity: take_or(spans, "physics.gravity", p.gravity, pd.gravity),
                density: take_or(spans, "physics.density", p.density, pd.density),
                viscosity: take_or(spans, "physics.viscosity", p.viscosity, pd.viscosity),
                viscous_walls: p.viscous_walls.map_or(pd.viscous_walls, |v| {
                    match take(spans, "physics.viscous_walls", v) {
                        RawWallSlip::NoSlip => WallSlip::NoSlip,
                        RawWallSlip::FreeSlip => WallSlip::FreeSlip,
                    }
                }),
                volume_correction: take_or(
                    spans,
                    "physics.volume_correction",
                    p.volume_correction,
                    pd.volume_correction,
                ),
                surface_tension: take_or(
                    spans,
                    "physics.surface_tension",
                    p.surface_tension,
                    pd.surface_tension,
                ),
            },
            None => pd,
        };

        let sd = SolverSettings::default();
        let solver = match self.solver.map(|t| take(spans, "solver", t)) {
            Some(s) => SolverSettings {
                transfer: s.transfer.map_or(sd.transfer, |v| {
                    match take(spans, "solver.transfer", v) {
                        RawTransfer::Pic => Transfer::Pic,
                        RawTransfer::Flip => Transfer::Flip,
                        RawTransfer::Apic => Transfer::Apic,
                    }
                }),
                flip_ratio: take_or(spans, "solver.flip_ratio", s.flip_ratio, sd.flip_ratio),
                kernel: s
                    .kernel
                    .map_or(sd.kernel, |v| match take(spans, "solver.kernel", v) {
                        RawKernel::Linear => Kernel::Linear,
                        RawKernel::Quadratic => Kernel::Quadratic,
                    }),
                pressure: s.pressure.map_or(sd.pressure, |v| {
                    match take(spans, "solver.pressure", v) {
                        RawPressure::Jacobi => PressureSolver::Jacobi,
                        RawPressure::Rbgs => PressureSolver::Rbgs,
                        RawPressure::Pcg => PressureSolver::Pcg,
                        RawPressure::Mgpcg => PressureSolver::Mgpcg,
                        RawPressure::Auto => PressureSolver::Auto,
                    }
                }),
                tolerance: take_or(spans, "solver.tolerance", s.tolerance, sd.tolerance),
                max_iterations: take_or(
                    spans,
                    "solver.max_iterations",
                    s.max_iterations,
                    sd.max_iterations,
                ),
                sor_omega: s.sor_omega.map(|v| take(spans, "solver.sor_omega", v)),
                free_surface: s.free_surface.map_or(sd.free_surface, |v| {
                    match take(spans, "solver.free_surface", v) {
                        RawFreeSurface::CellCentre => FreeSurface::CellCentre,
                        RawFreeSurface::GhostFluid => FreeSurface::GhostFluid,
                    }
                }),
                particles_per_cell: take_or(
                    spans,
                    "solver.particles_per_cell",
                    s.particles_per_cell,
                    sd.particles_per_cell,
                ),
                jitter_surface: take_or(
                    spans,
                    "solver.jitter_surface",
                    s.jitter_surface,
                    sd.jitter_surface,
                ),
                seed: take_or(spans, "solver.seed", s.seed, sd.seed),
                max_particles: s
                    .max_particles
                    .map(|v| take(spans, "solver.max_particles", v)),
            },
            None => sd,
        };

        let fluid = self
            .fluid
            .into_iter()
            .enumerate()
            .map(|(n, f)| {
                let f = take(spans, &format!("fluid[{n}]"), f);
                FluidBox {
                    min: take(spans, &format!("fluid[{n}].min"), f.min),
                    max: take(spans, &format!("fluid[{n}].max"), f.max),
                }
            })
            .collect();
        let (obstacles, problems) = crate::obstacle_file::convert(self.obstacle, spans, base);
        let (emitter, sink) = emitters::convert(self.emitter, self.sink, spans, structural);
        let scene = Scene {
            domain,
            time,
            physics,
            solver,
            fluid,
            obstacles,
            emitter,
            sink,
        };
        (scene, problems)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn errors(text: &str) -> Vec<SceneError> {
        match parse_scene(text, Path::new("t.toml"), None) {
            Err(SceneFileError::Invalid { problems, .. }) => problems,
            other => panic!("expected problems, got {other:?}"),
        }
    }

    const GOOD: &str = "[domain]\nsize = [1.0, 0.5, 0.25]\ncell_size = 0.125\n[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.5, 0.25, 0.25]\n";

    #[test]
    fn minimal_scene_parses_with_defaults() {
        let s = parse_scene(GOOD, Path::new("t.toml"), None).expect("valid");
        assert_eq!(s.cells(), [8, 4, 2]);
        assert_eq!(s.solver, SolverSettings::default());
        assert_eq!(s.time, TimeSettings::default());
        // Issue 18: without a `solver.free_surface` key the surface is the ghost fluid's, the
        // same as the derived `FreeSurface::default()`.
        assert_eq!(s.solver.free_surface, FreeSurface::GhostFluid);
        assert_eq!(FreeSurface::default(), FreeSurface::GhostFluid);
    }

    #[test]
    fn semantic_errors_carry_key_and_line() {
        let text = GOOD.replace("cell_size = 0.125", "cell_size = -0.125");
        let e = errors(&text);
        assert_eq!(e[0].key, "domain.cell_size");
        assert_eq!(e[0].line, Some(3));
    }

    #[test]
    fn unknown_keys_are_named() {
        let text = GOOD.replace("cell_size", "cel_size");
        let e = errors(&text);
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].line, Some(3), "{e:?}");
        assert!(e[0].message.contains("cel_size"), "{e:?}");
    }

    #[test]
    fn wrong_types_name_the_key() {
        let text = format!("{GOOD}[time]\nfps = \"sixty\"\n");
        let e = errors(&text);
        assert_eq!(e[0].key, "time.fps", "{e:?}");
        assert_eq!(e[0].line, Some(8));
    }

    #[test]
    fn missing_fluid_points_at_the_end_of_the_file() {
        let text = GOOD.split("[[fluid]]").next().expect("header").to_owned();
        let e = errors(&text);
        assert_eq!(e[0].key, "fluid");
        assert_eq!(e[0].line, Some(4));
    }

    #[test]
    fn every_pressure_solver_name_parses() {
        for (name, want) in [
            ("jacobi", PressureSolver::Jacobi),
            ("rbgs", PressureSolver::Rbgs),
            ("pcg", PressureSolver::Pcg),
            ("mgpcg", PressureSolver::Mgpcg),
            ("auto", PressureSolver::Auto),
        ] {
            assert_eq!(want.name(), name);
            let text = format!("{GOOD}[solver]\npressure = \"{name}\"\n");
            let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
            assert_eq!(s.solver.pressure, want, "{name}");
        }
        let text = format!("{GOOD}[solver]\npressure = \"multigrid\"\n");
        let e = errors(&text);
        assert_eq!(e[0].key, "solver.pressure", "{e:?}");
    }

    #[test]
    fn jitter_surface_parses_and_a_bad_value_is_located() {
        let s = parse_scene(GOOD, Path::new("t.toml"), None).expect("valid");
        assert!(!s.solver.jitter_surface);
        let text = format!("{GOOD}[solver]\njitter_surface = true\n");
        let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
        assert!(s.solver.jitter_surface);
        let text = format!("{GOOD}[solver]\njitter_surface = \"yes\"\n");
        let e = errors(&text);
        assert_eq!(e[0].key, "solver.jitter_surface", "{e:?}");
        assert_eq!(e[0].line, Some(8), "{e:?}");
    }

    #[test]
    fn free_surface_parses_and_bad_names_are_located() {
        for (name, want) in [
            ("cell_centre", FreeSurface::CellCentre),
            ("ghost_fluid", FreeSurface::GhostFluid),
        ] {
            assert_eq!(want.name(), name);
            let text = format!("{GOOD}[solver]\nfree_surface = \"{name}\"\n");
            let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
            assert_eq!(s.solver.free_surface, want, "{name}");
        }
        let text = format!("{GOOD}[solver]\nfree_surface = \"second_order\"\n");
        let e = errors(&text);
        assert_eq!(e[0].key, "solver.free_surface", "{e:?}");
        assert_eq!(e[0].line, Some(8), "{e:?}");
        let err = parse_scene(&text, Path::new("scene.toml"), None).expect_err("invalid");
        let msg = err.to_string();
        assert!(
            msg.starts_with("scene.toml:8:16: solver.free_surface: "),
            "{msg}"
        );
    }

    #[test]
    fn viscosity_and_wall_slip_parse() {
        let text = format!("{GOOD}[physics]\nviscosity = 0.25\nviscous_walls = \"free_slip\"\n");
        let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
        assert_eq!(s.physics.viscosity, 0.25);
        assert_eq!(s.physics.viscous_walls, WallSlip::FreeSlip);
        let s = parse_scene(GOOD, Path::new("t.toml"), None).expect("valid");
        assert_eq!(s.physics.viscous_walls, WallSlip::NoSlip);
        let text = format!("{GOOD}[physics]\nviscous_walls = \"sticky\"\n");
        let e = errors(&text);
        assert_eq!(e[0].key, "physics.viscous_walls", "{e:?}");
        assert_eq!(e[0].line, Some(8), "{e:?}");
        let text = format!("{GOOD}[physics]\nviscosity = -1.0\n");
        let e = errors(&text);
        assert_eq!(e[0].key, "physics.viscosity", "{e:?}");
        assert_eq!(e[0].line, Some(8), "{e:?}");
    }

    #[test]
    fn volume_correction_parses_and_is_checked() {
        let s = parse_scene(GOOD, Path::new("t.toml"), None).expect("valid");
        assert_eq!(
            s.physics.volume_correction,
            crate::scene::DEFAULT_VOLUME_CORRECTION
        );
        let text = format!("{GOOD}[physics]\nvolume_correction = 0.0\n");
        let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
        assert_eq!(s.physics.volume_correction, 0.0);
        let text = format!("{GOOD}[physics]\nvolume_correction = 0.5\n");
        let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
        assert_eq!(s.physics.volume_correction, 0.5);
        for bad in ["1.5", "-0.1", "nan"] {
            let text = format!("{GOOD}[physics]\nvolume_correction = {bad}\n");
            let e = errors(&text);
            assert_eq!(e[0].key, "physics.volume_correction", "{bad}: {e:?}");
            assert_eq!(e[0].line, Some(8), "{bad}: {e:?}");
        }
        let text = format!("{GOOD}[physics]\nvolume_correction = true\n");
        let e = errors(&text);
        assert_eq!(e[0].key, "physics.volume_correction", "{e:?}");
    }

    #[test]
    fn surface_tension_parses_and_needs_the_ghost_fluid_surface() {
        let s = parse_scene(GOOD, Path::new("t.toml"), None).expect("valid");
        assert_eq!(s.physics.surface_tension, 0.0);
        let text = format!(
            "{GOOD}[physics]\nsurface_tension = 0.072\n[solver]\nfree_surface = \"ghost_fluid\"\n"
        );
        let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
        assert_eq!(s.physics.surface_tension, 0.072);
        for bad in ["-0.1", "nan", "inf"] {
            let text = format!(
                "{GOOD}[physics]\nsurface_tension = {bad}\n[solver]\nfree_surface = \"ghost_fluid\"\n"
            );
            let e = errors(&text);
            assert_eq!(e[0].key, "physics.surface_tension", "{bad}: {e:?}");
            assert_eq!(e[0].line, Some(8), "{bad}: {e:?}");
        }
        // Without a `solver.free_surface` key the surface is the default ghost fluid's, which
        // carries the tension.
        let text = format!("{GOOD}[physics]\nsurface_tension = 0.072\n");
        let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
        assert_eq!(s.physics.surface_tension, 0.072);
        assert_eq!(s.solver.free_surface, FreeSurface::GhostFluid);
        // With the cell-centre surface asked for explicitly the error names the key, the value
        // and the one to set.
        let text = format!(
            "{GOOD}[physics]\nsurface_tension = 0.072\n[solver]\nfree_surface = \"cell_centre\"\n"
        );
        let e = errors(&text);
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!(e[0].key, "physics.surface_tension", "{e:?}");
        assert_eq!(e[0].line, Some(8), "{e:?}");
        assert!(
            e[0].message
                .contains("solver.free_surface = \"cell_centre\"")
                && e[0]
                    .message
                    .contains("set solver.free_surface = \"ghost_fluid\""),
            "{e:?}"
        );
    }

    #[test]
    fn display_names_file_line_and_key() {
        let text = format!("{GOOD}[solver]\nflip_ratio = 2.0\n");
        let err = parse_scene(&text, Path::new("scene.toml"), None).expect_err("invalid");
        assert_eq!(
            err.to_string(),
            "scene.toml:8:14: solver.flip_ratio: must lie in [0, 1], got 2"
        );
    }
}
