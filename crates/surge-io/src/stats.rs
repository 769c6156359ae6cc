//! `stats.jsonl`: one JSON object per frame (docs/ARCHITECTURE.md, "Command line, scene and
//! output"), rewritten atomically after every frame.

use std::path::{Path, PathBuf};

use serde::{Serialize, Serializer};
use surge_core::FrameStats;

use crate::{IoError, write_atomic};

/// One row as written: the [`FrameStats`] fields under the same names, `pass_ms` as an object
/// `{pass: ms}` in step order. Non-finite numbers are written as `null` (serde_json's rule).
#[derive(Serialize)]
struct Row<'a> {
    frame: u32,
    time: f64,
    substeps: u32,
    particles: u64,
    particles_emitted: u64,
    particles_removed: u64,
    max_speed: f64,
    max_divergence: f64,
    pressure_iterations: u64,
    pressure_residual: f64,
    pressure_unconverged: u32,
    particles_in_solid: u64,
    viscosity_iterations: u64,
    viscosity_residual: f64,
    viscosity_unconverged: u32,
    wall_ms: f64,
    #[serde(serialize_with = "ordered_map")]
    pass_ms: &'a [(&'static str, f64)],
}

/// Serializes pairs as a JSON object keeping their order (a map type would sort them).
fn ordered_map<S: Serializer>(pairs: &&[(&'static str, f64)], s: S) -> Result<S::Ok, S::Error> {
    s.collect_map(pairs.iter().map(|(k, v)| (k, v)))
}

/// The JSON text of one `stats.jsonl` row, without the newline.
pub fn stats_row(stats: &FrameStats) -> Result<String, serde_json::Error> {
    serde_json::to_string(&Row {
        frame: stats.frame,
        time: stats.time,
        substeps: stats.substeps,
        particles: stats.particles,
        particles_emitted: stats.particles_emitted,
        particles_removed: stats.particles_removed,
        max_speed: stats.max_speed,
        max_divergence: stats.max_divergence,
        pressure_iterations: stats.pressure_iterations,
        pressure_residual: stats.pressure_residual,
        pressure_unconverged: stats.pressure_unconverged,
        particles_in_solid: stats.particles_in_solid,
        viscosity_iterations: stats.viscosity_iterations,
        viscosity_residual: stats.viscosity_residual,
        viscosity_unconverged: stats.viscosity_unconverged,
        wall_ms: stats.wall_ms,
        pass_ms: &stats.pass_ms,
    })
}

/// Writes `stats.jsonl`: keeps the rows so far and, after each new row, replaces the whole file
/// atomically, so a reader never sees a torn line even if the run is killed mid-write.
///
/// Rewriting costs O(rows) per frame; at a few hundred bytes a row that stays far below the cost
/// of the frame's PLY file for any practical frame count.
#[derive(Debug)]
pub struct StatsWriter {
    path: PathBuf,
    text: String,
    rows: usize,
}

impl StatsWriter {
    /// A writer for `path` with no rows; nothing is written until the first [`push`](Self::push).
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            text: String::new(),
            rows: 0,
        }
    }

    /// A writer that continues `path` after frame `frame`: it keeps the file's first `frame + 1`
    /// rows (frames 0 to `frame`, as a resumed run needs) and drops the rest, which the resumed
    /// run writes again. Fails when the file cannot be read or holds fewer rows, or a kept row is
    /// not the frame its line number says.
    pub fn resume(path: impl Into<PathBuf>, frame: u32) -> Result<Self, IoError> {
        let path = path.into();
        let old = std::fs::read_to_string(&path).map_err(|source| IoError::Read {
            path: path.clone(),
            source,
        })?;
        let bad = |message: String| IoError::Stats {
            path: path.clone(),
            message,
        };
        let keep = frame as usize + 1;
        let mut text = String::new();
        let mut rows = 0;
        for (i, line) in old.lines().take(keep).enumerate() {
            let row: serde_json::Value =
                serde_json::from_str(line).map_err(|e| bad(format!("line {}: {e}", i + 1)))?;
            if row["frame"].as_u64() != Some(i as u64) {
                return Err(bad(format!("line {} is not the row of frame {i}", i + 1)));
            }
            text.push_str(line);
            text.push('\n');
            rows += 1;
        }
        if rows < keep {
            return Err(bad(format!(
                "{rows} rows, but resuming after frame {frame} needs {keep}"
            )));
        }
        Ok(Self { path, text, rows })
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Rows written so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Appends a row and rewrites the file. On error the row is dropped again, so the rows kept
    /// always equal the file's last good contents plus nothing.
    pub fn push(&mut self, stats: &FrameStats) -> Result<(), IoError> {
        let row = stats_row(stats).map_err(|source| IoError::Json {
            path: self.path.clone(),
            source,
        })?;
        let old_len = self.text.len();
        self.text.push_str(&row);
        self.text.push('\n');
        match write_atomic(&self.path, self.text.as_bytes()) {
            Ok(()) => {
                self.rows += 1;
                Ok(())
            }
            Err(e) => {
                self.text.truncate(old_len);
                Err(e)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_dir::TestDir;

    fn stats(frame: u32) -> FrameStats {
        FrameStats {
            frame,
            time: f64::from(frame) / 60.0,
            substeps: 4 * frame,
            particles: 1536,
            particles_emitted: 12,
            particles_removed: 3,
            max_speed: 0.25 * f64::from(frame),
            max_divergence: 1e-6,
            pressure_iterations: 17,
            pressure_residual: 9e-6,
            pressure_unconverged: 1,
            particles_in_solid: 0,
            viscosity_iterations: 12,
            viscosity_residual: 4e-6,
            viscosity_unconverged: 0,
            wall_ms: 3.5,
            pass_ms: vec![("advect", 0.5), ("p2g", 1.0), ("pressure", 2.0)],
        }
    }

    #[test]
    fn file_holds_one_json_object_per_frame() {
        let dir = TestDir::new("stats");
        let mut w = StatsWriter::new(dir.path().join("stats.jsonl"));
        for f in 0..4 {
            w.push(&stats(f)).expect("push");
        }
        assert_eq!(w.rows(), 4);
        let text = std::fs::read_to_string(w.path()).expect("read");
        let rows: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).expect("a JSON object per line"))
            .collect();
        assert_eq!(rows.len(), 4);
        for (f, r) in rows.iter().enumerate() {
            assert_eq!(r["frame"], f as u64);
            for key in [
                "time",
                "substeps",
                "particles",
                "particles_emitted",
                "particles_removed",
                "max_speed",
                "max_divergence",
                "pressure_iterations",
                "pressure_residual",
                "pressure_unconverged",
                "particles_in_solid",
                "viscosity_iterations",
                "viscosity_residual",
                "viscosity_unconverged",
                "wall_ms",
            ] {
                assert!(r[key].is_number(), "{key} in {r}");
            }
            assert_eq!(r["pass_ms"]["p2g"], 1.0);
        }
        // The passes keep step order, not alphabetical order.
        let first = text.lines().next().expect("row");
        let (a, p, s) = (
            first.find("advect"),
            first.find("p2g"),
            first.find("pressure\""),
        );
        assert!(a < p && p < s, "{first}");
    }

    #[test]
    fn non_finite_values_become_null() {
        let mut s = stats(1);
        s.max_speed = f64::NAN;
        let row: serde_json::Value =
            serde_json::from_str(&stats_row(&s).expect("encode")).expect("parse");
        assert!(row["max_speed"].is_null());
    }

    #[test]
    fn a_failed_write_keeps_the_old_rows() {
        let dir = TestDir::new("stats-fail");
        let mut w = StatsWriter::new(dir.path().join("missing").join("stats.jsonl"));
        let e = w.push(&stats(0)).expect_err("no such directory");
        assert!(e.to_string().contains("stats.jsonl"), "{e}");
        assert_eq!(w.rows(), 0);
        std::fs::create_dir(dir.path().join("missing")).expect("mkdir");
        w.push(&stats(1)).expect("push");
        let text = std::fs::read_to_string(w.path()).expect("read");
        assert_eq!(text.lines().count(), 1);
    }
}
