//! `surge render DIR`: a PNG preview of every frame of an output directory,
//! `render_NNNNNN.png`, and with `--gif FILE` an animated GIF of the bake, drawn headless by
//! [`surge_gpu::render`]: the surface mesh (`mesh_NNNNNN.obj`/`.ply`) in a water material where
//! one exists, else the particles as spheres coloured by speed, on the tank's checkered floor
//! inside its edges, and with `--scene` the scene's obstacles at their pose at each frame's time
//! (triangulated once, [`Solid::obstacle`], and placed each frame, [`Solid::placed`]).

use std::io::Cursor;
use std::path::{Path, PathBuf};

use clap::Args;
use surge_core::Scene;
use surge_gpu::GpuContext;
use surge_gpu::render::{Camera, RenderScene, Solid, Surroundings, render};
use surge_io::{MeshFormat, mesh_name, read_mesh, read_ply, write_atomic};

use crate::mesh::{Domain, frames_in};
use crate::{Failure, load};

/// The GIF's frame rate without `--scene` when stats.jsonl gives none.
const DEFAULT_FPS: f64 = 30.0;

/// `surge render DIR`.
#[derive(Args)]
pub(crate) struct RenderArgs {
    /// An output directory of `surge run`.
    dir: PathBuf,
    /// Image size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x360", value_parser = parse_size)]
    size: (u32, u32),
    /// Camera: `AZIMUTH,ELEVATION[,DISTANCE]` in degrees (azimuth about +y from +z) and metres
    /// around the domain's centre (default 30,25 at a distance that frames the domain). Negative
    /// angles may follow the option directly: `--camera -60,-10`.
    #[arg(long, value_parser = parse_camera, allow_hyphen_values = true)]
    camera: Option<(f32, f32, Option<f32>)>,
    /// The scene the bake was made from: its obstacles are drawn at their pose at each frame's
    /// time (frame k at k / fps), and its fps sets the GIF's frame delay.
    #[arg(long, value_name = "FILE")]
    scene: Option<PathBuf>,
    /// Also write an animated GIF of the bake to FILE (written atomically), one frame every
    /// --gif-step frames, each shown for 1/fps s (fps from --scene, else from stats.jsonl's frame
    /// times, else 30).
    #[arg(long, value_name = "FILE")]
    gif: Option<PathBuf>,
    /// With --gif: put every N-th frame into the GIF (frames 0, N, 2N, ...).
    #[arg(long, value_name = "N", default_value_t = 1, requires = "gif",
          value_parser = clap::value_parser!(u32).range(1..))]
    gif_step: u32,
    /// With --gif: write the GIF only, no render_NNNNNN.png.
    #[arg(long, requires = "gif")]
    no_png: bool,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or("expected WIDTHxHEIGHT, e.g. 640x360")?;
    let n = |v: &str| v.parse::<u32>().ok().filter(|&v| (1..=8192).contains(&v));
    match (n(w), n(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err("width and height must be whole numbers from 1 to 8192".into()),
    }
}

fn parse_camera(s: &str) -> Result<(f32, f32, Option<f32>), String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|p| p.trim().parse::<f32>().ok().filter(|v| v.is_finite()))
        .collect::<Option<_>>()
        .ok_or("expected AZIMUTH,ELEVATION[,DISTANCE] (numbers)")?;
    match v[..] {
        [a, e] => Ok((a, e, None)),
        [a, e, d] if d > 0.0 => Ok((a, e, Some(d))),
        _ => Err("expected AZIMUTH,ELEVATION[,DISTANCE] with a positive distance".into()),
    }
}

/// A `--gif` path a file can be written to: a name ending in .gif in an existing directory.
fn check_gif_path(path: &Path) -> Result<(), Failure> {
    let is_gif = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gif"));
    if !is_gif {
        return Err(Failure::Usage(format!(
            "--gif {}: the name must end in .gif",
            path.display()
        )));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(Failure::Usage(format!(
            "--gif {}: the directory {} does not exist",
            path.display(),
            parent.display()
        )));
    }
    if path.is_dir() {
        return Err(Failure::Usage(format!(
            "--gif {}: is a directory",
            path.display()
        )));
    }
    Ok(())
}

