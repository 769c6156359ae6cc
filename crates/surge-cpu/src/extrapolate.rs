//! Pass 11: extrapolate known face velocities into unknown faces near the liquid, layer by layer:
//! each unknown face with a known neighbour (±1 along each axis of its own lattice) takes the average
//! of its known neighbours. Each layer reads only the previous layer's state (Jacobi order), so the
//! result does not depend on traversal order or thread count. Faces still unknown after the last layer
//! are set to 0.
//!
//! The work follows the faces that change, not the grid (a full sweep per layer spent most of its
//! time on liquid interior, where every face is known, and on air far from any known face, neither
//! of which any layer changes). Which faces are known is also kept as one bit per face, a row of
//! 64-bit words per x-row of a component's lattice, so that a layer's frontier (the unknown faces
//! with a known neighbour: exactly the faces the layer fills) comes from a few word operations per
//! row. Only the frontier's averages are computed, from the arrays as the previous layer left them
//! into side buffers, and written back once the whole layer is computed; words with many frontier
//! faces run the vectorised row loop, the others face by face. Around the sweeps, one pass packs
//! the validity bytes into bits and one writes the 0s, which skips known faces and unknown runs that
//! already hold +0.0. The result is bit for bit that of the full sweeps (the unit test below keeps
//! them as the reference).

use rayon::prelude::*;
use surge_core::Grid;

use crate::field::FaceArrays;
use crate::pressure::{PAR_MIN_CELLS, min_items};

/// Faces per word of the known bits: face `i` of a row is bit `i % 64` of the row's word `i / 64`.
const WORD: usize = 64;

/// Frontier faces from which a word's averages are computed for the whole word with the
/// branch-free (vectorised) row loop rather than face by face: about where the two cost the same
/// (on peer64 a threshold of 4, 8 or 16 measures alike).
const DENSE_WORD: u32 = 8;

/// Work arrays of [`extrapolate_velocity`], kept between substeps so no layer allocates.
#[derive(Clone, Debug, Default)]
pub struct ExtrapolateScratch {
    axes: [AxisScratch; 3],
}

/// The work arrays of one component.
#[derive(Clone, Debug, Default)]
struct AxisScratch {
    /// Known faces as bits, `nx.div_ceil(64)` words per x-row (row `j + k·ny` of the lattice).
    known: Vec<u64>,
    /// The current layer's frontier, by word.
    front: Vec<FrontWord>,
    /// The words of `front` with at least [`DENSE_WORD`] faces, computed as whole words.
    dense: Vec<FrontWord>,
    /// The faces of the other words of `front`, computed one by one.
    sparse: Vec<FrontFace>,
    /// New values of the dense words: [`WORD`] per word, at the faces' bit positions.
    dense_out: Vec<f32>,
    /// New values of the sparse faces.
    sparse_out: Vec<f32>,
    /// An all-unknown row's values, standing in for the missing neighbours of boundary rows.
    zero_v: Vec<f32>,
    /// An all-unknown row's validity.
    zero_ok: Vec<u8>,
    /// An all-unknown slab of known bits.
    zero_known: Vec<u64>,
}

/// The frontier faces of one word of one x-row.
#[derive(Clone, Copy, Debug)]
struct FrontWord {
    /// The row, `j + k·ny`.
    row: usize,
    /// The row's `j` and `k` (kept, as dividing them out of `row` would cost more than the word).
    jk: [u32; 2],
    /// Which word of the row.
    word: usize,
    /// The frontier faces of the word.
    bits: u64,
}

/// One frontier face computed on its own.
#[derive(Clone, Copy, Debug)]
struct FrontFace {
    /// Its index in the component's arrays.
    face: usize,
    /// Which of its neighbours (bit 0 for −x, then +x, −y, +y, −z, +z) are in the lattice.
    present: u8,
}

