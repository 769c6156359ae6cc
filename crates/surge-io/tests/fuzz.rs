//! Seeded mutation fuzzing of every reader of untrusted bytes: the scene parser, the particle PLY
//! reader, both OBJ readers (surface meshes and mesh obstacles), the mesh PLY reader and the
//! checkpoint reader.
//!
//! Each target starts from the seed files under `fuzz/corpus/<target>/` (committed, a few KB) and
//! applies a fixed number of random mutations per case (bit flips, interesting bytes and numbers,
//! deletions, duplications, truncations, splices). The property: the reader returns `Ok` or its
//! typed error and never panics. Unbounded allocation shows up as a capacity-overflow panic or an
//! abort, which fails the test too; the readers check every count against the bytes present before
//! allocating. Inputs that once crashed a reader live in the corpus as regression cases.
//!
//! The default run is bounded (a few thousand cases per target, deterministic seed); the
//! `#[ignore]`d `fuzz_long` runs many more: `SURGE_FUZZ_CASES=200000 cargo test --release -p
//! surge-io --test fuzz -- --ignored`.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

/// Cases per target in the default (CI) run.
const CASES: u64 = 20_000;

fn corpus_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(target)
}

/// The seed inputs of `target`, sorted by name so the run is deterministic.
fn corpus(target: &str) -> Vec<Vec<u8>> {
    let dir = corpus_dir(target);
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("corpus {}: {e}", dir.display()))
        .map(|e| e.expect("corpus entry").path())
        .filter(|p| p.is_file())
        .collect();
    paths.sort();
    let seeds: Vec<Vec<u8>> = paths
        .iter()
        .map(|p| std::fs::read(p).expect("corpus file"))
        .collect();
    assert!(!seeds.is_empty(), "no seeds in {}", dir.display());
    seeds
}

/// xorshift64*: small, seeded, the same on every machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Text that stresses number parsing and counts.
const TOKENS: [&[u8]; 16] = [
    b"0",
    b"-1",
    b"4294967295",
    b"4294967296",
    b"18446744073709551615",
    b"99999999999999999999999",
    b"1e308",
    b"-1e308",
    b"nan",
    b"inf",
    b"1e-320",
    b"\n",
    b" ",
    b"[",
    b"\"",
    b"=",
];

/// One random mutation of `data` in place.
fn mutate(rng: &mut Rng, data: &mut Vec<u8>, seeds: &[Vec<u8>]) {
    let len = data.len();
    match rng.below(9) {
        0 if len > 0 => {
            let i = rng.below(len);
            data[i] ^= 1 << rng.below(8);
        }
        1 if len > 0 => {
            let i = rng.below(len);
            data[i] = [0u8, 0xff, 0x7f, 0x80, b'0', b'9', b'\n', b'-'][rng.below(8)];
        }
        2 if len > 0 => {
            let a = rng.below(len);
            let b = (a + 1 + rng.below(16)).min(len);
            data.drain(a..b);
        }
        3 if len > 0 => {
            let a = rng.below(len);
            let b = (a + 1 + rng.below(64)).min(len);
            let chunk = data[a..b].to_vec();
            let at = rng.below(len + 1);
            data.splice(at..at, chunk);
        }
        4 => data.truncate(rng.below(len + 1)),
        5 => {
            let at = rng.below(len + 1);
            let token = TOKENS[rng.below(TOKENS.len())];
            data.splice(at..at, token.iter().copied());
        }
        6 if len > 0 => {
            // Replace a run of ASCII digits (a count or a coordinate) by a hostile number.
            let i = rng.below(len);
            if data[i].is_ascii_digit() {
                let mut b = i;
                while b < len && (data[b].is_ascii_digit() || data[b] == b'.') {
                    b += 1;
                }
                let token = TOKENS[rng.below(11)];
                data.splice(i..b, token.iter().copied());
            }
        }
        7 if len >= 8 => {
            // A little-endian word set to an extreme value (binary counts and sizes).
            let i = rng.below(len - 7);
            let v: u64 = [u64::MAX, u64::from(u32::MAX), 1 << 31, 1 << 40, 0][rng.below(5)];
            let w = 4 << rng.below(2);
            data[i..i + w].copy_from_slice(&v.to_le_bytes()[..w]);
        }
        _ => {
            // Splice the head of this input with the tail of another seed.
            let other = &seeds[rng.below(seeds.len())];
            let a = rng.below(len + 1);
            let b = rng.below(other.len() + 1);
            data.truncate(a);
            data.extend_from_slice(&other[b..]);
        }
    }
}

/// Runs `reader` on the seeds and on `cases` mutated inputs; panics (naming the input, saved to
/// a file) if the reader panicked on any.
fn fuzz(target: &str, seed: u64, cases: u64, reader: impl Fn(&[u8])) {
    let seeds = corpus(target);
    let mut rng = Rng(seed ^ 0x9e37_79b9_7f4a_7c15);
    let check = |input: &[u8], what: &str| {
        if catch_unwind(AssertUnwindSafe(|| reader(input))).is_err() {
            let dump = std::env::temp_dir().join(format!("surge-fuzz-{target}-crash.bin"));
            let _ = std::fs::write(&dump, input);
            panic!(
                "{target}: the reader panicked on {what} ({} bytes, saved to {}); add it to fuzz/corpus/{target}/",
                input.len(),
                dump.display()
            );
        }
    };
    for (n, s) in seeds.iter().enumerate() {
        check(s, &format!("seed {n}"));
    }
    for case in 0..cases {
        let mut data = seeds[rng.below(seeds.len())].clone();
        for _ in 0..1 + rng.below(4) {
            mutate(&mut rng, &mut data, &seeds);
        }
        check(&data, &format!("case {case}"));
    }
}

