//! `examples/embed.rs` runs as a test: the app's own device, Surge in the app's encoder, particles drawn
//! from Surge's buffers into a PNG that is not blank.

#[allow(dead_code, reason = "the example's `main` is not called here")]
#[path = "../examples/embed.rs"]
mod embed;

#[test]
fn embedding_example_draws_the_particles() {
    if std::env::var("SURGE_SKIP_GPU_TESTS").is_ok_and(|v| v == "1") {
        eprintln!("SURGE_SKIP_GPU_TESTS=1: skipping");
        return;
    }
    let dir = std::env::temp_dir().join(format!("surge-embed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let png = dir.join("embed.png");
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
    std::fs::remove_dir_all(&dir).ok();
}