/// Extrapolates every component `layers` faces deep. `valid` is updated to mark the filled faces
/// (and every known face reads 1 afterwards). The three components are independent and run side by
/// side unless the grid is too small to be worth a fork-join.
pub fn extrapolate_velocity(
    grid: &Grid,
    layers: u32,
    velocity: &mut FaceArrays,
    valid: &mut [Vec<u8>; 3],
    scratch: &mut ExtrapolateScratch,
) {
    let [vu, vv, vw] = velocity;
    let [ou, ov, ow] = valid;
    let [su, sv, sw] = &mut scratch.axes;
    let fd = [0, 1, 2].map(|a| grid.face_dims(a));
    if vu.len() + vv.len() + vw.len() < PAR_MIN_CELLS {
        extrapolate_axis(fd[0], layers, vu, ou, su);
        extrapolate_axis(fd[1], layers, vv, ov, sv);
        extrapolate_axis(fd[2], layers, vw, ow, sw);
        return;
    }
    rayon::join(
        || extrapolate_axis(fd[0], layers, vu, ou, su),
        || {
            rayon::join(
                || extrapolate_axis(fd[1], layers, vv, ov, sv),
                || extrapolate_axis(fd[2], layers, vw, ow, sw),
            )
        },
    );
}

/// [`extrapolate_velocity`] for one component of lattice `fd`.
fn extrapolate_axis(
    fd: [usize; 3],
    layers: u32,
    vel: &mut [f32],
    ok: &mut [u8],
    scratch: &mut AxisScratch,
) {
    let nx = fd[0];
    let n_rows = fd[1] * fd[2];
    assert!(
        vel.len() == nx * n_rows && ok.len() == vel.len(),
        "velocity and validity arrays of {} and {} faces on a {fd:?} lattice",
        vel.len(),
        ok.len()
    );
    if vel.is_empty() {
        return;
    }
    let words = nx.div_ceil(WORD);
    let AxisScratch {
        known,
        front,
        dense,
        sparse,
        dense_out,
        sparse_out,
        zero_v,
        zero_ok,
        zero_known,
    } = scratch;
    known.resize(n_rows * words, 0);
    // The row passes over the whole lattice (packing the bits, the final zeroing) go parallel on
    // lattices worth it; the layers' work is counted in frontier faces.
    let par_rows = vel.len() >= PAR_MIN_CELLS;
    // A validity byte above 1 counts that many times in its neighbours' averages (as it always
    // has), and is written back as 1 at the end.
    let big = if par_rows {
        ok.par_chunks(nx)
            .zip(known.par_chunks_mut(words))
            .with_min_len(min_items(nx))
            .map(|(ok, bits)| pack_row(ok, bits))
            .reduce(|| false, |a, b| a | b)
    } else {
        ok.chunks(nx)
            .zip(known.chunks_mut(words))
            .fold(false, |big, (ok, bits)| big | pack_row(ok, bits))
    };
    zero_v.clear();
    zero_v.resize(nx, 0.0);
    zero_ok.clear();
    zero_ok.resize(nx, 0);
    zero_known.clear();
    zero_known.resize(fd[1] * words, 0);
    let zero = Row {
        v: zero_v,
        ok: zero_ok,
    };
    for _ in 0..layers {
        find_front(fd, known, zero_known, front);
        if front.is_empty() {
            break;
        }
        split_front(fd, front, dense, sparse);
        dense_out.resize(dense.len() * WORD, 0.0);
        sparse_out.resize(sparse.len(), 0.0);
        let (src_v, src_ok) = (&*vel, &*ok);
        let dense_word = |(f, out): (&FrontWord, &mut [f32])| {
            word_averages(fd, src_v, src_ok, zero, *f, out);
        };
        let sparse_face = |(f, out): (&FrontFace, &mut f32)| {
            *out = face_average(fd, src_v, src_ok, *f);
        };
        if sparse.len() + dense.len() * WORD >= PAR_MIN_CELLS {
            rayon::join(
                || {
                    dense
                        .par_iter()
                        .zip(dense_out.par_chunks_mut(WORD))
                        .with_min_len(min_items(WORD))
                        .for_each(dense_word);
                },
                || {
                    sparse
                        .par_iter()
                        .zip(sparse_out.par_iter_mut())
                        .with_min_len(min_items(1))
                        .for_each(sparse_face);
                },
            );
        } else {
            dense
                .iter()
                .zip(dense_out.chunks_mut(WORD))
                .for_each(dense_word);
            sparse
                .iter()
                .zip(sparse_out.iter_mut())
                .for_each(sparse_face);
        }
        // The whole layer is computed from the previous one: now its faces may be written.
        for (f, out) in dense.iter().zip(dense_out.chunks(WORD)) {
            let at = f.row * nx + f.word * WORD;
            for b in set_bits(f.bits) {
                vel[at + b] = out[b];
                ok[at + b] = 1;
            }
        }
        for (f, &v) in sparse.iter().zip(sparse_out.iter()) {
            vel[f.face] = v;
            ok[f.face] = 1;
        }
        for f in front.iter() {
            known[f.row * words + f.word] |= f.bits;
        }
    }
    let finish = |((v, ok), bits): ((&mut [f32], &mut [u8]), &[u64])| {
        finish_row(bits, big, v, ok);
    };
    if par_rows {
        vel.par_chunks_mut(nx)
            .zip(ok.par_chunks_mut(nx))
            .zip(known.par_chunks(words))
            .with_min_len(min_items(nx))
            .for_each(finish);
    } else {
        vel.chunks_mut(nx)
            .zip(ok.chunks_mut(nx))
            .zip(known.chunks(words))
            .for_each(finish);
    }
}