fn scene(bytes: &[u8]) {
    // A directory with no OBJ files in it: mesh obstacles' files are then missing (a typed error).
    let path = std::env::temp_dir().join("surge-fuzz-no-such-dir/scene.toml");
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = surge_core::parse_scene(text, &path, Some(1 << 30));
    }
}

fn ply(bytes: &[u8]) {
    let _ = surge_io::decode_ply(bytes);
}

fn obj_mesh(bytes: &[u8]) {
    let _ = surge_io::decode_obj(bytes);
}

fn obj_obstacle(bytes: &[u8]) {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = surge_core::obj::parse_obj(text);
    }
}

fn mesh_ply(bytes: &[u8]) {
    let _ = surge_io::decode_mesh_ply(bytes);
}

fn checkpoint(bytes: &[u8]) {
    let _ = surge_io::checkpoint::decode_checkpoint(bytes);
}

/// Checkpoint mutations mostly die at the checksum; this variant re-seals the mutated body with
/// a valid CRC so that the section parser sees the hostile bytes.
fn checkpoint_resealed(bytes: &[u8]) {
    if bytes.len() < 4 {
        return checkpoint(bytes);
    }
    let mut b = bytes.to_vec();
    let body = b.len() - 4;
    let crc = surge_io::checkpoint::crc32(&b[..body]);
    b[body..].copy_from_slice(&crc.to_le_bytes());
    checkpoint(&b)
}

#[test]
fn fuzz_scene_parser() {
    fuzz("scene", 1, CASES, scene);
}

#[test]
fn fuzz_particle_ply() {
    fuzz("ply", 2, CASES, ply);
}

#[test]
fn fuzz_obj_readers() {
    fuzz("obj", 3, CASES, obj_mesh);
    fuzz("obj", 4, CASES, obj_obstacle);
}

#[test]
fn fuzz_mesh_ply() {
    fuzz("mesh_ply", 5, CASES, mesh_ply);
}

#[test]
fn fuzz_checkpoint() {
    fuzz("checkpoint", 6, CASES, checkpoint);
    fuzz("checkpoint", 7, CASES, checkpoint_resealed);
}

#[test]
#[ignore = "long fuzzing run for manual use; SURGE_FUZZ_CASES sets the cases per target"]
fn fuzz_long() {
    let cases = std::env::var("SURGE_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let seed = std::env::var("SURGE_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0xf00d);
    fuzz("scene", seed, cases, scene);
    fuzz("ply", seed, cases, ply);
    fuzz("obj", seed, cases, obj_mesh);
    fuzz("obj", seed, cases, obj_obstacle);
    fuzz("mesh_ply", seed, cases, mesh_ply);
    fuzz("checkpoint", seed, cases, checkpoint);
    fuzz("checkpoint", seed, cases, checkpoint_resealed);
}

/// Writes the binary seeds (PLY, mesh PLY, checkpoint) from the encoders; run once by hand after
/// a format change: `cargo test --release -p surge-io --test fuzz -- --ignored write_binary_seeds`.
#[test]
#[ignore = "regenerates the committed binary seed files"]
fn write_binary_seeds() {
    use glam::Vec3;
    let p = [
        Vec3::new(0.1, 0.2, 0.3),
        Vec3::new(0.4, 0.5, 0.6),
        Vec3::ZERO,
    ];
    let v = [Vec3::X, Vec3::NEG_Y, Vec3::new(0.0, 0.0, -2.5)];
    let write = |target: &str, name: &str, bytes: &[u8]| {
        let dir = corpus_dir(target);
        std::fs::create_dir_all(&dir).expect("corpus dir");
        std::fs::write(dir.join(name), bytes).expect("seed");
    };
    write(
        "ply",
        "three.ply",
        &surge_io::encode_ply(&p, &v, "fuzz seed"),
    );
    write("ply", "empty.ply", &surge_io::encode_ply(&[], &[], ""));
    let mesh = surge_io::surface::Mesh {
        positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
        normals: vec![Vec3::NEG_ONE.normalize(), Vec3::X, Vec3::Y, Vec3::Z],
        triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    };
    write(
        "mesh_ply",
        "tetrahedron.ply",
        &surge_io::encode_mesh_ply(&mesh, "seed"),
    );
    write(
        "obj",
        "tetrahedron.obj",
        &surge_io::encode_obj(&mesh, "seed"),
    );
    for apic in [false, true] {
        let c = surge_io::Checkpoint {
            scene_hash: 0x1234_5678_9abc_def0,
            identity: "surge fuzz seed".into(),
            state: surge_core::SimState {
                frame: 3,
                time: 0.05,
                substeps: 12,
                max_particles: 4,
                positions: p.to_vec(),
                velocities: v.to_vec(),
                affine: if apic {
                    [p.to_vec(), v.to_vec(), p.to_vec()]
                } else {
                    Default::default()
                },
                face_velocity: [vec![1.0, -0.0], vec![2.5], vec![f32::EPSILON; 3]],
                pressure: vec![1.0 / 3.0, 0.0, -2.0],
                backend_words: if apic { vec![7, u64::MAX] } else { Vec::new() },
            },
        };
        let name = if apic { "apic.surge" } else { "flip.surge" };
        write(
            "checkpoint",
            name,
            &surge_io::checkpoint::encode_checkpoint(&c),
        );
    }
}
