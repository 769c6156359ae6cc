//! Emitters and sinks are CPU-only so far: the GPU backend refuses such scenes up front with a
//! typed error naming the feature, before it allocates anything, and runs the same scene without
//! them.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_emitters`.

use surge_core::emitter::{Emitter, Region, Sink};
use surge_core::{FluidBox, Scene};
use surge_gpu::testing::test_context;
use surge_gpu::{GpuError, GpuSimulation};

fn tiny() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.08, 0.08, 0.04];
    s.domain.cell_size = 0.01;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.04, 0.04, 0.04],
    }];
    s
}

#[test]
fn gpu_refuses_emitters_and_sinks_up_front() {
    let Some(ctx) = test_context() else { return };
    let region = Region::Box {
        min: [0.05, 0.05, 0.01],
        max: [0.07, 0.07, 0.03],
    };
    let mut with_emitter = tiny();
    with_emitter.emitter.push(Emitter {
        region: region.clone(),
        velocity: [0.0, -1.0, 0.0],
        start: 0.0,
        stop: None,
    });
    let mut with_sink = tiny();
    with_sink.sink.push(Sink {
        region,
        start: 0.0,
        stop: None,
    });
    for (scene, feature) in [
        (&with_emitter, "emission ([[emitter]])"),
        (&with_sink, "particle removal ([[sink]])"),
    ] {
        match GpuSimulation::new(&ctx.device, &ctx.queue, scene) {
            Err(e @ GpuError::Unsupported(f)) => {
                assert_eq!(f, feature);
                assert_eq!(
                    e.to_string(),
                    format!(
                        "{feature} is not supported by the GPU backend yet; run with --backend cpu"
                    )
                );
            }
            Err(e) => panic!("expected Unsupported, got {e}"),
            Ok(_) => panic!("the GPU accepted a scene with {feature}"),
        }
    }
    assert!(GpuSimulation::new(&ctx.device, &ctx.queue, &tiny()).is_ok());
}