/// The indices of the set bits of `bits`, lowest first.
fn set_bits(mut bits: u64) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (bits != 0).then(|| {
            let b = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            b
        })
    })
}

/// The bits of the faces of word `word` of a row of `nx` faces (the last word's high bits are
/// past the row's end).
fn word_mask(nx: usize, word: usize) -> u64 {
    match nx - word * WORD {
        n if n >= WORD => u64::MAX,
        n => (1 << n) - 1,
    }
}

/// Sets the known bits of one row from its validity bytes; true if a byte is above 1.
fn pack_row(ok: &[u8], bits: &mut [u64]) -> bool {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    const HIGH: u64 = 0x8080_8080_8080_8080;
    let mut above_one = 0u64;
    for (word, bytes) in bits.iter_mut().zip(ok.chunks(WORD)) {
        *word = 0;
        let mut eights = bytes.chunks_exact(8);
        for (c, eight) in eights.by_ref().enumerate() {
            let x = u64::from_le_bytes(eight.try_into().expect("a chunk of 8 bytes"));
            // Eight bytes at once: the high bit of each byte that is not 0, then those 8 bits
            // gathered into the top byte by one multiplication (no two partial products overlap).
            let nonzero = (((x & LOW7) + LOW7) | x) & HIGH;
            let gathered = ((nonzero >> 7).wrapping_mul(0x0102_0408_1020_4080)) >> 56;
            *word |= gathered << (8 * c);
            above_one |= x & !0x0101_0101_0101_0101;
        }
        let done = bytes.len() - eights.remainder().len();
        for (i, &o) in eights.remainder().iter().enumerate() {
            *word |= u64::from(o != 0) << (done + i);
            above_one |= u64::from(o > 1);
        }
    }
    above_one != 0
}

