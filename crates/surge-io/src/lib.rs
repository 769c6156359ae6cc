//! Surge's output side (docs/ARCHITECTURE.md, "Command line, scene and output"): PLY point frames,
//! `stats.jsonl`, checkpoints ([`checkpoint`]), surface meshes of the particles ([`surface`],
//! OBJ/PLY files), USD stages of whole bakes ([`usd`]), and the atomic writes behind them.
//!
//! Every file is built in memory (a USD stage is streamed through temporaries instead, see [`usd`])
//! and replaces its final name atomically ([`write_atomic`]), so an interrupted run never leaves a
//! torn frame. Positions are world metres and velocities m/s.

mod atomic;
pub mod checkpoint;
mod error;
mod mesh_file;
mod output;
mod ply;
mod stats;
pub mod surface;
pub mod usd;
mod writer;

pub use atomic::write_atomic;
pub use checkpoint::{Checkpoint, read_checkpoint, write_checkpoint};
pub use error::IoError;
pub use mesh_file::{
    MeshFormat, decode_mesh_ply, decode_obj, encode_mesh_ply, encode_obj, mesh_name, read_mesh,
    write_mesh,
};
pub use output::{OutputDir, STATS_FILE};
pub use ply::{PLY_BYTES_PER_PARTICLE, PlyPoints, decode_ply, encode_ply, read_ply, write_ply};
pub use stats::{StatsWriter, stats_row};
pub use usd::{StageSettings, USDA_EXTENSION, UsdSummary, UsdWriter};
pub use writer::{FrameRecord, FrameWriter};

/// A scratch directory for unit tests, removed on drop (no `tempfile` dependency needed for this).
#[cfg(test)]
mod test_dir {
    use std::path::{Path, PathBuf};
    use std::sync::atomic::{AtomicU32, Ordering};

    static NEXT: AtomicU32 = AtomicU32::new(0);

    pub(crate) struct TestDir(PathBuf);

    impl TestDir {
        pub(crate) fn new(name: &str) -> Self {
            let n = NEXT.fetch_add(1, Ordering::Relaxed);
            let path = std::env::temp_dir()
                .join(format!("surge-io-test-{}-{n}-{name}", std::process::id()));
            let _ = std::fs::remove_dir_all(&path);
            std::fs::create_dir_all(&path).expect("create test directory");
            Self(path)
        }

        pub(crate) fn path(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for TestDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}
