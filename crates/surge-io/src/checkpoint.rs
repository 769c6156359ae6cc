//! Checkpoints: the complete simulation state ([`SimState`]) in a small binary file, written
//! atomically every N frames and read back by `surge run --resume`.
//!
//! # File format, version 1
//! All integers and floats little-endian. A file is `checkpoint_FFFFFF.surge` (the frame number, six
//! digits or more) in the output directory.
//!
//! | offset | size | field |
//! |-------:|-----:|-------|
//! | 0  | 8 | magic `SURGECKP` |
//! | 8  | 4 | version, `u32` = 1 |
//! | 12 | 4 | header length in bytes, `u32` (offset of the first section) |
//! | 16 | 8 | scene hash, `u64` ([`surge_core::scene_hash`]) |
//! | 24 | 4 | frame, `u32` |
//! | 28 | 4 | reserved, 0 |
//! | 32 | 8 | simulated time, `f64` seconds |
//! | 40 | 8 | substeps since frame 0, `u64` |
//! | 48 | 8 | particle capacity (`max_particles`), `u64` |
//! | 56 | 4 | identity length L, `u32` |
//! | 60 | L | identity, UTF-8: `surge <version> <backend>` (`cpu`, or `gpu <adapter> (<api>)`) |
//!
//! Then sections up to the last 4 bytes, each: tag (4 ASCII bytes), element size `u32`, element
//! count `u64`, then count × size bytes. Tags: `POS_`, `VEL_` (particles, 3 × `f32` each, original
//! order), `AFX_`, `AFY_`, `AFZ_` (APIC vectors, 3 × `f32`, only with APIC), `FU__`, `FV__`, `FW__`
//! (MAC face velocities, `f32`, x fastest), `PRS_` (pressure, `f64` per cell), `BKW_` (backend
//! words, `u64`). The last 4 bytes are the CRC-32 (IEEE 802.3, reflected, as zlib computes it) of
//! every byte before them.
//!
//! There is no random-number state: seeding and emission use a counter-based hash keyed by the
//! scene's seed, so the same (scene, time) gives the same numbers.
//!
//! The reader treats a file as untrusted: the checksum is verified before anything is parsed, and
//! every length is checked against the bytes that remain before anything is allocated, so a
//! truncated, corrupt or hostile file is refused with a message, never half-loaded.

use std::fs;
use std::path::{Path, PathBuf};

use glam::Vec3;
use surge_core::SimState;

use crate::{IoError, write_atomic};

/// The magic bytes a checkpoint starts with.
pub const CHECKPOINT_MAGIC: &[u8; 8] = b"SURGECKP";
/// The format version this crate writes and reads.
pub const CHECKPOINT_VERSION: u32 = 1;
/// Prefix and extension of checkpoint file names.
const PREFIX: &str = "checkpoint_";
const EXT: &str = ".surge";

/// A checkpoint: the state and what it belongs to.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// [`surge_core::scene_hash`] of the scene.
    pub scene_hash: u64,
    /// The program and backend that wrote it (byte identity holds on the same backend only).
    pub identity: String,
    /// The simulation state.
    pub state: SimState,
}

/// The file name of frame `frame`'s checkpoint: `checkpoint_000042.surge`.
pub fn checkpoint_name(frame: u32) -> String {
    format!("{PREFIX}{frame:06}{EXT}")
}

/// The frame a checkpoint file name stands for, or `None` for any other name.
fn frame_of(name: &str) -> Option<u32> {
    let digits = name.strip_prefix(PREFIX)?.strip_suffix(EXT)?;
    if digits.len() < 6 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// The checkpoints in `dir` as (frame, path), oldest first.
pub fn list_checkpoints(dir: &Path) -> Result<Vec<(u32, PathBuf)>, IoError> {
    let read = fs::read_dir(dir).map_err(|source| IoError::Read {
        path: dir.to_owned(),
        source,
    })?;
    let mut found: Vec<(u32, PathBuf)> = read
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name();
            let frame = frame_of(name.to_str()?)?;
            Some((frame, e.path()))
        })
        .collect();
    found.sort();
    Ok(found)
}

/// CRC-32 (IEEE 802.3 polynomial, reflected; the zlib/PNG checksum) lookup table.
const CRC_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};

