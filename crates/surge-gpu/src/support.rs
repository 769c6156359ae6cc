//! Scene features the GPU backend cannot run yet: it refuses them up front rather than ignore them.
//! Emitters and sinks run on the GPU (`passes::emit`); what remains refused is named here.

use surge_core::{FreeSurface, Scene};

use crate::GpuError;

/// The first feature of `scene` the GPU backend lacks, named as in [`GpuError::Unsupported`], or
/// `None` when it can run the scene: more than `passes::emit::MAX_REGIONS` (32) emitters or
/// sinks are refused (obstacles of every shape run with every solver), and so is the ghost-fluid
/// free surface (`solver.free_surface = "ghost_fluid"`, `passes::ghost`) in a scene with
/// obstacles: the obstacles' projection (`solid_grid.wgsl`) has no θ yet, and running the surface
/// first order there would silently change the physics (surface tension, which needs the
/// ghost-fluid surface, is refused with it).
pub fn unsupported_feature(scene: &Scene) -> Option<&'static str> {
    let most = crate::passes::emit::MAX_REGIONS;
    if scene.emitter.len() > most || scene.sink.len() > most {
        return Some("more than 32 emitters or 32 sinks");
    }
    if scene.solver.free_surface == FreeSurface::GhostFluid && !scene.obstacles.is_empty() {
        return Some("solver.free_surface = \"ghost_fluid\" with obstacles");
    }
    None
}

/// `Err(GpuError::Unsupported)` when the GPU backend cannot run `scene` ([`unsupported_feature`]).
pub fn check_supported(scene: &Scene) -> Result<(), GpuError> {
    match unsupported_feature(scene) {
        Some(feature) => Err(GpuError::Unsupported(feature)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ghost_fluid_with_obstacles_is_refused_and_named() {
        let mut scene = Scene::dam_break();
        scene.solver.free_surface = FreeSurface::GhostFluid;
        assert_eq!(unsupported_feature(&scene), None);
        let text = "[domain]\nsize = [0.4, 0.2, 0.1]\ncell_size = 0.05\n[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.1, 0.1, 0.1]\n[[obstacle]]\nshape = \"box\"\ncenter = [0.25, 0.05, 0.05]\nsize = [0.1, 0.1, 0.1]\n[solver]\nfree_surface = \"ghost_fluid\"\n";
        let scene = surge_core::parse_scene(text, std::path::Path::new("t.toml"), None)
            .expect("valid scene");
        let err = check_supported(&scene).expect_err("refused");
        assert!(err.to_string().contains("ghost_fluid"), "{err}");
    }
}