pub(crate) fn render_dir(args: RenderArgs) -> Result<(), Failure> {
    if let Some(gif) = &args.gif {
        check_gif_path(gif)?;
    }
    let scene: Option<Scene> = match &args.scene {
        Some(p) => Some(load(Some(p), None)?),
        None => None,
    };
    let frames = frames_in(&args.dir)?;
    let fps = match &scene {
        Some(s) => s.time.fps,
        None => crate::export::fps_from_stats(&args.dir).unwrap_or(DEFAULT_FPS),
    };
    let ctx = GpuContext::headless().map_err(|e| Failure::Run(e.into()))?;
    let (width, height) = args.size;
    let mut gif_bytes = Vec::new();
    let mut gif = args.gif.as_ref().map(|_| {
        let mut e = image::codecs::gif::GifEncoder::new(&mut gif_bytes);
        // Loops forever; an error here leaves the default (play once).
        let _ = e.set_repeat(image::codecs::gif::Repeat::Infinite);
        e
    });
    let delay =
        image::Delay::from_saturating_duration(std::time::Duration::from_secs_f64(1.0 / fps));
    let mut gif_frames = 0;
    // The obstacles' shapes, triangulated once; each frame only places them.
    let local: Vec<Solid> = scene.as_ref().map_or_else(Vec::new, |s| {
        s.obstacles.iter().map(Solid::obstacle).collect()
    });
    for (frame, path) in &frames {
        let ply = read_ply(path).map_err(|e| Failure::Usage(e.to_string()))?;
        let domain = Domain::from_comments(&ply.comments).ok_or_else(|| {
            Failure::Usage(format!(
                "{}: no `comment domain … cell_size … particles_per_cell …` line in the header",
                path.display()
            ))
        })?;
        let camera = match args.camera {
            Some((az, el, d)) => Camera::orbit(domain.size, az, el, d),
            None => Camera::framing(domain.size),
        };
        let time = f64::from(*frame) / fps;
        let solids: Vec<Solid> = scene.as_ref().map_or_else(Vec::new, |s| {
            s.obstacles
                .iter()
                .zip(&local)
                .map(|(o, l)| l.placed(o, time))
                .collect()
        });
        let surroundings = Surroundings {
            domain: Some(domain.size),
            solids: &solids,
        };
        let mesh_path = [MeshFormat::Obj, MeshFormat::Ply]
            .map(|f| args.dir.join(mesh_name(*frame, f)))
            .into_iter()
            .find(|p| p.is_file());
        let mesh = mesh_path
            .map(|mp| read_mesh(&mp))
            .transpose()
            .map_err(|e| Failure::Usage(e.to_string()))?;
        let speeds: Vec<f32>;
        let liquid = if let Some(m) = &mesh {
            RenderScene::Mesh {
                positions: &m.positions,
                normals: &m.normals,
                triangles: &m.triangles,
            }
        } else {
            speeds = match &ply.velocities {
                Some(v) => v.iter().map(|v| v.length()).collect(),
                None => vec![0.0; ply.positions.len()],
            };
            let spacing = domain.cell_size / (domain.particles_per_cell as f32).cbrt();
            // Speed at the top of the ramp: free fall over the domain height, √(2 g H).
            let max_speed = (2.0 * 9.81 * domain.size.y).sqrt();
            RenderScene::Particles {
                positions: &ply.positions,
                speeds: &speeds,
                radius: 0.5 * spacing,
                max_speed,
            }
        };
        let pixels = render(
            &ctx.device,
            &ctx.queue,
            &liquid,
            &surroundings,
            &camera,
            width,
            height,
        )
        .map_err(|e| Failure::Run(e.into()))?;
        let image = image::RgbaImage::from_raw(width, height, pixels).ok_or_else(|| {
            Failure::Run(anyhow::anyhow!("the rendered image has the wrong size"))
        })?;
        if !args.no_png {
            let mut png = Vec::new();
            image
                .write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png)
                .map_err(|e| Failure::Run(anyhow::anyhow!("cannot encode PNG: {e}")))?;
            write_atomic(&args.dir.join(format!("render_{frame:06}.png")), &png)?;
        }
        if let Some(encoder) = &mut gif
            && frame % args.gif_step == 0
        {
            encoder
                .encode_frame(image::Frame::from_parts(image, 0, 0, delay))
                .map_err(|e| Failure::Run(anyhow::anyhow!("cannot encode the GIF: {e}")))?;
            gif_frames += 1;
        }
    }
    let mut wrote = Vec::new();
    if !args.no_png {
        wrote.push(format!(
            "{} frames into {}",
            frames.len(),
            args.dir.display()
        ));
    }
    // Dropping the encoder writes the GIF's trailer (there is one exactly when --gif is given).
    drop(gif);
    if let Some(path) = &args.gif {
        write_atomic(path, &gif_bytes)?;
        wrote.push(format!(
            "a GIF of {gif_frames} frames at {fps} fps to {}",
            path.display()
        ));
    }
    say!("rendered {}", wrote.join(" and "));
    Ok(())
}
