//! A private `XDG_RUNTIME_DIR` for the commands that open a GPU.
//!
//! Mesa's drivers (lavapipe, and the EGL/GL platform code wgpu probes when it enumerates
//! adapters) try to reach a Wayland compositor and print `error: XDG_RUNTIME_DIR is invalid or
//! not set in the environment.` on stderr, once per probe, when that variable does not name a
//! directory: lines that look like Surge's errors but are not. [`ensure`] gives such a process a
//! private runtime directory before any GPU is opened, so a user sees only Surge's own messages.
//!
//! The variable is read by C code in the driver, so it must be in the process environment before
//! the driver loads; setting it from Rust while the process runs needs `unsafe` (Rust 2024's
//! `std::env::set_var`), which the workspace forbids. [`ensure`] restarts the program instead
//! (`exec`, the same process id, arguments and other variables), once.

/// Marks the restarted process, so that it never restarts again.
const RESTARTED: &str = "SURGE_RUNTIME_DIR_RESTARTED";

/// On Linux, when `XDG_RUNTIME_DIR` is unset or names no directory: creates
/// `$TMPDIR/surge-xdg-<uid>` (mode 0700; `/tmp` without `TMPDIR`) if needed and restarts this
/// program with the variable naming it. Returns when nothing needs doing, on other systems, or
/// when the directory cannot be made private or the restart fails (the program then runs as it
/// would have, the driver's lines included).
pub fn ensure() {
    #[cfg(target_os = "linux")]
    linux::ensure();
}

#[cfg(target_os = "linux")]
mod linux {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    use std::os::unix::process::CommandExt;
    use std::path::{Path, PathBuf};

    pub(super) fn ensure() {
        if std::env::var_os(super::RESTARTED).is_some() {
            return;
        }
        if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| Path::new(&d).is_dir()) {
            return;
        }
        let Some(dir) = private_dir() else { return };
        let Ok(exe) = std::env::current_exe() else {
            return;
        };
        let mut args = std::env::args_os();
        let arg0 = args.next().unwrap_or_else(|| exe.clone().into_os_string());
        // `exec` returns only when it failed; the program then goes on without the directory.
        let _ = std::process::Command::new(&exe)
            .arg0(arg0)
            .args(args)
            .env("XDG_RUNTIME_DIR", &dir)
            .env(super::RESTARTED, "1")
            .exec();
    }

    /// `$TMPDIR/surge-xdg-<uid>`, created with mode 0700, or an existing directory there that
    /// this user owns and nobody else may enter; `None` otherwise.
    fn private_dir() -> Option<PathBuf> {
        let uid = std::fs::metadata("/proc/self").ok()?.uid();
        let dir = std::env::temp_dir().join(format!("surge-xdg-{uid}"));
        let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
        let meta = std::fs::symlink_metadata(&dir).ok()?;
        let private = meta.is_dir() && meta.uid() == uid && meta.permissions().mode() & 0o077 == 0;
        private.then_some(dir)
    }
}
