//! `surge export DIR --usd FILE.usda`: one USD stage of a whole bake, for Blender, Houdini and
//! usdview. The stage itself is written by [`surge_io::usd`] (streaming, one frame in memory);
//! this command finds the frames and meshes of the output directory, the frame rate, the particle
//! width and, with `--scene`, the obstacles, and feeds the frames to it in order.

use std::io::BufRead as _;
use std::path::{Path, PathBuf};

use clap::Args;
use surge_core::Scene;
use surge_io::usd::{StageSettings, USDA_EXTENSION, UsdWriter};
use surge_io::{MeshFormat, STATS_FILE, mesh_name, read_mesh, read_ply};

use crate::mesh::{Domain, frames_in};
use crate::{Failure, load};

/// The particle width when neither `--width`, `--scene` nor the frames' header comments give the
/// particle spacing: 1 cm.
const DEFAULT_WIDTH: f32 = 0.01;

/// `surge export DIR`.
#[derive(Args)]
pub(crate) struct ExportArgs {
    /// An output directory of `surge run` (its frame_*.ply files, and mesh_*.obj/.ply where
    /// present).
    dir: PathBuf,
    /// The USD stage to write: USDA text, the name must end in .usda (.usdc is not written).
    #[arg(long, value_name = "FILE.usda")]
    usd: PathBuf,
    /// The scene the bake was made from: its obstacles are exported with their keyframed motion,
    /// and its fps and particle spacing are used.
    #[arg(long, value_name = "FILE")]
    scene: Option<PathBuf>,
    /// Frames per second, without --scene (default: from the frame times in stats.jsonl).
    #[arg(long, conflicts_with = "scene", value_parser = positive_f64)]
    fps: Option<f64>,
    /// Particle width (diameter), metres (default: the particle spacing,
    /// cell_size / particles_per_cell^(1/3), from --scene or else the frames' header comments;
    /// 0.01 when neither has it).
    #[arg(long, value_name = "METRES", value_parser = positive_f32)]
    width: Option<f32>,
}

fn positive_f64(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err("expected a positive number".into()),
    }
}

fn positive_f32(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err("expected a positive number".into()),
    }
}

/// The distance between neighbouring seeded particles: `cell_size / particles_per_cell^(1/3)`
/// (the seeding's sub-cell edge, see surge_core::seed).
fn spacing(cell_size: f64, particles_per_cell: u32) -> f32 {
    (cell_size / f64::from(particles_per_cell).cbrt()) as f32
}

pub(crate) fn export(args: ExportArgs) -> Result<(), Failure> {
    let is_usda = args
        .usd
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case(USDA_EXTENSION));
    if !is_usda {
        return Err(Failure::Usage(format!(
            "{}: only USDA text stages are written: name the file FILE.usda (.usdc, .usdz and \
             .usd are not supported; `usdcat FILE.usda -o FILE.usdc` converts)",
            args.usd.display()
        )));
    }
    let scene: Option<Scene> = match &args.scene {
        Some(p) => Some(load(Some(p), None)?),
        None => None,
    };
    let frames = frames_in(&args.dir)?;
    for pair in frames.windows(2) {
        let (a, b) = (pair[0].0, pair[1].0);
        if b != a + 1 {
            return Err(Failure::Usage(format!(
                "{}: {} is missing (frames {a} and {b} are there): the frames of a bake must be \
                 numbered without gaps",
                args.dir.display(),
                surge_io::OutputDir::frame_name(a + 1)
            )));
        }
    }
    let fps = match (&scene, args.fps) {
        (Some(s), _) => s.time.fps,
        (None, Some(fps)) => fps,
        (None, None) => fps_from_stats(&args.dir)?,
    };
    let meshes: Vec<Option<PathBuf>> = frames
        .iter()
        .map(|(frame, _)| {
            [MeshFormat::Obj, MeshFormat::Ply]
                .map(|f| args.dir.join(mesh_name(*frame, f)))
                .into_iter()
                .find(|p| p.is_file())
        })
        .collect();
    let surface = meshes.iter().any(Option::is_some);

    let mut writer: Option<UsdWriter> = None;
    let mut particles = 0;
    for ((frame, path), mesh_path) in frames.iter().zip(&meshes) {
        let ply = read_ply(path).map_err(|e| Failure::Usage(e.to_string()))?;
        let mesh = match mesh_path {
            Some(p) => Some(read_mesh(p).map_err(|e| Failure::Usage(e.to_string()))?),
            None => None,
        };
        let w = match &mut writer {
            Some(w) => w,
            None => {
                let settings = settings(&args, scene.as_ref(), &ply.comments, path, fps, surface);
                writer.insert(UsdWriter::create(&args.usd, settings)?)
            }
        };
        w.frame(
            *frame,
            &ply.positions,
            ply.velocities.as_deref(),
            mesh.as_ref(),
        )?;
        particles = ply.positions.len();
    }
    let Some(writer) = writer else {
        // frames_in never returns an empty list.
        return Err(Failure::Usage(format!(
            "{}: no frames to export",
            args.dir.display()
        )));
    };
    let summary = writer.finish()?;
    let mut parts = format!("particles ({particles} in the last frame)");
    if surface {
        let n = meshes.iter().filter(|m| m.is_some()).count();
        parts.push_str(&format!(", surface ({n} meshes)"));
    }
    if let Some(s) = &scene {
        parts.push_str(&format!(", {} obstacles", s.obstacles.len()));
    }
    say!(
        "exported frames {} to {} at {fps} fps: {parts}, to {} ({:.1} MiB)",
        summary.first_frame,
        summary.last_frame,
        args.usd.display(),
        summary.bytes as f64 / (1024.0 * 1024.0)
    );
    Ok(())
}

