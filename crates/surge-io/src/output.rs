//! The output directory of a run: `frame_000000.ply` … and `stats.jsonl` (docs/ARCHITECTURE.md,
//! "Command line, scene and output").

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::{IoError, StatsWriter, atomic::temp_path, write_ply};

/// Name of the statistics file inside the output directory.
pub const STATS_FILE: &str = "stats.jsonl";

/// An output directory that existed and was writable when it was opened.
#[derive(Clone, Debug)]
pub struct OutputDir {
    path: PathBuf,
}

impl OutputDir {
    /// Creates the directory (and its parents) if needed and checks that it is writable by creating
    /// and removing a probe file, so that an unwritable `--out` fails before any simulating.
    pub fn create(path: impl Into<PathBuf>) -> Result<Self, IoError> {
        let path = path.into();
        if path.exists() && !path.is_dir() {
            return Err(IoError::NotADirectory { path });
        }
        fs::create_dir_all(&path).map_err(|source| IoError::CreateDir {
            path: path.clone(),
            source,
        })?;
        let probe = temp_path(&path.join("write-probe"));
        let result = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&probe)
            .and_then(|mut f| f.write_all(b"surge"))
            .and_then(|()| fs::remove_file(&probe));
        if let Err(source) = result {
            let _ = fs::remove_file(&probe);
            return Err(IoError::NotWritable { path, source });
        }
        Ok(Self { path })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// File name of frame `frame`: `frame_000042.ply` (six digits, more when it needs them).
    pub fn frame_name(frame: u32) -> String {
        format!("frame_{frame:06}.ply")
    }

    /// Full path of frame `frame`.
    pub fn frame_path(&self, frame: u32) -> PathBuf {
        self.path.join(Self::frame_name(frame))
    }

    /// Full path of `stats.jsonl`.
    pub fn stats_path(&self) -> PathBuf {
        self.path.join(STATS_FILE)
    }

    /// A [`StatsWriter`] for this directory's `stats.jsonl`, starting with no rows (a file left by an
    /// earlier run is replaced at the first row).
    pub fn stats_writer(&self) -> StatsWriter {
        StatsWriter::new(self.stats_path())
    }

    /// Writes frame `frame` atomically as PLY (see [`write_ply`]) and returns its path.
    pub fn write_frame(
        &self,
        frame: u32,
        positions: &[Vec3],
        velocities: &[Vec3],
        comment: &str,
    ) -> Result<PathBuf, IoError> {
        let path = self.frame_path(frame);
        write_ply(&path, positions, velocities, comment)?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_dir::TestDir;

    #[test]
    fn creates_parents_and_names_frames() {
        let dir = TestDir::new("outdir");
        let out = OutputDir::create(dir.path().join("a/b/c")).expect("create");
        assert!(out.path().is_dir());
        assert_eq!(OutputDir::frame_name(7), "frame_000007.ply");
        assert_eq!(OutputDir::frame_name(1_234_567), "frame_1234567.ply");
        let p = out
            .write_frame(3, &[Vec3::ONE], &[Vec3::X], "c")
            .expect("frame");
        assert_eq!(p, dir.path().join("a/b/c/frame_000003.ply"));
        let names: Vec<_> = fs::read_dir(out.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names, ["frame_000003.ply"], "the probe must be gone");
    }

    #[test]
    fn a_regular_file_is_refused_with_its_path() {
        let dir = TestDir::new("outdir-file");
        let file = dir.path().join("plain");
        fs::write(&file, b"x").expect("write");
        for p in [file.clone(), file.join("sub")] {
            let e = OutputDir::create(&p).expect_err("not a directory");
            let msg = e.to_string();
            assert!(
                msg.starts_with("cannot write to output directory") && msg.contains("plain"),
                "{msg}"
            );
        }
    }
}
