//! `examples/ash_embed.rs` runs as a test: Surge on a Vulkan instance and device an ash app
//! created, the app's own `vkCmdCopyBuffer` out of Surge's position buffer equal, byte for byte,
//! to `read_particles`; and a device short of what Surge needs refused with the typed error
//! naming what is missing.

#[allow(dead_code, reason = "the example's `main` is not called here")]
#[path = "../examples/ash_embed.rs"]
mod ash_embed;

mod common;
use common::gpu_skipped;

use surge::gpu::vulkan::{self, VulkanError};

#[test]
fn the_apps_copy_of_surges_buffers_equals_read_particles() {
    if gpu_skipped() {
        return;
    }
    // Three frames, not the example's 20: a device wrapped from raw handles keeps wgpu's
    // validation dispatch before every indirect dispatch (`surge_gpu::vulkan`, "Speed"), which
    // makes each frame about 20 times slower on lavapipe.
    let scene = ash_embed::small_scene();
    let out = ash_embed::run(&scene, 3).expect("the example runs");
    assert_eq!(out.particles, 6 * 6 * 4 * 8);
    assert_eq!(out.chunks, 1);
    assert_eq!(out.last.frame, 3);
    assert!(out.last.substeps > 0, "{:?}", out.last);
}

/// A device created without `robustBufferAccess` (which wgpu's shaders rely on instead of bounds
/// checks of their own where the device has it) is refused with `MissingFeature`, before wgpu
/// wraps it.
#[test]
fn a_device_without_a_required_feature_is_refused() {
    if gpu_skipped() {
        return;
    }
    let app = ash_embed::App::new(|r| {
        assert_eq!(
            r.features.core.robust_buffer_access,
            ash::vk::TRUE,
            "lavapipe has robustBufferAccess, and wgpu asks for it"
        );
        r.features.core.robust_buffer_access = ash::vk::FALSE;
    })
    .expect("the app's device");
    let e = app.surge_context(0).err().expect("refused");
    assert!(
        matches!(e, VulkanError::MissingFeature("robustBufferAccess")),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "the device was created without the Vulkan feature robustBufferAccess, which Surge needs"
    );
}

/// The check itself: a device without a required extension, a limit lowered below Surge's need,
/// and a queue that does not exist are each named.
#[test]
fn the_device_check_names_what_is_missing() {
    if gpu_skipped() {
        return;
    }
    let app = ash_embed::App::new(|_| {}).expect("the app's device");
    let requirements = vulkan::device_requirements(&app.raw()).expect("requirements");
    let context = app.surge_context(0).expect("a context");
    let (limits, features) = (context.adapter.limits(), context.adapter.features());
    let enabled = app.features;
    vulkan::check_device(&requirements, &app.extensions, &enabled, &limits, features)
        .expect("the app's own device passes");
    let first = requirements
        .extensions
        .first()
        .expect("wgpu asks for an extension");
    let without: Vec<_> = app
        .extensions
        .iter()
        .copied()
        .filter(|e| e != first)
        .collect();
    let e = vulkan::check_device(&requirements, &without, &enabled, &limits, features)
        .expect_err("an extension left out");
    assert!(
        matches!(&e, VulkanError::MissingExtension(name) if name == first.to_str().expect("ASCII")),
        "{e:?}"
    );
    // A feature of the pNext chain that wgpu's shaders rely on (lavapipe has VK_EXT_robustness2).
    assert!(
        requirements.features.robust_buffer_access2,
        "{requirements:?}"
    );
    let without = vulkan::EnabledFeatures {
        robust_buffer_access2: false,
        ..enabled
    };
    let e = vulkan::check_device(&requirements, &app.extensions, &without, &limits, features)
        .expect_err("robustBufferAccess2 left out");
    assert!(
        matches!(e, VulkanError::MissingFeature("robustBufferAccess2")),
        "{e:?}"
    );
    let lowered = wgpu::Limits {
        max_storage_buffers_per_shader_stage: 4,
        ..limits
    };
    let e = vulkan::check_device(&requirements, &app.extensions, &enabled, &lowered, features)
        .expect_err("a lowered limit");
    match &e {
        VulkanError::Limit { what, limit, .. } => {
            assert_eq!(*what, "max_storage_buffers_per_shader_stage");
            assert_eq!(limit, "4");
        }
        other => panic!("{other:?}"),
    }
    drop(context);
    let e = app.surge_context(99).err().expect("no such queue");
    assert!(
        matches!(
            e,
            VulkanError::NoQueue {
                queue_index: 99,
                ..
            }
        ),
        "{e:?}"
    );
}