/// CRC-32 of `bytes` (as zlib's `crc32`).
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c = CRC_TABLE[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

fn section(
    out: &mut Vec<u8>,
    tag: &[u8; 4],
    size: u32,
    count: usize,
    data: impl Iterator<Item = u8>,
) {
    out.extend_from_slice(tag);
    out.extend_from_slice(&size.to_le_bytes());
    out.extend_from_slice(&(count as u64).to_le_bytes());
    out.extend(data);
}

fn vec3_section(out: &mut Vec<u8>, tag: &[u8; 4], v: &[Vec3]) {
    section(
        out,
        tag,
        12,
        v.len(),
        v.iter()
            .flat_map(|x| [x.x, x.y, x.z])
            .flat_map(f32::to_le_bytes),
    );
}

/// The bytes of a checkpoint file (see the module docs).
pub fn encode_checkpoint(c: &Checkpoint) -> Vec<u8> {
    let s = &c.state;
    let id = c.identity.as_bytes();
    let mut out = Vec::with_capacity(
        64 + id.len()
            + 24 * s.positions.len()
            + 8 * s.pressure.len()
            + 12 * s.face_velocity[0].len(),
    );
    out.extend_from_slice(CHECKPOINT_MAGIC);
    out.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
    out.extend_from_slice(&((60 + id.len()) as u32).to_le_bytes());
    out.extend_from_slice(&c.scene_hash.to_le_bytes());
    out.extend_from_slice(&s.frame.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&s.time.to_le_bytes());
    out.extend_from_slice(&s.substeps.to_le_bytes());
    out.extend_from_slice(&s.max_particles.to_le_bytes());
    out.extend_from_slice(&(id.len() as u32).to_le_bytes());
    out.extend_from_slice(id);
    vec3_section(&mut out, b"POS_", &s.positions);
    vec3_section(&mut out, b"VEL_", &s.velocities);
    for (tag, a) in [b"AFX_", b"AFY_", b"AFZ_"].iter().zip(&s.affine) {
        if !a.is_empty() {
            vec3_section(&mut out, tag, a);
        }
    }
    for (tag, f) in [b"FU__", b"FV__", b"FW__"].iter().zip(&s.face_velocity) {
        section(
            &mut out,
            tag,
            4,
            f.len(),
            f.iter().flat_map(|x| x.to_le_bytes()),
        );
    }
    section(
        &mut out,
        b"PRS_",
        8,
        s.pressure.len(),
        s.pressure.iter().flat_map(|x| x.to_le_bytes()),
    );
    if !s.backend_words.is_empty() {
        section(
            &mut out,
            b"BKW_",
            8,
            s.backend_words.len(),
            s.backend_words.iter().flat_map(|x| x.to_le_bytes()),
        );
    }
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// A bounds-checked little-endian reader over untrusted bytes.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let left = self.bytes.len() - self.at;
        if n > left {
            return Err(format!(
                "truncated at byte {}: {what} needs {n} bytes, {left} remain",
                self.at
            ));
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self, what: &str) -> Result<u64, String> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }
}

fn f32s(b: &[u8]) -> impl Iterator<Item = f32> + '_ {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
}

fn u64s(b: &[u8]) -> impl Iterator<Item = u64> + '_ {
    b.chunks_exact(8).map(|c| {
        let mut a = [0u8; 8];
        a.copy_from_slice(c);
        u64::from_le_bytes(a)
    })
}

fn vec3s(b: &[u8]) -> Vec<Vec3> {
    let v: Vec<f32> = f32s(b).collect();
    v.chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect()
}

