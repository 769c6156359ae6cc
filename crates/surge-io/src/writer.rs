//! The frame writer thread: simulation never waits on disk (docs/ARCHITECTURE.md, "Buffer sets").
//! The simulating thread hands each finished frame (particles and its statistics row) to
//! [`FrameWriter::submit`]; a background thread writes the PLY and rewrites `stats.jsonl`, both
//! atomically, in frame order. The queue is bounded, so a disk slower than the simulation applies
//! back-pressure instead of growing memory without bound.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use glam::Vec3;
use surge_core::FrameStats;

use crate::checkpoint::{Checkpoint, write_checkpoint};
use crate::{IoError, OutputDir, StatsWriter};

/// One finished frame on its way to disk.
#[derive(Clone, Debug)]
pub struct FrameRecord {
    /// Particle positions, world metres.
    pub positions: Vec<Vec3>,
    /// Particle velocities, m/s.
    pub velocities: Vec<Vec3>,
    /// The frame's statistics row (its `frame` names the file).
    pub stats: FrameStats,
}

/// What the writer thread is asked to do, in order.
enum Job {
    /// Write a frame's PLY and statistics row.
    Frame(FrameRecord),
    /// Write a checkpoint (after every frame queued before it), keeping the newest `keep`.
    Checkpoint(Box<Checkpoint>, usize),
}

/// A background writer for one output directory.
pub struct FrameWriter {
    tx: Option<SyncSender<Job>>,
    handle: Option<JoinHandle<Result<u32, IoError>>>,
}

/// Frames that may wait in the queue: two in flight while the simulation computes the next.
const QUEUE: usize = 2;

impl FrameWriter {
    /// Starts the thread. `comment(frame, time)` is the PLY header comment of each frame.
    pub fn spawn(out: OutputDir, comment: impl Fn(u32, f64) -> String + Send + 'static) -> Self {
        Self::spawn_with(out, true, comment)
    }

    /// Like [`Self::spawn`]; with `frames` false only `stats.jsonl` is written (no PLY files), for
    /// runs that measure the simulation without frame output.
    pub fn spawn_with(
        out: OutputDir,
        frames: bool,
        comment: impl Fn(u32, f64) -> String + Send + 'static,
    ) -> Self {
        let stats = out.stats_writer();
        Self::spawn_resumed(out, frames, stats, comment)
    }

    /// Like [`Self::spawn_with`], appending to `stats` (a resumed run's rows so far, see
    /// [`StatsWriter::resume`]) instead of starting `stats.jsonl` afresh.
    pub fn spawn_resumed(
        out: OutputDir,
        frames: bool,
        stats: StatsWriter,
        comment: impl Fn(u32, f64) -> String + Send + 'static,
    ) -> Self {
        let (tx, rx) = sync_channel::<Job>(QUEUE);
        let handle = std::thread::Builder::new()
            .name("surge-writer".into())
            .spawn(move || write_loop(&out, frames, stats, &rx, &comment))
            .ok();
        Self {
            tx: Some(tx),
            handle,
        }
    }

    /// Queues a frame; `false` when the writer has stopped on an error (which [`Self::finish`]
    /// returns).
    pub fn submit(&self, record: FrameRecord) -> bool {
        self.tx
            .as_ref()
            .is_some_and(|tx| tx.send(Job::Frame(record)).is_ok())
    }

    /// Queues a checkpoint: it is written (atomically) after every frame submitted before it, so
    /// that its frame's PLY and `stats.jsonl` row are on disk first; then the oldest checkpoints
    /// are removed so that `keep` remain. `false` when the writer has stopped on an error.
    pub fn submit_checkpoint(&self, checkpoint: Checkpoint, keep: usize) -> bool {
        self.tx
            .as_ref()
            .is_some_and(|tx| tx.send(Job::Checkpoint(Box::new(checkpoint), keep)).is_ok())
    }

    /// Waits for every queued frame to be on disk; returns how many were written, or the first error.
    pub fn finish(mut self) -> Result<u32, IoError> {
        self.tx = None;
        match self.handle.take() {
            Some(h) => h.join().unwrap_or(Err(IoError::WriterPanicked)),
            None => Err(IoError::WriterPanicked),
        }
    }
}

impl Drop for FrameWriter {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn write_loop(
    out: &OutputDir,
    frames: bool,
    mut stats: StatsWriter,
    rx: &Receiver<Job>,
    comment: &dyn Fn(u32, f64) -> String,
) -> Result<u32, IoError> {
    let mut written = 0;
    for job in rx {
        let record = match job {
            Job::Frame(record) => record,
            Job::Checkpoint(c, keep) => {
                write_checkpoint(out.path(), &c, keep)?;
                continue;
            }
        };
        let s = &record.stats;
        if frames {
            let comment = comment(s.frame, s.time);
            out.write_frame(s.frame, &record.positions, &record.velocities, &comment)?;
        }
        stats.push(s)?;
        written += 1;
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_dir::TestDir;

    #[test]
    fn frames_arrive_on_disk_in_order_with_stats() {
        let dir = TestDir::new("writer");
        let out = OutputDir::create(dir.path()).expect("dir");
        let writer = FrameWriter::spawn(out, |f, t| format!("frame {f} t {t}"));
        for frame in 0..5u32 {
            let stats = FrameStats {
                frame,
                time: f64::from(frame) / 10.0,
                particles: 2,
                ..Default::default()
            };
            let p = vec![Vec3::splat(frame as f32); 2];
            assert!(writer.submit(FrameRecord {
                positions: p.clone(),
                velocities: p,
                stats
            }));
        }
        assert_eq!(writer.finish().expect("written"), 5);
        for frame in 0..5u32 {
            let ply = crate::read_ply(&dir.path().join(OutputDir::frame_name(frame))).expect("ply");
            assert_eq!(ply.positions, vec![Vec3::splat(frame as f32); 2]);
        }
        let stats = std::fs::read_to_string(dir.path().join(crate::STATS_FILE)).expect("stats");
        assert_eq!(stats.lines().count(), 5);
    }
}
