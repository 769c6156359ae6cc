//! The CLI side of checkpoints (`surge run --checkpoint-every N --keep K`) and of `--resume`:
//! which checkpoint to continue from, and refusing one that belongs to another scene or backend.
//! The file format is `surge_io::checkpoint`; the state is `surge_core::SimState`.

use std::path::Path;

use surge_io::IoError;
use surge_io::checkpoint::{Checkpoint, list_checkpoints, read_checkpoint};

use crate::bake::Failure;

/// What a run stores: a checkpoint every `every` frames (0: none), keeping the newest `keep`.
#[derive(Clone, Copy, Debug)]
pub struct Plan {
    /// Frames between checkpoints; 0 writes none.
    pub every: u32,
    /// Checkpoints kept (older ones are removed after each new one is on disk).
    pub keep: usize,
}

impl Plan {
    /// Whether frame `frame` gets a checkpoint.
    pub fn due(&self, frame: u32) -> bool {
        self.every > 0 && frame.is_multiple_of(self.every)
    }
}

/// The identity a checkpoint records: program version and backend (`cpu`, or `gpu <adapter>
/// (<api>)`). A resume must match it: byte identity holds on the same backend and device only.
pub fn identity(backend: &str) -> String {
    format!("surge {} {backend}", env!("CARGO_PKG_VERSION"))
}

/// The newest valid checkpoint in `dir` for this scene and backend, `None` when there is none (a
/// resumed run then starts from frame 0). A corrupt newest checkpoint is skipped with a warning
/// for an older valid one; only corrupt ones, or one of another scene or backend, are refused
/// (exit 2), before anything is loaded.
pub fn newest(dir: &Path, scene_hash: u64, identity: &str) -> Result<Option<Checkpoint>, Failure> {
    let usage = |e: IoError| Failure::Usage(e.to_string());
    let mut corrupt = Vec::new();
    for (_, path) in list_checkpoints(dir).map_err(usage)?.iter().rev() {
        let c = match read_checkpoint(path) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("resume: skipping {e}");
                corrupt.push(e.to_string());
                continue;
            }
        };
        if c.scene_hash != scene_hash {
            return Err(Failure::Usage(format!(
                "{}: the checkpoint belongs to a different scene (scene hash {:016x}, this scene \
                 {scene_hash:016x}); resume with the scene it was written for, or run without --resume",
                path.display(),
                c.scene_hash
            )));
        }
        if c.identity != identity {
            return Err(Failure::Usage(format!(
                "{}: the checkpoint was written by `{}` but this run is `{identity}`; a resumed \
                 bake is identical only on the same program and backend",
                path.display(),
                c.identity
            )));
        }
        return Ok(Some(c));
    }
    if !corrupt.is_empty() {
        return Err(Failure::Usage(format!(
            "cannot resume: no valid checkpoint in {}:\n{}",
            dir.display(),
            corrupt.join("\n")
        )));
    }
    Ok(None)
}

/// The test-only fault `SURGE_TEST_POISON=FRAME,SUBSTEP,PARTICLE[,SPEED]`: at the end of G2P in
/// that substep (0-based) of that frame, that particle's velocity (by original index) turns NaN,
/// or `(SPEED, 0, 0)` m/s when SPEED is given (a huge finite speed tests the runaway bound), on
/// either backend, for the tests of instability detection. Ignored when unset or malformed.
pub fn poison_from_env(backend: &mut crate::bake::Backend) {
    let Ok(text) = std::env::var("SURGE_TEST_POISON") else {
        return;
    };
    let words: Vec<&str> = text.split(',').map(str::trim).collect();
    let (Some(f), Some(s), Some(p)) = (
        words.first().and_then(|w| w.parse::<u32>().ok()),
        words.get(1).and_then(|w| w.parse::<u32>().ok()),
        words.get(2).and_then(|w| w.parse::<u32>().ok()),
    ) else {
        return;
    };
    let velocity = match words.get(3) {
        None => glam::Vec3::NAN,
        Some(w) => match w.parse::<f32>() {
            Ok(speed) if words.len() == 4 => glam::Vec3::new(speed, 0.0, 0.0),
            _ => return,
        },
    };
    if words.len() > 4 {
        return;
    }
    match backend {
        crate::bake::Backend::Cpu(sim) => sim.poison_velocity_with(f, s, p as usize, velocity),
        crate::bake::Backend::Gpu { ctx, sim, .. } => {
            sim.poison_velocity(&ctx.device, f, s, p, velocity)
        }
    }
}