/// Parses checkpoint bytes; `Err` says what is wrong (and where).
pub fn decode_checkpoint(bytes: &[u8]) -> Result<Checkpoint, String> {
    if bytes.len() < 64 {
        return Err(format!(
            "{} bytes is too short for a checkpoint",
            bytes.len()
        ));
    }
    if &bytes[..8] != CHECKPOINT_MAGIC {
        return Err("not a surge checkpoint (bad magic bytes)".into());
    }
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if version != CHECKPOINT_VERSION {
        return Err(format!(
            "format version {version}, this surge reads version {CHECKPOINT_VERSION}"
        ));
    }
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    let stored = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
    let actual = crc32(body);
    if stored != actual {
        return Err(format!(
            "checksum mismatch (stored {stored:08x}, computed {actual:08x}): the file is corrupt or truncated"
        ));
    }
    let mut c = Cursor {
        bytes: body,
        at: 12,
    };
    let header_len = c.u32("header length")? as usize;
    let scene_hash = c.u64("scene hash")?;
    let frame = c.u32("frame")?;
    let _reserved = c.u32("reserved")?;
    let time = f64::from_bits(c.u64("time")?);
    let substeps = c.u64("substeps")?;
    let max_particles = c.u64("max_particles")?;
    let id_len = c.u32("identity length")? as usize;
    let identity = std::str::from_utf8(c.take(id_len, "identity")?)
        .map_err(|_| "the identity is not UTF-8".to_owned())?
        .to_owned();
    if c.at != header_len {
        return Err(format!(
            "header length {header_len} but the header ends at byte {}",
            c.at
        ));
    }
    let mut state = SimState {
        frame,
        time,
        substeps,
        max_particles,
        ..Default::default()
    };
    let mut seen: Vec<[u8; 4]> = Vec::new();
    while c.at < body.len() {
        let at = c.at;
        let tag: [u8; 4] = c.take(4, "section tag")?.try_into().map_err(|_| "tag")?;
        let name = String::from_utf8_lossy(&tag).into_owned();
        if seen.contains(&tag) {
            return Err(format!("section {name} appears twice (byte {at})"));
        }
        seen.push(tag);
        let size = c.u32("element size")?;
        let count = c.u64("element count")?;
        let want = match &tag {
            b"POS_" | b"VEL_" | b"AFX_" | b"AFY_" | b"AFZ_" => 12,
            b"FU__" | b"FV__" | b"FW__" => 4,
            b"PRS_" | b"BKW_" => 8,
            _ => return Err(format!("unknown section {name:?} at byte {at}")),
        };
        if size != want {
            return Err(format!(
                "section {name}: element size {size}, expected {want}"
            ));
        }
        // Checked against the bytes left before anything is allocated.
        let len = count
            .checked_mul(u64::from(size))
            .and_then(|n| usize::try_from(n).ok())
            .ok_or_else(|| format!("section {name}: {count} elements overflow"))?;
        let data = c.take(len, &format!("section {name}"))?;
        match &tag {
            b"POS_" => state.positions = vec3s(data),
            b"VEL_" => state.velocities = vec3s(data),
            b"AFX_" => state.affine[0] = vec3s(data),
            b"AFY_" => state.affine[1] = vec3s(data),
            b"AFZ_" => state.affine[2] = vec3s(data),
            b"FU__" => state.face_velocity[0] = f32s(data).collect(),
            b"FV__" => state.face_velocity[1] = f32s(data).collect(),
            b"FW__" => state.face_velocity[2] = f32s(data).collect(),
            b"PRS_" => state.pressure = u64s(data).map(f64::from_bits).collect(),
            _ => state.backend_words = u64s(data).collect(),
        }
    }
    for tag in [b"POS_", b"VEL_", b"FU__", b"FV__", b"FW__", b"PRS_"] {
        if !seen.contains(tag) {
            return Err(format!(
                "section {} is missing",
                String::from_utf8_lossy(tag)
            ));
        }
    }
    let n = state.positions.len();
    if state.velocities.len() != n {
        return Err(format!(
            "{n} positions but {} velocities",
            state.velocities.len()
        ));
    }
    if state.affine.iter().any(|a| !a.is_empty() && a.len() != n) {
        return Err(format!("APIC vectors do not match the {n} particles"));
    }
    if n as u64 > max_particles {
        return Err(format!(
            "{n} particles exceed the capacity of {max_particles}"
        ));
    }
    Ok(Checkpoint {
        scene_hash,
        identity,
        state,
    })
}

/// Reads and verifies the checkpoint at `path`.
pub fn read_checkpoint(path: &Path) -> Result<Checkpoint, IoError> {
    let bytes = fs::read(path).map_err(|source| IoError::Read {
        path: path.to_owned(),
        source,
    })?;
    decode_checkpoint(&bytes).map_err(|message| IoError::Checkpoint {
        path: path.to_owned(),
        message,
    })
}

/// Writes `c` atomically as `dir/checkpoint_FFFFFF.surge`, then removes the oldest checkpoints so
/// that `keep` (at least 1) remain. Returns the path written.
pub fn write_checkpoint(dir: &Path, c: &Checkpoint, keep: usize) -> Result<PathBuf, IoError> {
    let path = dir.join(checkpoint_name(c.state.frame));
    write_atomic(&path, &encode_checkpoint(c))?;
    prune_checkpoints(dir, keep)?;
    Ok(path)
}

