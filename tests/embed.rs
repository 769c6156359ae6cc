//! `examples/embed.rs` runs as a test: the app's own device, Surge's frames driven without
//! blocking, particles drawn from Surge's buffers into a PNG that is not blank.

#[allow(dead_code, reason = "the example's `main` is not called here")]
#[path = "../examples/embed.rs"]
mod embed;

mod common;
use common::{TestDir, gpu_skipped};

#[test]
fn embedding_example_draws_the_particles() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("embed", "one");
    let png = dir.path().join("embed.png");
    let particles = embed::run(&png, 3).expect("the example runs");
    assert_eq!(particles, 10 * 12 * 4 * 8);
    let image = image::open(&png).expect("a PNG").to_rgba8();
    assert_eq!(image.dimensions(), (embed::WIDTH, embed::HEIGHT));
    let liquid = image.pixels().filter(|p| p.0 != embed::BACKGROUND).count();
    let total = (embed::WIDTH * embed::HEIGHT) as usize;
    // The water column covers about 0.2 × 0.24 of the 0.64 × 0.32 domain face: ~15 % of the picture.
    assert!(
        liquid > total / 20,
        "only {liquid} of {total} pixels show liquid"
    );
    assert!(
        liquid < total / 2,
        "{liquid} of {total} pixels differ from the background"
    );
}

/// The same run on a device whose storage bindings are limited to 32 KiB: the particles come in two
/// chunks and every chunk is drawn, so the picture matches the one-chunk picture (the particles
/// differ by ~1e-7 m, P2G's sums running chunk by chunk; allow 0.5 % of the pixels to differ).
#[test]
fn embedding_example_draws_every_chunk() {
    if gpu_skipped() {
        return;
    }
    let dir = TestDir::new("embed", "chunks");
    let (one_png, split_png) = (dir.path().join("one.png"), dir.path().join("split.png"));
    let (n, chunks) = embed::run_with_limits(&one_png, 3, |l| l).expect("one chunk");
    assert_eq!(chunks, 1);
    // 32 KiB: 2048 particles a chunk; max_buffer_size must still hold the 313 KiB frame block.
    let lowered = |l: wgpu::Limits| wgpu::Limits {
        max_storage_buffer_binding_size: 32 << 10,
        max_buffer_size: 384 << 10,
        ..l
    };
    let (n_split, chunks) = embed::run_with_limits(&split_png, 3, lowered).expect("in chunks");
    assert_eq!(n_split, n);
    assert_eq!(chunks, 2, "3840 particles in chunks of 2048");
    let one = image::open(&one_png).expect("a PNG").to_rgba8();
    let split = image::open(&split_png).expect("a PNG").to_rgba8();
    let liquid = |img: &image::RgbaImage| img.pixels().filter(|p| p.0 != embed::BACKGROUND).count();
    let differ = one
        .pixels()
        .zip(split.pixels())
        .filter(|(a, b)| a != b)
        .count();
    let total = (embed::WIDTH * embed::HEIGHT) as usize;
    eprintln!(
        "liquid pixels: {} (one chunk), {} (two chunks); {differ} pixels differ",
        liquid(&one),
        liquid(&split)
    );
    assert!(
        liquid(&split) > total / 20,
        "the chunked picture shows the liquid"
    );
    assert!(differ * 200 <= total, "{differ} of {total} pixels differ");
}
