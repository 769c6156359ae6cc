//! Scene features the GPU backend cannot run yet: it refuses them up front rather than ignore them.

use surge_core::Scene;

use crate::GpuError;

/// The first feature of `scene` the GPU backend lacks, named as in
/// [`GpuError::Unsupported`] (`"emission ([[emitter]])"`), or `None` when it can run the scene.
pub fn unsupported_feature(scene: &Scene) -> Option<&'static str> {
    if !scene.emitter.is_empty() {
        return Some("emission ([[emitter]])");
    }
    if !scene.sink.is_empty() {
        return Some("particle removal ([[sink]])");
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
