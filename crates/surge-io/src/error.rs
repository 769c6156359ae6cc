//! The one error type of this crate.

use std::path::PathBuf;

/// Why reading or writing an output file failed. Every message names the path and what failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IoError {
    /// The output directory (or one of its parents) could not be created.
    #[error("cannot write to output directory {}: cannot create it: {source}", .path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The output path exists but is not a directory.
    #[error("cannot write to output directory {}: it exists and is not a directory", .path.display())]
    NotADirectory {
        /// The path.
        path: PathBuf,
    },
    /// The output directory exists but a probe file could not be created and removed in it.
    #[error("cannot write to output directory {}: {source}", .path.display())]
    NotWritable {
        /// The directory.
        path: PathBuf,
        /// The I/O error of the probe.
        source: std::io::Error,
    },
    /// Writing a file (its temporary, the sync or the rename onto the final name) failed.
    #[error("cannot write {}: {what}: {source}", .path.display())]
    Write {
        /// The final file name.
        path: PathBuf,
        /// The step that failed (`create temporary file`, `fsync`, `rename`…).
        what: &'static str,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file could not be read.
    #[error("cannot read {}: {source}", .path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A PLY file was read but is not a point file this crate understands (or is truncated).
    #[error("{}: not a readable PLY point file: {message}", .path.display())]
    Ply {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the offending header line or byte offset.
        message: String,
    },
    /// A mesh file (OBJ or PLY) was read but is not one this crate understands.
    #[error("{}: not a readable mesh file: {message}", .path.display())]
    Mesh {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the offending line or count.
        message: String,
    },
    /// Particle arrays handed to a writer disagree in length.
    #[error("cannot write {}: {positions} positions but {velocities} velocities", .path.display())]
    LengthMismatch {
        /// The file that was to be written.
        path: PathBuf,
        /// Number of positions.
        positions: usize,
        /// Number of velocities.
        velocities: usize,
    },
    /// A statistics row could not be encoded as JSON.
    #[error("cannot write {}: cannot encode a statistics row: {source}", .path.display())]
    Json {
        /// The statistics file.
        path: PathBuf,
        /// The encoder's error.
        source: serde_json::Error,
    },
    /// A checkpoint file was read but is not a valid checkpoint (corrupt, truncated, other version).
    #[error("{}: not a valid checkpoint: {message}", .path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// `stats.jsonl` could not be continued (a resumed run).
    #[error("{}: cannot resume the statistics: {message}", .path.display())]
    Stats {
        /// The statistics file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A USD stage could not be written as asked (a path that is not `.usda`, frames out of
    /// order, no frames).
    #[error("{}: cannot write the USD stage: {message}", .path.display())]
    Usd {
        /// The stage file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The frame writer thread died unexpectedly (a bug, not a user error).
    #[error("the frame writer thread stopped unexpectedly")]
    WriterPanicked,
}