/// What the stage holds besides the frames; `comments` and `path` are the first frame's, whose
/// header gives the particle spacing of a bake exported without `--scene` or `--width`.
fn settings(
    args: &ExportArgs,
    scene: Option<&Scene>,
    comments: &[String],
    path: &Path,
    fps: f64,
    surface: bool,
) -> StageSettings {
    let width = args.width.unwrap_or_else(|| match scene {
        Some(s) => spacing(s.domain.cell_size, s.solver.particles_per_cell),
        None => match Domain::from_comments(comments) {
            Some(d) => spacing(f64::from(d.cell_size), d.particles_per_cell),
            None => {
                eprintln!(
                    "export: {}: no domain comment in the header, so the particle width is \
                     {DEFAULT_WIDTH} m (pass --width or --scene)",
                    path.display()
                );
                DEFAULT_WIDTH
            }
        },
    });
    StageSettings {
        fps,
        width,
        surface,
        obstacles: scene.map_or_else(Vec::new, |s| s.obstacles.clone()),
        doc: format!(
            "surge {} export of {}",
            env!("CARGO_PKG_VERSION"),
            args.dir.display()
        ),
    }
}

/// The frame rate of a bake from its `stats.jsonl`: `frame / time` of the last row with a
/// positive time (each row's `time` is `frame / fps`), rounded to 6 decimals to undo the rounding
/// of the division.
pub(crate) fn fps_from_stats(dir: &Path) -> Result<f64, Failure> {
    let path = dir.join(STATS_FILE);
    let file = std::fs::File::open(&path).map_err(|e| {
        Failure::Usage(format!(
            "{}: cannot read it for the frame rate ({e}): pass --fps or --scene",
            path.display()
        ))
    })?;
    let mut fps = None;
    for (n, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line =
            line.map_err(|e| Failure::Usage(format!("{}: cannot read it: {e}", path.display())))?;
        if line.trim().is_empty() {
            continue;
        }
        let row: serde_json::Value = serde_json::from_str(&line).map_err(|e| {
            Failure::Usage(format!(
                "{}:{}: not a statistics row: {e}",
                path.display(),
                n + 1
            ))
        })?;
        if let (Some(frame), Some(time)) = (row["frame"].as_f64(), row["time"].as_f64())
            && frame > 0.0
            && time > 0.0
        {
            fps = Some(((frame / time) * 1e6).round() / 1e6);
        }
    }
    fps.filter(|f: &f64| f.is_finite() && *f > 0.0)
        .ok_or_else(|| {
            Failure::Usage(format!(
                "{}: no row after frame 0 gives the frame rate: pass --fps or --scene",
                path.display()
            ))
        })
}