/// Removes the oldest checkpoints in `dir` so that `keep` (at least 1) remain.
pub fn prune_checkpoints(dir: &Path, keep: usize) -> Result<(), IoError> {
    let all = list_checkpoints(dir)?;
    let excess = all.len().saturating_sub(keep.max(1));
    for (_, path) in &all[..excess] {
        fs::remove_file(path).map_err(|source| IoError::Write {
            path: path.clone(),
            what: "cannot remove an old checkpoint",
            source,
        })?;
    }
    Ok(())
}

/// Removes the temporaries a killed run left in `dir` (hidden `.NAME.<pid>-<n>.tmp` files of
/// [`write_atomic`] whose NAME is a frame, `stats.jsonl` or a checkpoint). Best effort; returns how
/// many were removed. Call it only when no other run writes into `dir`.
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let Ok(read) = fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in read.filter_map(Result::ok) {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        let ours = name.starts_with(".frame_")
            || name.starts_with(".stats.jsonl.")
            || name.starts_with(&format!(".{PREFIX}"));
        if ours && name.ends_with(".tmp") && fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_dir::TestDir;

    fn sample(frame: u32, apic: bool) -> Checkpoint {
        let p = vec![
            Vec3::new(0.1, 0.2, 0.3),
            Vec3::new(-1.0, f32::MIN_POSITIVE, 7.5),
        ];
        let a = if apic { p.clone() } else { Vec::new() };
        Checkpoint {
            scene_hash: 0x1234_5678_9abc_def0,
            identity: "surge 0.1.0 cpu".into(),
            state: SimState {
                frame,
                time: f64::from(frame) / 60.0,
                substeps: 99,
                max_particles: 10,
                velocities: p.iter().map(|x| *x * 2.0).collect(),
                positions: p,
                affine: [a.clone(), a.clone(), a],
                face_velocity: [vec![1.0, -0.0], vec![2.5], vec![f32::EPSILON; 3]],
                pressure: vec![1.0 / 3.0, 0.0, -2.0],
                backend_words: if apic { vec![7, u64::MAX] } else { Vec::new() },
            },
        }
    }

    #[test]
    fn round_trips_bit_for_bit() {
        for apic in [false, true] {
            let c = sample(12, apic);
            let bytes = encode_checkpoint(&c);
            assert_eq!(&bytes[..8], CHECKPOINT_MAGIC);
            let back = decode_checkpoint(&bytes).expect("decode");
            assert_eq!(back, c);
            // -0.0 keeps its sign bit (PartialEq alone would not see it).
            assert_eq!(
                back.state.face_velocity[0][1].to_bits(),
                (-0.0f32).to_bits()
            );
        }
        // zlib's check value.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn every_truncation_and_every_flipped_byte_is_refused() {
        let bytes = encode_checkpoint(&sample(3, true));
        for len in 0..bytes.len() {
            assert!(
                decode_checkpoint(&bytes[..len]).is_err(),
                "truncated to {len}"
            );
        }
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            assert!(decode_checkpoint(&b).is_err(), "byte {i} flipped");
        }
    }

    #[test]
    fn a_huge_count_with_a_valid_checksum_is_refused_without_allocating() {
        let mut bytes = encode_checkpoint(&sample(3, false));
        bytes.truncate(bytes.len() - 4);
        // The POS_ section's count, right after the header.
        let header = u32::from_le_bytes(bytes[12..16].try_into().expect("4")) as usize;
        bytes[header + 8..header + 16].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
        let crc = crc32(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        let e = decode_checkpoint(&bytes).expect_err("hostile count");
        assert!(e.contains("POS_"), "{e}");
    }

    #[test]
    fn writing_prunes_to_keep_and_lists_in_frame_order() {
        let dir = TestDir::new("ckpt");
        for f in [5, 10, 15, 20] {
            write_checkpoint(dir.path(), &sample(f, false), 2).expect("write");
        }
        std::fs::write(dir.path().join("checkpoint_x.surge"), b"not one").expect("write");
        let frames: Vec<u32> = list_checkpoints(dir.path())
            .expect("list")
            .into_iter()
            .map(|(f, _)| f)
            .collect();
        assert_eq!(frames, [15, 20]);
        let c = read_checkpoint(&dir.path().join(checkpoint_name(20))).expect("read");
        assert_eq!(c, sample(20, false));
    }
}
