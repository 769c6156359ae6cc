//! The commands that open a GPU print only Surge's own lines, also without `XDG_RUNTIME_DIR`:
//! without it Mesa's drivers print `error: XDG_RUNTIME_DIR is invalid or not set in the
//! environment.` (once per probe) unless `surge::runtime_dir::ensure` gave the process a private
//! directory first.

mod common;

use common::{TestDir, describe, gpu_skipped, small_dam_break, stderr, surge_command, write_scene};

/// `surge ARGS` with `XDG_RUNTIME_DIR` removed from its environment.
fn without_runtime_dir(args: &[&str]) -> std::process::Output {
    let mut c = surge_command();
    c.args(args).env_remove("XDG_RUNTIME_DIR");
    c.output().expect("run the surge binary")
}

#[test]
fn gpu_commands_print_no_driver_lines_without_xdg_runtime_dir() {
    if gpu_skipped() {
        return;
    }
    let info = without_runtime_dir(&["info"]);
    assert!(info.status.success(), "{}", describe(&info));
    assert!(
        !stderr(&info).contains("XDG_RUNTIME_DIR"),
        "surge info: {}",
        describe(&info)
    );
    assert!(
        String::from_utf8_lossy(&info.stdout).contains("adapter 0"),
        "{}",
        describe(&info)
    );

    let dir = TestDir::new("runtime-dir", "render");
    let scene = write_scene(dir.path(), "scene.toml", &small_dam_break(1, ""));
    let out = dir.path().join("out");
    let run = without_runtime_dir(&[
        "run",
        scene.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--backend",
        "gpu",
        "--quiet",
    ]);
    assert!(run.status.success(), "{}", describe(&run));
    assert!(
        !stderr(&run).contains("XDG_RUNTIME_DIR"),
        "surge run: {}",
        describe(&run)
    );
    let render = without_runtime_dir(&["render", out.to_str().expect("utf-8")]);
    assert!(render.status.success(), "{}", describe(&render));
    assert!(
        !stderr(&render).contains("XDG_RUNTIME_DIR"),
        "surge render: {}",
        describe(&render)
    );
    assert!(out.join("render_000001.png").is_file());
}