/// The frontier of the next layer: the unknown faces with a known neighbour along x (within the
/// row, across words) or at the same x in one of the four neighbour rows. `zeros` is an all-unknown
/// slab of words, standing in for the missing neighbours of the boundary slabs.
fn find_front(fd: [usize; 3], known: &[u64], zeros: &[u64], front: &mut Vec<FrontWord>) {
    let nx = fd[0];
    let words = nx.div_ceil(WORD);
    let slab = fd[1] * words;
    front.clear();
    for k in 0..fd[2] {
        let cur = &known[k * slab..(k + 1) * slab];
        let below = if k > 0 {
            &known[(k - 1) * slab..k * slab]
        } else {
            zeros
        };
        let above = if k + 1 < fd[2] {
            &known[(k + 1) * slab..(k + 2) * slab]
        } else {
            zeros
        };
        for j in 0..fd[1] {
            for w in 0..words {
                let at = j * words + w;
                let own = cur[at];
                let mask = word_mask(nx, w);
                if own == mask {
                    continue;
                }
                let mut reach = (own << 1) | (own >> 1) | below[at] | above[at];
                if w > 0 {
                    reach |= cur[at - 1] >> (WORD - 1);
                }
                if w + 1 < words {
                    reach |= cur[at + 1] << (WORD - 1);
                }
                if j > 0 {
                    reach |= cur[at - words];
                }
                if j + 1 < fd[1] {
                    reach |= cur[at + words];
                }
                let bits = reach & !own & mask;
                if bits != 0 {
                    front.push(FrontWord {
                        row: j + k * fd[1],
                        jk: [j as u32, k as u32],
                        word: w,
                        bits,
                    });
                }
            }
        }
    }
}

/// After the last layer: 0 into the faces still unknown, 1 into the validity of known ones where a
/// byte may be above 1 (`big`).
fn finish_row(bits: &[u64], big: bool, v: &mut [f32], ok: &mut [u8]) {
    let nx = v.len();
    for (w, &known) in bits.iter().enumerate() {
        let lo = w * WORD;
        // Run by run of unknown faces; a run that already holds +0.0 everywhere (as air away from
        // the liquid usually does) is only read, not written.
        let mut unknown = !known & word_mask(nx, w);
        while unknown != 0 {
            let start = unknown.trailing_zeros() as usize;
            let end = start + (!(unknown >> start)).trailing_zeros() as usize;
            let run = &mut v[lo + start..lo + end];
            if run.iter().fold(0, |any, x| any | x.to_bits()) != 0 {
                run.fill(0.0);
            }
            unknown = if end < WORD {
                unknown & (u64::MAX << end)
            } else {
                0
            };
        }
    }
    if big {
        for o in ok {
            *o = u8::from(*o != 0);
        }
    }
}

/// A row of the face lattice: values and validity.
#[derive(Clone, Copy)]
struct Row<'a> {
    v: &'a [f32],
    ok: &'a [u8],
}

impl<'a> Row<'a> {
    /// Faces `from..from + len`.
    fn part(self, from: usize, len: usize) -> Self {
        Self {
            v: &self.v[from..from + len],
            ok: &self.ok[from..from + len],
        }
    }
}

/// Sorts the frontier words into those computed whole (`dense`) and the faces of the others
/// (`sparse`). The sparse faces then run as one flat loop: with no per-word loop exits to
/// mispredict, the loads of successive faces can overlap.
fn split_front(
    fd: [usize; 3],
    front: &[FrontWord],
    dense: &mut Vec<FrontWord>,
    sparse: &mut Vec<FrontFace>,
) {
    let nx = fd[0];
    dense.clear();
    sparse.clear();
    for f in front {
        if f.bits.count_ones() >= DENSE_WORD {
            dense.push(*f);
            continue;
        }
        let [j, k] = f.jk.map(|x| x as usize);
        let rows = u8::from(j > 0) << 2
            | u8::from(j + 1 < fd[1]) << 3
            | u8::from(k > 0) << 4
            | u8::from(k + 1 < fd[2]) << 5;
        let lo = f.word * WORD;
        for b in set_bits(f.bits) {
            let i = lo + b;
            sparse.push(FrontFace {
                face: f.row * nx + i,
                present: rows | u8::from(i > 0) | u8::from(i + 1 < nx) << 1,
            });
        }
    }
}

