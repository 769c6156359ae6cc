//! `surge render DIR`: a PNG preview of every frame of an output directory,
//! `render_NNNNNN.png`, drawn headless by [`surge_gpu::render`]: the surface mesh
//! (`mesh_NNNNNN.obj`/`.ply`) where one exists, else the particles as spheres coloured by speed.

use std::io::Cursor;
use std::path::PathBuf;

use clap::Args;
use surge_gpu::GpuContext;
use surge_gpu::render::{Camera, RenderScene, render};
use surge_io::{MeshFormat, mesh_name, read_mesh, read_ply, write_atomic};

use crate::Failure;
use crate::mesh::{Domain, frames_in};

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

pub(crate) fn render_dir(args: RenderArgs) -> Result<(), Failure> {
    let frames = frames_in(&args.dir)?;
    let ctx = GpuContext::headless().map_err(|e| Failure::Run(e.into()))?;
    let (width, height) = args.size;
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
        let mesh_path = [MeshFormat::Obj, MeshFormat::Ply]
            .map(|f| args.dir.join(mesh_name(*frame, f)))
            .into_iter()
            .find(|p| p.is_file());
        let pixels = if let Some(mp) = mesh_path {
            let m = read_mesh(&mp).map_err(|e| Failure::Usage(e.to_string()))?;
            let scene = RenderScene::Mesh {
                positions: &m.positions,
                normals: &m.normals,
                triangles: &m.triangles,
            };
            render(&ctx.device, &ctx.queue, &scene, &camera, width, height)
        } else {
            let speeds: Vec<f32> = match &ply.velocities {
                Some(v) => v.iter().map(|v| v.length()).collect(),
                None => vec![0.0; ply.positions.len()],
            };
            let spacing = domain.cell_size / (domain.particles_per_cell as f32).cbrt();
            // Speed at the top of the ramp: free fall over the domain height, √(2 g H).
            let max_speed = (2.0 * 9.81 * domain.size.y).sqrt();
            let scene = RenderScene::Particles {
                positions: &ply.positions,
                speeds: &speeds,
                radius: 0.5 * spacing,
                max_speed,
            };
            render(&ctx.device, &ctx.queue, &scene, &camera, width, height)
        }
        .map_err(|e| Failure::Run(e.into()))?;
        let image = image::RgbaImage::from_raw(width, height, pixels).ok_or_else(|| {
            Failure::Run(anyhow::anyhow!("the rendered image has the wrong size"))
        })?;
        let mut png = Vec::new();
        image
            .write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| Failure::Run(anyhow::anyhow!("cannot encode PNG: {e}")))?;
        write_atomic(&args.dir.join(format!("render_{frame:06}.png")), &png)?;
    }
    say!(
        "rendered {} frames into {}",
        frames.len(),
        args.dir.display()
    );
    Ok(())
}
