//! Scene features the GPU backend cannot run yet: it refuses them up front rather than ignore them.
//! Emitters and sinks run on the GPU (`passes::emit`); what remains refused is named here.

use surge_core::Scene;

use crate::GpuError;

/// The first feature of `scene` the GPU backend lacks, named as in [`GpuError::Unsupported`], or
/// `None` when it can run the scene: more than `passes::emit::MAX_REGIONS` (32) emitters or
/// sinks are refused. Obstacles of every shape run with every solver and with either free surface
/// (the ghost-fluid one and surface tension included: the obstacles' projection divides by θ and
/// adds the jump as the plain projection does).
pub fn unsupported_feature(scene: &Scene) -> Option<&'static str> {
    let most = crate::passes::emit::MAX_REGIONS;
    if scene.emitter.len() > most || scene.sink.len() > most {
        return Some("more than 32 emitters or 32 sinks");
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
    use surge_core::FreeSurface;

    #[test]
    fn ghost_fluid_and_surface_tension_with_obstacles_run() {
        let mut scene = Scene::dam_break();
        scene.solver.free_surface = FreeSurface::GhostFluid;
        assert_eq!(unsupported_feature(&scene), None);
        let text = "[domain]\nsize = [0.4, 0.2, 0.1]\ncell_size = 0.05\n[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.1, 0.1, 0.1]\n[[obstacle]]\nshape = \"box\"\ncenter = [0.25, 0.05, 0.05]\nsize = [0.1, 0.1, 0.1]\n[solver]\nfree_surface = \"ghost_fluid\"\n[physics]\nsurface_tension = 0.07\n";
        let scene = surge_core::parse_scene(text, std::path::Path::new("t.toml"), None)
            .expect("valid scene");
        assert!(!scene.obstacles.is_empty());
        assert!(scene.physics.surface_tension > 0.0);
        assert!(check_supported(&scene).is_ok());
    }
}
