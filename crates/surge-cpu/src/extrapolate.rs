//! Pass 11: extrapolate known face velocities into unknown faces near the liquid, layer by layer:
//! each unknown face with a known neighbour (±1 along each axis of its own lattice) takes the average
//! of its known neighbours. Each layer reads only the previous layer's state (Jacobi order), so the
//! result does not depend on traversal order or thread count. Faces still unknown after the last layer
//! are set to 0.

use rayon::prelude::*;
use surge_core::Grid;

use crate::field::FaceArrays;

/// Work arrays of [`extrapolate_velocity`], kept between substeps so no layer allocates.
#[derive(Clone, Debug, Default)]
pub struct ExtrapolateScratch {
    axes: [AxisScratch; 3],
}

/// The work arrays of one component.
#[derive(Clone, Debug, Default)]
struct AxisScratch {
    /// Second value array of the layer ping-pong.
    values: Vec<f32>,
    /// Validity as 0.0/1.0 of the current layer (f32 so that the inner loop is all f32 lanes).
    known: Vec<f32>,
    /// Validity of the next layer.
    next_known: Vec<f32>,
}

/// Extrapolates every component `layers` faces deep. `valid` is updated to mark the filled faces.
/// The three components are independent and run side by side.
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
    vel: &mut Vec<f32>,
    ok: &mut [u8],
    scratch: &mut AxisScratch,
) {
    let slab = fd[0] * fd[1];
    let AxisScratch {
        values,
        known,
        next_known,
    } = scratch;
    values.resize(vel.len(), 0.0);
    next_known.resize(vel.len(), 0.0);
    known.clear();
    known.extend(ok.iter().map(|&o| f32::from(o)));
    for _ in 0..layers {
        // Each layer reads (vel, known) and writes every face of (values, next_known), then
        // the pairs swap: no per-layer copy of the arrays.
        let (src_v, src_ok) = (&*vel, &*known);
        let changed = values
            .par_chunks_mut(slab)
            .zip(next_known.par_chunks_mut(slab))
            .enumerate()
            .map(|(k, (dst_v, dst_ok))| extrapolate_slab(fd, k, src_v, src_ok, dst_v, dst_ok))
            .reduce(|| false, |a, b| a || b);
        std::mem::swap(vel, values);
        std::mem::swap(known, next_known);
        if !changed {
            break;
        }
    }
    vel.par_iter_mut()
        .zip(ok.par_iter_mut())
        .zip(known.par_iter())
        .for_each(|((v, o), &known)| {
            *o = u8::from(known != 0.0);
            if known == 0.0 {
                *v = 0.0;
            }
        });
}

/// A row of the face lattice: values and validity (0.0/1.0).
#[derive(Clone, Copy)]
struct Row<'a> {
    v: &'a [f32],
    ok: &'a [f32],
}

/// One extrapolation layer over slab `k` of lattice `fd`: writes every face of the slab into
/// (`dst_v`, `dst_ok`) from the previous layer (`src_v`, `src_ok`); true if a face became known.
///
/// Row by row with the neighbours of a row as whole rows (an all-unknown row stands in for a
/// missing one), so the inner loop is branch-free and vectorises. The known neighbours are summed in
/// the order −x, +x, −y, +y, −z, +z starting from +0.0 (an unknown neighbour adds +0.0, which
/// changes no sum), the same sum as the GPU twin's.
fn extrapolate_slab(
    fd: [usize; 3],
    k: usize,
    src_v: &[f32],
    src_ok: &[f32],
    dst_v: &mut [f32],
    dst_ok: &mut [f32],
) -> bool {
    let nx = fd[0];
    let slab = nx * fd[1];
    let zeros = vec![0.0f32; nx];
    let none = Row {
        v: &zeros,
        ok: &zeros,
    };
    let row = |j: usize, k: usize| {
        let at = k * slab + j * nx;
        Row {
            v: &src_v[at..at + nx],
            ok: &src_ok[at..at + nx],
        }
    };
    let mut changed = false;
    for j in 0..fd[1] {
        let neighbours = [
            if j > 0 { row(j - 1, k) } else { none },
            if j + 1 < fd[1] { row(j + 1, k) } else { none },
            if k > 0 { row(j, k - 1) } else { none },
            if k + 1 < fd[2] { row(j, k + 1) } else { none },
        ];
        let out_v = &mut dst_v[j * nx..(j + 1) * nx];
        let out_ok = &mut dst_ok[j * nx..(j + 1) * nx];
        changed |= extrapolate_row(row(j, k), neighbours, out_v, out_ok);
    }
    changed
}

/// The new (value, validity) of a face from its own and its six neighbours' (−x, +x, −y, +y, −z,
/// +z), validity 0.0/1.0.
#[inline(always)]
fn extrapolate_face(centre: (f32, f32), nb: [(f32, f32); 6]) -> (f32, f32) {
    let mut sum = 0.0f32;
    let mut n = 0.0f32;
    for (v, ok) in nb {
        sum += if ok != 0.0 { v } else { 0.0 };
        n += ok;
    }
    if centre.1 == 0.0 && n > 0.0 {
        (sum / n, 1.0)
    } else {
        centre
    }
}

/// One row of an extrapolation layer (see [`extrapolate_slab`]); true if a face became known.
fn extrapolate_row(c: Row<'_>, nb: [Row<'_>; 4], out_v: &mut [f32], out_ok: &mut [f32]) -> bool {
    let nx = c.v.len();
    let absent = (0.0f32, 0.0f32);
    let at = |r: Row<'_>, i: usize| (r.v[i], r.ok[i]);
    let mut became = 0u32;
    for i in [0, nx - 1] {
        let left = if i > 0 { at(c, i - 1) } else { absent };
        let right = if i + 1 < nx { at(c, i + 1) } else { absent };
        let [a, b, d, e] = nb.map(|r| at(r, i));
        let (v, ok) = extrapolate_face(at(c, i), [left, right, a, b, d, e]);
        became |= u32::from(ok != c.ok[i]);
        out_v[i] = v;
        out_ok[i] = ok;
    }
    if nx > 2 {
        // Interior faces: every slice below has length m, so the loop has no bounds checks.
        let m = nx - 2;
        let (cv, cok) = (&c.v[1..=m], &c.ok[1..=m]);
        let (lv, lok) = (&c.v[..m], &c.ok[..m]);
        let (rv, rok) = (&c.v[2..], &c.ok[2..]);
        let [ym, yp, zm, zp] = nb.map(|r| (&r.v[1..=m], &r.ok[1..=m]));
        let (ov, ook) = (&mut out_v[1..=m], &mut out_ok[1..=m]);
        for i in 0..m {
            let (v, ok) = extrapolate_face(
                (cv[i], cok[i]),
                [
                    (lv[i], lok[i]),
                    (rv[i], rok[i]),
                    (ym.0[i], ym.1[i]),
                    (yp.0[i], yp.1[i]),
                    (zm.0[i], zm.1[i]),
                    (zp.0[i], zp.1[i]),
                ],
            );
            became |= u32::from(ok != cok[i]);
            ov[i] = v;
            ook[i] = ok;
        }
    }
    became != 0
}
