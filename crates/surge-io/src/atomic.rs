//! Atomic file replacement: write a temporary file beside the target, fsync it, rename it over the
//! final name. A reader (or a run interrupted at any point) sees either the old file or the complete
//! new one, never a torn one (docs/ARCHITECTURE.md, "Command line, scene and output").

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::IoError;

/// Distinguishes temporaries of concurrent writes from one process (the pid alone does not).
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// The temporary name used for `path`: `.NAME.<pid>-<n>.tmp` in the same directory, so the rename
/// stays within one file system and the leftovers of a killed run are hidden and match `*.tmp`.
pub(crate) fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "surge".into(), |n| n.to_string_lossy().into_owned());
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}-{n}.tmp", std::process::id()))
}

/// Replaces `path` with `bytes` atomically. On any error the temporary file is removed and `path` is
/// left as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let tmp = temp_path(path);
    let result = write_then_rename(&tmp, path, bytes);
    if result.is_err() {
        // Best effort: the temporary may not exist (creation failed) or may already be renamed.
        let _ = fs::remove_file(&tmp);
    }
    result
}

fn write_then_rename(tmp: &Path, path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let err = |what: &'static str| {
        move |source| IoError::Write {
            path: path.to_owned(),
            what,
            source,
        }
    };
    let mut file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(tmp)
        .map_err(err("cannot create temporary file"))?;
    if let Some(e) = injected_fault(path) {
        // Half the bytes land in the temporary, as when a disk fills up mid-file.
        file.write_all(&bytes[..bytes.len() / 2])
            .map_err(err("write failed"))?;
        return Err(err("write failed")(e));
    }
    file.write_all(bytes).map_err(err("write failed"))?;
    file.flush().map_err(err("flush failed"))?;
    // The data must be on disk before the rename makes it visible under the final name; otherwise a
    // crash right after the rename can leave an empty file there.
    file.sync_all().map_err(err("fsync failed"))?;
    drop(file);
    fs::rename(tmp, path).map_err(err("rename onto the final name failed"))?;
    sync_parent(path);
    Ok(())
}

/// Replaces `path` atomically with the bytes `write` streams into it, for files too large to build
/// in memory ([`crate::usd`]): the same temporary, fsync and rename as [`write_atomic`]. On any
/// error (of `write` included) the temporary file is removed and `path` is left as it was.
pub(crate) fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), IoError> {
    let tmp = temp_path(path);
    let result = stream_then_rename(&tmp, path, write);
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

fn stream_then_rename(
    tmp: &Path,
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), IoError> {
    let err = |what: &'static str| {
        move |source| IoError::Write {
            path: path.to_owned(),
            what,
            source,
        }
    };
    let file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(tmp)
        .map_err(err("cannot create temporary file"))?;
    let mut out = std::io::BufWriter::with_capacity(1 << 20, file);
    write(&mut out).map_err(err("write failed"))?;
    if let Some(e) = injected_fault(path) {
        return Err(err("write failed")(e));
    }
    let file = out
        .into_inner()
        .map_err(|e| err("flush failed")(e.into_error()))?;
    file.sync_all().map_err(err("fsync failed"))?;
    drop(file);
    fs::rename(tmp, path).map_err(err("rename onto the final name failed"))?;
    sync_parent(path);
    Ok(())
}

/// Test-only fault injection: when the environment variable `SURGE_TEST_WRITE_FAIL_AT` names this
/// file (its file name, e.g. `frame_000004.ply`), the write fails with ENOSPC ("no space left on
/// device"), so the disk-full path can be tested without mounting a tiny file system.
fn injected_fault(path: &Path) -> Option<std::io::Error> {
    let target = std::env::var_os("SURGE_TEST_WRITE_FAIL_AT")?;
    (path.file_name() == Some(target.as_os_str())).then(|| std::io::Error::from_raw_os_error(28))
}

/// Makes the rename itself durable. Best effort: some file systems refuse to fsync a directory, and
/// the file is already complete under its final name either way.
fn sync_parent(path: &Path) {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if let Ok(dir) = File::open(parent) {
        let _ = dir.sync_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_dir::TestDir;

    #[test]
    fn replaces_the_file_and_leaves_no_temporary() {
        let dir = TestDir::new("atomic");
        let path = dir.path().join("a.bin");
        write_atomic(&path, b"old").expect("write");
        write_atomic(&path, b"new contents").expect("rewrite");
        assert_eq!(fs::read(&path).expect("read"), b"new contents");
        let names: Vec<_> = fs::read_dir(dir.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names, ["a.bin"]);
    }

    #[test]
    fn failure_names_the_path_and_removes_the_temporary() {
        let dir = TestDir::new("atomic-fail");
        // A directory in the way of the final name: the rename fails after the temporary was written.
        let path = dir.path().join("taken");
        fs::create_dir(&path).expect("mkdir");
        fs::write(path.join("keep"), b"x").expect("fill");
        let e = write_atomic(&path, b"data").expect_err("rename onto a non-empty directory");
        assert!(e.to_string().contains("taken"), "{e}");
        let names: Vec<_> = fs::read_dir(dir.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names, ["taken"]);
    }

    #[test]
    fn temporaries_sit_beside_the_target_and_end_in_tmp() {
        let t = temp_path(Path::new("/x/frame_000001.ply"));
        assert_eq!(t.parent(), Some(Path::new("/x")));
        let name = t.file_name().expect("name").to_string_lossy().into_owned();
        assert!(name.starts_with(".frame_000001.ply."), "{name}");
        assert!(name.ends_with(".tmp"), "{name}");
    }
}