/// [`average`] of a sparse frontier face, from the previous layer's `src_v`/`src_ok`.
#[inline(always)]
fn face_average(fd: [usize; 3], src_v: &[f32], src_ok: &[u8], f: FrontFace) -> f32 {
    let (sx, sy) = (fd[0], fd[0] * fd[1]);
    // A missing neighbour loads the face itself (always in bounds) and reads as unknown.
    let at = |side: u8, g: usize| {
        let present = f.present & (1 << side) != 0;
        let g = if present { g } else { f.face };
        let (v, ok) = (src_v[g], src_ok[g]);
        if present { (v, ok) } else { (0.0, 0) }
    };
    let g = f.face;
    average([
        at(0, g.wrapping_sub(1)),
        at(1, g + 1),
        at(2, g.wrapping_sub(sx)),
        at(3, g + sx),
        at(4, g.wrapping_sub(sy)),
        at(5, g + sy),
    ])
}

/// The averages of the faces of the dense frontier word `f`, from the previous layer's
/// `src_v`/`src_ok`, into `out` at their bit positions.
fn word_averages(
    fd: [usize; 3],
    src_v: &[f32],
    src_ok: &[u8],
    zero: Row<'_>,
    f: FrontWord,
    out: &mut [f32],
) {
    let nx = fd[0];
    let [j, k] = f.jk.map(|x| x as usize);
    let row = |present: bool, r: usize| {
        if present {
            Row {
                v: &src_v[r * nx..(r + 1) * nx],
                ok: &src_ok[r * nx..(r + 1) * nx],
            }
        } else {
            zero
        }
    };
    let neighbours = [
        row(j > 0, f.row.wrapping_sub(1)),
        row(j + 1 < fd[1], f.row + 1),
        row(k > 0, f.row.wrapping_sub(fd[1])),
        row(k + 1 < fd[2], f.row + fd[1]),
    ];
    let lo = f.word * WORD;
    row_averages(row(true, f.row), neighbours, lo..(lo + WORD).min(nx), out);
}

/// The average of the known neighbours (−x, +x, −y, +y, −z, +z) of a face, NaN or infinite if none.
///
/// The known neighbours are summed in this order starting from +0.0 (an unknown neighbour adds
/// +0.0, which changes no sum), the same sum as the GPU twin's. Their count is the sum of their
/// validity bytes, an integer that f32 holds exactly, so the same divisor as summing the bytes as
/// f32.
#[inline(always)]
fn average(nb: [(f32, u8); 6]) -> f32 {
    let mut sum = 0.0f32;
    let mut n = 0u16;
    for (v, ok) in nb {
        sum += if ok != 0 { v } else { 0.0 };
        n += u16::from(ok);
    }
    sum / f32::from(n)
}

