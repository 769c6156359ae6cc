//! Scene features the GPU backend cannot run yet: it refuses them up front rather than ignore them.
//! Emitters and sinks run on the GPU (`passes::emit`); what remains refused is named here.

use surge_core::Scene;

use crate::GpuError;

/// The first feature of `scene` the GPU backend lacks, named as in [`GpuError::Unsupported`], or
/// `None` when it can run the scene: more than `passes::emit::MAX_REGIONS` (32) emitters or
/// sinks are refused (obstacles of every shape run with every solver).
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
