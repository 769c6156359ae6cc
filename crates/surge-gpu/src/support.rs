//! Scene features the GPU backend cannot run yet: it refuses them up front rather than ignore them.
//! Emitters and sinks run on the GPU (`passes::emit`); what remains refused is named here.

use surge_core::Scene;

use crate::GpuError;

/// The first feature of `scene` the GPU backend lacks, named as in [`GpuError::Unsupported`], or
/// `None` when it can run the scene: obstacles (CPU backend only so far), and more than
/// [`crate::passes::emit::MAX_REGIONS`] emitters or sinks, are refused.
pub fn unsupported_feature(scene: &Scene) -> Option<&'static str> {
    if !scene.obstacles.is_empty() {
        if scene
            .obstacles
            .iter()
            .any(|o| matches!(o.shape, surge_core::ObstacleShape::Mesh(_)))
        {
            return Some("mesh obstacles ([[obstacle]] shape = \"mesh\")");
        }
        // The Jacobi and RBGS sweeps apply the unweighted matrix; the CG solvers the weighted one.
        if matches!(
            scene.solver.pressure.on_gpu(),
            surge_core::PressureSolver::Jacobi | surge_core::PressureSolver::Rbgs
        ) {
            return Some("obstacles with the jacobi or rbgs pressure solver (use pcg or mgpcg)");
        }
    }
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
