//! `include/surge.h` is what cbindgen makes of the crate now: regenerated and compared, so a
//! change to the C API that was not carried into the checked-in header fails here.
//! `SURGE_UPDATE_HEADER=1 cargo test --workspace --release --test header` rewrites it.

use std::path::Path;

#[test]
fn the_checked_in_header_is_current() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(dir)
        .with_config(config)
        .generate()
        .expect("cbindgen parses the crate")
        .write(&mut generated);
    let generated = String::from_utf8(generated).expect("UTF-8");
    let path = dir.join("include/surge.h");
    if std::env::var_os("SURGE_UPDATE_HEADER").is_some_and(|v| v == "1") {
        std::fs::write(&path, &generated).expect("write include/surge.h");
    }
    let checked_in = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        checked_in == generated,
        "crates/surge-capi/include/surge.h is stale: regenerate it with \
         `SURGE_UPDATE_HEADER=1 cargo test --workspace --release --test header`"
    );
}