/// [`average`] of the faces `seg` of row `c` into `out` (from index 0), with the neighbours of the
/// row (−y, +y, −z, +z) as whole rows (an all-unknown row stands in for a missing one), so that
/// the loop over the faces with both x-neighbours in the row is branch-free and vectorises.
fn row_averages(c: Row<'_>, nb: [Row<'_>; 4], seg: std::ops::Range<usize>, out: &mut [f32]) {
    let nx = c.v.len();
    let [ym, yp, zm, zp] = nb;
    let at = |r: Row<'_>, i: usize| (r.v[i], r.ok[i]);
    let absent = (0.0f32, 0u8);
    let lo = seg.start.max(1);
    let hi = seg.end.min(nx - 1).max(lo);
    // The row's end faces, which miss an x-neighbour.
    for i in (seg.start..lo).chain(hi..seg.end) {
        out[i - seg.start] = average([
            if i > 0 { at(c, i - 1) } else { absent },
            if i + 1 < nx { at(c, i + 1) } else { absent },
            at(ym, i),
            at(yp, i),
            at(zm, i),
            at(zp, i),
        ]);
    }
    if hi == lo {
        return;
    }
    // Every slice below has length hi − lo, so the loop has no bounds checks.
    let m = hi - lo;
    let (l, r) = (c.part(lo - 1, m), c.part(lo + 1, m));
    let [ym, yp, zm, zp] = [ym, yp, zm, zp].map(|nb| nb.part(lo, m));
    let out = &mut out[lo - seg.start..hi - seg.start];
    for (i, out) in out.iter_mut().enumerate() {
        *out = average([
            (l.v[i], l.ok[i]),
            (r.v[i], r.ok[i]),
            (ym.v[i], ym.ok[i]),
            (yp.v[i], yp.ok[i]),
            (zm.v[i], zm.ok[i]),
            (zp.v[i], zp.ok[i]),
        ]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The algorithm written plainly, as it was before the band-limited version: validity as f32,
    /// one full Jacobi sweep over every face per layer, then 0 into the faces still unknown.
    fn reference(fd: [usize; 3], layers: u32, vel: &mut [f32], ok: &mut [u8]) {
        let index = |i: usize, j: usize, k: usize| i + fd[0] * (j + fd[1] * k);
        let mut v = vel.to_vec();
        let mut known: Vec<f32> = ok.iter().map(|&o| f32::from(o)).collect();
        for _ in 0..layers {
            let (mut next_v, mut next_known) = (v.clone(), known.clone());
            for k in 0..fd[2] {
                for j in 0..fd[1] {
                    for i in 0..fd[0] {
                        let f = index(i, j, k);
                        let at = |g: Option<usize>| g.map_or((0.0, 0.0), |g| (v[g], known[g]));
                        let neighbours = [
                            (i > 0).then(|| index(i - 1, j, k)),
                            (i + 1 < fd[0]).then(|| index(i + 1, j, k)),
                            (j > 0).then(|| index(i, j - 1, k)),
                            (j + 1 < fd[1]).then(|| index(i, j + 1, k)),
                            (k > 0).then(|| index(i, j, k - 1)),
                            (k + 1 < fd[2]).then(|| index(i, j, k + 1)),
                        ];
                        let (mut sum, mut n) = (0.0f32, 0.0f32);
                        for (value, valid) in neighbours.map(at) {
                            sum += if valid != 0.0 { value } else { 0.0 };
                            n += valid;
                        }
                        if known[f] == 0.0 && n > 0.0 {
                            next_v[f] = sum / n;
                            next_known[f] = 1.0;
                        }
                    }
                }
            }
            (v, known) = (next_v, next_known);
        }
        for ((out_v, out_ok), (v, known)) in vel.iter_mut().zip(ok).zip(v.into_iter().zip(known)) {
            *out_ok = u8::from(known != 0.0);
            *out_v = if known != 0.0 { v } else { 0.0 };
        }
    }

    /// splitmix64, so the test needs no random-number crate.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }

        /// True with probability `p`.
        fn chance(&mut self, p: f64) -> bool {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64 > 1.0 - p
        }

        /// A velocity, now and then one of the values whose bits an average treats specially.
        fn value(&mut self) -> f32 {
            match self.next() % 64 {
                0 => -0.0,
                1 => 0.0,
                2 => f32::INFINITY,
                3 => f32::MIN_POSITIVE / 4.0,
                _ => ((self.next() >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 20.0,
            }
        }
    }

    /// How the known faces of a test input are laid out.
    #[derive(Clone, Copy, Debug)]
    enum Layout {
        /// Each face known with this probability, validity 1.
        Random(f64),
        /// As `Random`, with some validity bytes of 2 and 255.
        RandomBytes(f64),
        /// A liquid block (x below a third, y below a half) all known, a known droplet in the air,
        /// and garbage values in the unknown faces.
        DamBreak,
        /// As `DamBreak` with the unknown faces at +0.0 (as P2G leaves them) but for a few -0.0.
        DamBreakZeroAir,
    }

    fn input(grid: &Grid, layout: Layout, rng: &mut Rng) -> (FaceArrays, [Vec<u8>; 3]) {
        let mut vel: FaceArrays = [0, 1, 2].map(|a| vec![0.0; grid.face_count(a)]);
        let mut ok = [0, 1, 2].map(|a| vec![0u8; grid.face_count(a)]);
        for axis in 0..3 {
            let fd = grid.face_dims(axis);
            for (f, (v, o)) in vel[axis].iter_mut().zip(&mut ok[axis]).enumerate() {
                let (i, j, k) = (f % fd[0], f / fd[0] % fd[1], f / (fd[0] * fd[1]));
                let zero_air = matches!(layout, Layout::DamBreakZeroAir);
                *o = match layout {
                    Layout::Random(p) => u8::from(rng.chance(p)),
                    Layout::RandomBytes(p) => match (rng.chance(p), rng.next() % 4) {
                        (false, _) => 0,
                        (true, 0) => 2,
                        (true, 1) => 255,
                        (true, _) => 1,
                    },
                    Layout::DamBreak | Layout::DamBreakZeroAir => {
                        let block = 3 * i < fd[0] && 2 * j < fd[1];
                        let drop = [i, j, k]
                            .iter()
                            .zip([3 * fd[0] / 4, 3 * fd[1] / 4, fd[2] / 2])
                            .all(|(&x, c)| x.abs_diff(c) <= 1);
                        u8::from(block || drop)
                    }
                };
                *v = match (zero_air && *o == 0, rng.chance(0.01)) {
                    (true, false) => 0.0,
                    (true, true) => -0.0,
                    (false, _) => rng.value(),
                };
            }
        }
        (vel, ok)
    }

    /// The band-limited extrapolation gives the plain algorithm's velocities and validity bit for
    /// bit, on awkward sizes, several depths (0, past convergence) and one and two threads; one
    /// scratch serves every call, of whatever size, as in a simulation.
    #[test]
    fn matches_the_plain_jacobi_sweeps_bit_for_bit() {
        let cases = [
            ([7, 5, 3], Layout::Random(0.1)),
            ([13, 1, 9], Layout::Random(0.05)),
            ([1, 1, 1], Layout::Random(0.5)),
            // One row per component, which only its own changes can queue again.
            ([13, 1, 1], Layout::DamBreak),
            ([40, 1, 1], Layout::Random(0.1)),
            ([31, 2, 1], Layout::Random(0.15)),
            // Rows of more than one word of known bits, and of exactly one.
            ([64, 3, 2], Layout::Random(0.05)),
            ([63, 2, 3], Layout::Random(0.05)),
            ([127, 1, 1], Layout::Random(0.02)),
            ([130, 3, 2], Layout::DamBreak),
            ([1, 6, 2], Layout::Random(0.2)),
            ([2, 3, 1], Layout::RandomBytes(0.3)),
            ([9, 8, 7], Layout::RandomBytes(0.02)),
            ([20, 9, 9], Layout::DamBreak),
            ([7, 5, 3], Layout::DamBreak),
            // Big enough for the parallel row passes (per component), and with sparse known faces
            // for a first layer of more faces than one task takes.
            ([48, 24, 24], Layout::Random(0.03)),
            ([40, 24, 20], Layout::DamBreak),
            ([40, 24, 20], Layout::DamBreakZeroAir),
            ([130, 3, 2], Layout::DamBreakZeroAir),
        ];
        let mut rng = Rng(7);
        let mut scratch = ExtrapolateScratch::default();
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a local thread pool");
            for (dims, layout) in cases {
                let grid = Grid::new(dims, 0.1);
                let (vel, ok) = input(&grid, layout, &mut rng);
                for layers in [0, 1, 3, 7, 40] {
                    let (mut got_v, mut got_ok) = (vel.clone(), ok.clone());
                    pool.install(|| {
                        extrapolate_velocity(&grid, layers, &mut got_v, &mut got_ok, &mut scratch);
                    });
                    for axis in 0..3 {
                        let (mut want_v, mut want_ok) = (vel[axis].clone(), ok[axis].clone());
                        reference(grid.face_dims(axis), layers, &mut want_v, &mut want_ok);
                        let case = format!(
                            "{dims:?} {layout:?}, {layers} layers, {threads} threads, axis {axis}"
                        );
                        assert_eq!(got_ok[axis], want_ok, "validity of {case}");
                        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        assert_eq!(bits(&got_v[axis]), bits(&want_v), "velocity of {case}");
                    }
                }
            }
        }
    }
}
