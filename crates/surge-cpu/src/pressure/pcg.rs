//! Conjugate gradient preconditioned by modified incomplete Cholesky, MIC(0) (Bridson 2015, §5.4).
//!
//! The algorithm is Bridson's PCG with his MIC(0) preconditioner (tuning constant τ = 0.97, safety
//! constant σ = 0.25) and its application by two triangular solves, all in `f64`. The matrix-vector
//! product, the vector updates and the dot products run in parallel over chunks of rows. Building
//! the factor and the triangular solves walk the cells in an elimination order, each cell needing
//! the results of its neighbours before it; they run on two threads where the system is large
//! enough, by the ordering below.
//!
//! # Elimination order: two blocks and a separator
//!
//! In lexicographic order (Bridson's) every cell waits for its −x, −y, −z neighbours, so the whole
//! sweep is one sequential chain. A system with enough work (see [`mic0_separator`]) is instead
//! factored in a nested-dissection order of depth one: a separator z-slab `s` splits the grid into
//! a lower block (slabs below `s`) and an upper block (slabs above); the lower block comes first,
//! in lexicographic order; then the upper block with its slabs taken from the top down (rows and
//! cells within a slab still ascending); the separator last. No cell of one block neighbours a
//! cell of the other, so the two blocks are factored and swept independently, in parallel, and only
//! the separator slab (one of 62 on the peer128 grid) runs alone: after the blocks in the factor
//! and the forward sweep, before them in the backward sweep.
//!
//! This is still MIC(0) of the whole matrix: no coupling is dropped, only the order in which the
//! incomplete factorisation eliminates cells (and so which fill it drops and compensates) changes.
//! Both blocks run towards the separator so that, as in lexicographic order, every cell has three
//! neighbours after it (in the upper block +x̂, +ŷ, −ẑ), and the fill MIC(0) drops is of the same
//! kind; on a 1-D chain along z it is still exact Cholesky. Measured on three peer128 dam-break
//! pressure systems (126×62×62, 61–67k unknowns, tolerance 1e-5 from p = 0), lexicographic order
//! takes 34, 22 and 19 iterations and this order 35, 22 and 22; the same split with the upper block
//! in lexicographic order (four neighbours after its first slab's cells) took 42, 27 and 23, and
//! block-Jacobi (the couplings between two blocks dropped, no separator) 47, 38 and 34. A third or
//! fourth block cannot run towards both of its separators: four blocks alternating in direction
//! took 51, 33 and 33, so the preconditioner stops at two threads.
//!
//! The separator depends on the system only, and so do the factor and every sum: each part of
//! `z·r` is summed in the order of its sweep and the three added in a fixed order, so results are
//! bit-identical whatever the rayon thread count. A system left whole runs exactly the
//! lexicographic MIC(0).
//!
//! Stopping: the recursive residual `r` drifts from `b − A·p` in floating point, so when it passes
//! `‖r‖∞ ≤ tol·‖b‖∞` the true residual is computed; only if that passes too does the solve stop,
//! else CG restarts from the true residual.
//!
//! A closed region that is entirely fluid has no Dirichlet row and is singular (the constant is in
//! the null space, and b must have zero mean for a solution to exist). When no row of the whole
//! system has a Dirichlet contribution, the mean is projected out of `b` (the compatible part is
//! what is solved, and the residual is reported against it), of every preconditioned residual (so
//! the search directions stay in the range of A) and of the final iterate. A mixed system, with
//! some closed regions and some open ones, is not detected: its closed regions converge only if
//! their part of `b` is compatible (as a divergence of velocities that are zero on solid walls is).

use rayon::prelude::*;

use super::{
    Layout, PoissonSystem, SolveParams, SolveReport, SolverWorkspace, begin, copy_spans, dot_slice,
    dot_spans, max_abs_slice, nan_max, par_zero, residual, row_stencil, sum_spans,
};

/// MIC(0) tuning constant τ (Bridson 2015, §5.4: 0.97 works well in practice).
const TAU: f64 = 0.97;
/// MIC(0) safety constant σ: a pivot below `σ·diag` is replaced by `diag` (Bridson 2015, §5.4).
const SIGMA: f64 = 0.25;

// The MIC(0) factor in the form the triangular solves use.
//
// Bridson (2015, §5.4) stores `precon_c = 1/√e_c` and applies `M⁻¹ = (Lᵀ)⁻¹L⁻¹` with
// `L = F·D⁻¹ + D`, `D = diag(√e)`, F the strictly lower part of A (entries −coupling). Only squares
// of `precon` ever enter, so this keeps `ip_c = 1/e_c` instead and substitutes `ŷ = D⁻¹y` (y his
// intermediate vector):
//
//     forward:  ŷ_c = ip_c·(r_c + Σ_{n<c} A_nc·ŷ_n)
//     backward: z_c = ŷ_c + ip_c·Σ_{n>c} A_cn·z_n
//
// (A_nc the couplings, ≥ 0; n < c: n comes before c in the elimination order). That is the same operator, `M = L·Lᵀ = (E + F)·E⁻¹·(E + Fᵀ)` with
// `E = D² = diag(e)`, without a square root or a `precon` multiply on the serial chain along x,
// which is left with one multiply and one add per cell (the coefficient `ip_c·A` is formed off the
// chain).
//
// `ip` stays `f64` so that M is exactly the MIC(0) factor (on a 1-D chain it is exact Cholesky and
// PCG takes one iteration); the couplings are read from the system's `f32` arrays.

/// Least sweep work, in span cells, of each of the two MIC(0) blocks: a system with less than twice
/// this is factored whole. See [`mic0_separator`].
const BLOCK_WORK: usize = super::PAR_MIN_CELLS;

/// Fewest z-slabs in a MIC(0) block. See [`mic0_separator`].
const MIN_BLOCK_SLABS: usize = 8;

/// The fixed decomposition of the MIC(0) ordering, from the system alone: the separator slab `s`
/// that splits the system into two blocks, or `None` to factor it whole.
///
/// `s` is the slab in which the running count of span cells (what the sweeps walk) reaches half
/// the total, so the blocks hold the same work to within one slab wherever along z the liquid is:
/// a dam break spanning z is cut in the middle, liquid pooled at one end of z in the middle of the
/// pool. The system is split when each block would have at least [`BLOCK_WORK`] span cells (a
/// fork-join costs as much as a sweep over ~10⁴ cells) and [`MIN_BLOCK_SLABS`] slabs, so the
/// separator, which runs alone, stays a small part of the sweep; liquid confined to a few slabs
/// (a thin sheet across x–y) stays whole.
fn mic0_separator(layout: &Layout) -> Option<usize> {
    let st = layout.strides;
    let slab_work = |k: usize| -> usize {
        layout.spans[k * st.ny..(k + 1) * st.ny]
            .iter()
            .map(|&(a, e)| e - a)
            .sum()
    };
    let work: usize = layout.spans.iter().map(|&(a, e)| e - a).sum();
    if work < 2 * BLOCK_WORK {
        return None;
    }
    let mut acc = 0;
    let s = (0..st.nz).find(|&k| {
        acc += slab_work(k);
        2 * acc >= work
    })?;
    let below = acc - slab_work(s);
    let above = work - acc;
    (s >= MIN_BLOCK_SLABS
        && st.nz - 1 - s >= MIN_BLOCK_SLABS
        && below >= BLOCK_WORK
        && above >= BLOCK_WORK)
        .then_some(s)
}

/// Builds the MIC(0) factor (Bridson 2015, §5.4) in the ordering of the module docs, the two
/// blocks in parallel and then the separator:
///
/// ```text
/// e_c = A_cc − Σ_{n before c} A_nc·ip_n·(A_nc + τ·Σ_{m after n, m ≠ c} A_nm)
/// ```
///
/// (Bridson's `(A_nc·precon_n)² + τ·A_nc·(…)·precon_n²`), with `e_c` replaced by `A_cc` when it
/// falls below `σ·A_cc`; `ip_c = 1/e_c`. Entries of `ip` outside the spans must be finite (they are
/// read as neighbours, times a zero coupling).
fn build_mic0(system: &PoissonSystem, layout: &Layout, sep: Option<usize>, ip: &mut [f64]) {
    let st = layout.strides;
    let Some(s) = sep else {
        build_block::<false>(system, layout, 0, st.nz, ip);
        return;
    };
    let (lower, rest) = ip.split_at_mut(s * st.nxy);
    let (mid, upper) = rest.split_at_mut(st.nxy);
    rayon::join(
        || build_block::<false>(system, layout, 0, s, lower),
        || build_block::<true>(system, layout, s + 1, st.nz, upper),
    );
    build_separator(system, layout, s, lower, mid, upper);
}

/// [`build_mic0`] on the block of slabs `k0..k1`, `ip` its part of the factor (cell `c` at
/// `c − k0·nx·ny`), in lexicographic order, or with the slabs taken from the top down when
/// `MIRROR` (the block above the separator).
///
/// The cells before a block cell are its −x̂, −ŷ neighbours and its ẑ neighbour on the side the
/// block starts from (−ẑ, or +ẑ when `MIRROR`), when in the block; the cells after it, its +x̂,
/// +ŷ neighbours and its other ẑ neighbour (in the block or the separator).
fn build_block<const MIRROR: bool>(
    system: &PoissonSystem,
    layout: &Layout,
    k0: usize,
    k1: usize,
    ip: &mut [f64],
) {
    let st = layout.strides;
    let (nx, ny, nxy) = (st.nx, st.ny, st.nxy);
    let base = k0 * nxy;
    let (dg, ax, ay, az) = (&system.diag, &system.plus_x, &system.plus_y, &system.plus_z);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    // The coupling of cell n (in slab kn) to its ẑ neighbour after it (0 at the domain face).
    let z_after = |n: usize, kn: usize| {
        if !MIRROR {
            f(az, n)
        } else if kn > 0 {
            f(az, n - nxy)
        } else {
            0.0
        }
    };
    for kk in 0..k1 - k0 {
        let k = if MIRROR { k1 - 1 - kk } else { k0 + kk };
        // Whether the ẑ neighbour before a cell of this slab is in the block.
        let z_before = kk > 0;
        for row in k * ny..(k + 1) * ny {
            let (a, e) = layout.spans[row];
            if a == e {
                continue;
            }
            let j = row % ny;
            // The cell before the span is not an unknown (or lies outside the grid): ip = 0 there.
            let mut prev_ip = 0.0;
            for i in a..e {
                let c = row * nx + i;
                let l = c - base;
                let d = f(dg, c);
                if d == 0.0 {
                    ip[l] = 0.0;
                    prev_ip = 0.0;
                    continue;
                }
                let mut off = 0.0;
                if j > 0 {
                    let n = c - nx;
                    let w = f(ay, n);
                    off += w * ip[l - nx] * (w + TAU * (f(ax, n) + z_after(n, k)));
                }
                if z_before {
                    let (n, w, ipn) = if MIRROR {
                        (c + nxy, f(az, c), ip[l + nxy])
                    } else {
                        (c - nxy, f(az, c - nxy), ip[l - nxy])
                    };
                    off += w * ipn * (w + TAU * (f(ax, n) + f(ay, n)));
                }
                if i > 0 {
                    let n = c - 1;
                    let w = f(ax, n);
                    off += w * prev_ip * (w + TAU * (f(ay, n) + z_after(n, k)));
                }
                let mut piv = d - off;
                if piv.is_nan() || piv < SIGMA * d {
                    piv = d;
                }
                prev_ip = 1.0 / piv;
                ip[l] = prev_ip;
            }
        }
    }
}

/// [`build_mic0`] on the separator slab `s`, `ip` its part of the factor, `lower` and `upper` the
/// factor of the blocks below (slabs `..s`) and above (slabs `s + 1..`). The cells before a
/// separator cell are its −x̂, −ŷ neighbours and both ẑ neighbours (the last slab of each block);
/// the cells after it, its +x̂, +ŷ neighbours.
fn build_separator(
    system: &PoissonSystem,
    layout: &Layout,
    s: usize,
    lower: &[f64],
    ip: &mut [f64],
    upper: &[f64],
) {
    let st = layout.strides;
    let (nx, ny, nxy) = (st.nx, st.ny, st.nxy);
    let base = s * nxy;
    let below = &lower[lower.len() - nxy..];
    let (dg, ax, ay, az) = (&system.diag, &system.plus_x, &system.plus_y, &system.plus_z);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    for row in s * ny..(s + 1) * ny {
        let (a, e) = layout.spans[row];
        if a == e {
            continue;
        }
        let j = row % ny;
        let mut prev_ip = 0.0;
        for i in a..e {
            let c = row * nx + i;
            let l = c - base;
            let d = f(dg, c);
            if d == 0.0 {
                ip[l] = 0.0;
                prev_ip = 0.0;
                continue;
            }
            let mut off = 0.0;
            if j > 0 {
                let n = c - nx;
                let w = f(ay, n);
                off += w * ip[l - nx] * (w + TAU * f(ax, n));
            }
            // Below and above: both blocks end next to the separator, so the cells after n are
            // its +x̂, +ŷ neighbours and c.
            let n = c - nxy;
            let w = f(az, n);
            off += w * below[l] * (w + TAU * (f(ax, n) + f(ay, n)));
            let n = c + nxy;
            let w = f(az, c);
            off += w * upper[l] * (w + TAU * (f(ax, n) + f(ay, n)));
            if i > 0 {
                let n = c - 1;
                let w = f(ax, n);
                off += w * prev_ip * (w + TAU * f(ay, n));
            }
            let mut piv = d - off;
            if piv.is_nan() || piv < SIGMA * d {
                piv = d;
            }
            prev_ip = 1.0 / piv;
            ip[l] = prev_ip;
        }
    }
}

/// `z = M⁻¹·r` with M the MIC(0) preconditioner in the ordering of the module docs (Bridson 2015,
/// §5.4, in the form described above): forward sweep (ŷ) over the two blocks in parallel, then
/// the separator; backward sweep over the separator, then the two blocks in parallel. Returns
/// `z·r`, each part summed in the order of its backward sweep and the parts added in a fixed
/// order (lower block, upper block, separator). Entries of `z` outside the spans must be 0.
fn apply_mic0(
    system: &PoissonSystem,
    layout: &Layout,
    sep: Option<usize>,
    ip: &[f64],
    r: &[f64],
    z: &mut [f64],
) -> f64 {
    let st = layout.strides;
    let Some(s) = sep else {
        forward_block::<false>(system, layout, 0, st.nz, ip, r, z);
        return backward_block::<false>(system, layout, 0, st.nz, ip, r, &[], z);
    };
    let (lower, rest) = z.split_at_mut(s * st.nxy);
    let (mid, upper) = rest.split_at_mut(st.nxy);
    rayon::join(
        || forward_block::<false>(system, layout, 0, s, ip, r, lower),
        || forward_block::<true>(system, layout, s + 1, st.nz, ip, r, upper),
    );
    forward_separator(system, layout, s, ip, r, lower, mid, upper);
    let rho_s = backward_separator(system, layout, s, ip, r, mid);
    let (rho_l, rho_u) = rayon::join(
        || backward_block::<false>(system, layout, 0, s, ip, r, mid, lower),
        || backward_block::<true>(system, layout, s + 1, st.nz, ip, r, mid, upper),
    );
    (rho_l + rho_u) + rho_s
}

/// Forward sweep of [`apply_mic0`] on the block of slabs `k0..k1` in the order of
/// [`build_block`], `z` its part of the vector (cell `c` at `c − k0·nx·ny`).
///
/// Rows whose ẑ neighbour before them is in the block run over equal-length sub-slices split off
/// the vector being written, so the compiler drops the bounds checks; as in [`row_stencil`], the
/// flat neighbours need no grid check there because couplings across a domain face are 0. The
/// block's first slab in its order takes a checked path, and so does the upper block's bottom slab
/// (its first row has no row below it in the block's part of z); [`backward_block`] likewise for
/// the last slab and the upper block's top slab.
fn forward_block<const MIRROR: bool>(
    system: &PoissonSystem,
    layout: &Layout,
    k0: usize,
    k1: usize,
    ip: &[f64],
    r: &[f64],
    z: &mut [f64],
) {
    let st = layout.strides;
    let (nx, ny, nxy) = (st.nx, st.ny, st.nxy);
    let base = k0 * nxy;
    let (ax, ay, az) = (&system.plus_x, &system.plus_y, &system.plus_z);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    for kk in 0..k1 - k0 {
        let k = if MIRROR { k1 - 1 - kk } else { k0 + kk };
        let interior = kk > 0 && (!MIRROR || k > k0);
        for row in k * ny..(k + 1) * ny {
            let (a, e) = layout.spans[row];
            if a == e {
                continue;
            }
            let j = row % ny;
            let (s0, len) = (row * nx + a, e - a);
            let l0 = s0 - base;
            let (done, rest) = z.split_at_mut(l0);
            let (cur, later) = rest.split_at_mut(len);
            let (rr, ipr) = (&r[s0..s0 + len], &ip[s0..s0 + len]);
            // ŷ of the cell before the span: 0 (not an unknown, or outside the grid).
            let mut prev = 0.0;
            if interior {
                let wx = &ax[s0 - 1..s0 - 1 + len];
                let (wy, yy) = (&ay[s0 - nx..s0 - nx + len], &done[l0 - nx..l0 - nx + len]);
                // The ẑ neighbour before: +ẑ, `later` starting at cell s0 + len, or −ẑ.
                let (wz, yz) = if MIRROR {
                    (&az[s0..s0 + len], &later[nxy - len..nxy])
                } else {
                    (
                        &az[s0 - nxy..s0 - nxy + len],
                        &done[l0 - nxy..l0 - nxy + len],
                    )
                };
                for t in 0..len {
                    let p = ipr[t];
                    let off = rr[t] + f64::from(wy[t]) * yy[t] + f64::from(wz[t]) * yz[t];
                    prev = p * off + (p * f64::from(wx[t])) * prev;
                    cur[t] = prev;
                }
            } else {
                for t in 0..len {
                    let c = s0 + t;
                    let p = ipr[t];
                    let mut off = rr[t];
                    if j > 0 {
                        off += f(ay, c - nx) * done[l0 + t - nx];
                    }
                    if kk > 0 {
                        off += if MIRROR {
                            f(az, c) * later[nxy - len + t]
                        } else {
                            f(az, c - nxy) * done[l0 + t - nxy]
                        };
                    }
                    let wx = if a + t > 0 { f(ax, c - 1) } else { 0.0 };
                    prev = p * off + (p * wx) * prev;
                    cur[t] = prev;
                }
            }
        }
    }
}

/// Backward sweep of [`apply_mic0`] on the block of slabs `k0..k1` (see [`forward_block`]),
/// `sep` the separator slab, already swept (read by the block's last slab in its order; empty
/// when the block is the whole grid). Returns the block's part of `z·r`.
#[allow(
    clippy::too_many_arguments,
    reason = "the vectors of one sweep and the split borrows of z"
)]
fn backward_block<const MIRROR: bool>(
    system: &PoissonSystem,
    layout: &Layout,
    k0: usize,
    k1: usize,
    ip: &[f64],
    r: &[f64],
    sep: &[f64],
    z: &mut [f64],
) -> f64 {
    let st = layout.strides;
    let (nx, ny, nxy) = (st.nx, st.ny, st.nxy);
    let base = k0 * nxy;
    let (ax, ay, az) = (&system.plus_x, &system.plus_y, &system.plus_z);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    let mut rho = 0.0;
    for kk in (0..k1 - k0).rev() {
        let k = if MIRROR { k1 - 1 - kk } else { k0 + kk };
        // Whether the ẑ neighbour after a cell of this slab is in the block (else it is in the
        // separator, or outside the grid when the block is the whole grid).
        let z_in = kk + 1 < k1 - k0;
        let interior = z_in && (!MIRROR || k + 1 < k1);
        for row in (k * ny..(k + 1) * ny).rev() {
            let (a, e) = layout.spans[row];
            if a == e {
                continue;
            }
            let j = row % ny;
            let (s0, len) = (row * nx + a, e - a);
            let l0 = s0 - base;
            let (done_below, rest) = z.split_at_mut(l0);
            let (cur, later) = rest.split_at_mut(len);
            let (rr, ipr, wx) = (&r[s0..s0 + len], &ip[s0..s0 + len], &ax[s0..s0 + len]);
            // z of the cell after the span: 0 (not an unknown, or outside the grid; then plus_x is
            // 0).
            let mut next = 0.0;
            // `later` starts at cell s0 + len: the +ŷ neighbour of cell s0 + t sits at
            // nx − len + t.
            if interior {
                let (wy, zy) = (&ay[s0..s0 + len], &later[nx - len..nx]);
                // The ẑ neighbour after: −ẑ, or +ẑ.
                let (wz, zz) = if MIRROR {
                    (
                        &az[s0 - nxy..s0 - nxy + len],
                        &done_below[l0 - nxy..l0 - nxy + len],
                    )
                } else {
                    (&az[s0..s0 + len], &later[nxy - len..nxy])
                };
                for t in (0..len).rev() {
                    let p = ipr[t];
                    let off = f64::from(wy[t]) * zy[t] + f64::from(wz[t]) * zz[t];
                    next = (cur[t] + p * off) + (p * f64::from(wx[t])) * next;
                    cur[t] = next;
                    rho += next * rr[t];
                }
            } else {
                for t in (0..len).rev() {
                    let c = s0 + t;
                    let p = ipr[t];
                    let mut off = 0.0;
                    if j + 1 < ny {
                        off += f(ay, c) * later[nx - len + t];
                    }
                    // The separator holds the ẑ neighbours of this slab at the same offset.
                    if MIRROR {
                        let w = f(az, c - nxy);
                        off += w * if z_in {
                            done_below[l0 + t - nxy]
                        } else {
                            sep[c - k * nxy]
                        };
                    } else if z_in {
                        off += f(az, c) * later[nxy - len + t];
                    } else if !sep.is_empty() {
                        off += f(az, c) * sep[c - k * nxy];
                    }
                    next = (cur[t] + p * off) + (p * f64::from(wx[t])) * next;
                    cur[t] = next;
                    rho += next * rr[t];
                }
            }
        }
    }
    rho
}

/// Forward sweep of [`apply_mic0`] on the separator slab `s`, `z` its part of the vector, `lower`
/// and `upper` the blocks below and above it, already swept.
#[allow(
    clippy::too_many_arguments,
    reason = "the vectors of one sweep and the split borrows of z"
)]
fn forward_separator(
    system: &PoissonSystem,
    layout: &Layout,
    s: usize,
    ip: &[f64],
    r: &[f64],
    lower: &[f64],
    z: &mut [f64],
    upper: &[f64],
) {
    let st = layout.strides;
    let (nx, ny, nxy) = (st.nx, st.ny, st.nxy);
    let base = s * nxy;
    let below = &lower[lower.len() - nxy..];
    let (ax, ay, az) = (&system.plus_x, &system.plus_y, &system.plus_z);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    for row in s * ny..(s + 1) * ny {
        let (a, e) = layout.spans[row];
        if a == e {
            continue;
        }
        let j = row % ny;
        let (s0, len) = (row * nx + a, e - a);
        let l0 = s0 - base;
        let (done, cur) = z.split_at_mut(l0);
        let cur = &mut cur[..len];
        let (rr, ipr) = (&r[s0..s0 + len], &ip[s0..s0 + len]);
        let mut prev = 0.0;
        for t in 0..len {
            let c = s0 + t;
            let p = ipr[t];
            let mut off = rr[t];
            if j > 0 {
                off += f(ay, c - nx) * done[l0 + t - nx];
            }
            off += f(az, c - nxy) * below[l0 + t] + f(az, c) * upper[l0 + t];
            let wx = if a + t > 0 { f(ax, c - 1) } else { 0.0 };
            prev = p * off + (p * wx) * prev;
            cur[t] = prev;
        }
    }
}

/// Backward sweep of [`apply_mic0`] on the separator slab `s`, `z` its part of the vector (the
/// cells after a separator cell are all in its slab). Returns the separator's part of `z·r`.
fn backward_separator(
    system: &PoissonSystem,
    layout: &Layout,
    s: usize,
    ip: &[f64],
    r: &[f64],
    z: &mut [f64],
) -> f64 {
    let st = layout.strides;
    let (nx, ny, nxy) = (st.nx, st.ny, st.nxy);
    let base = s * nxy;
    let (ax, ay) = (&system.plus_x, &system.plus_y);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    let mut rho = 0.0;
    for row in (s * ny..(s + 1) * ny).rev() {
        let (a, e) = layout.spans[row];
        if a == e {
            continue;
        }
        let j = row % ny;
        let (s0, len) = (row * nx + a, e - a);
        let l0 = s0 - base;
        let (head, done) = z.split_at_mut(l0 + len);
        let cur = &mut head[l0..];
        let (rr, ipr, wx) = (&r[s0..s0 + len], &ip[s0..s0 + len], &ax[s0..s0 + len]);
        let mut next = 0.0;
        for t in (0..len).rev() {
            let c = s0 + t;
            let p = ipr[t];
            let mut off = 0.0;
            if j + 1 < ny {
                off += f(ay, c) * done[nx - len + t];
            }
            next = (cur[t] + p * off) + (p * f64::from(wx[t])) * next;
            cur[t] = next;
            rho += next * rr[t];
        }
    }
    rho
}

/// `q = A·s` on the unknown spans and returns `s·q` (chunked, see the module docs of `pressure`).
fn matvec_dot(
    system: &PoissonSystem,
    layout: &Layout,
    s: &[f64],
    q: &mut [f64],
    sums: &mut Vec<f64>,
) -> f64 {
    let st = layout.strides;
    q.par_chunks_mut(st.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .map(|(ci, out)| {
            let base = ci * st.rows_per_chunk * st.nx;
            let mut acc = 0.0;
            for row in st.chunk_rows(ci) {
                let (a, e) = layout.spans[row];
                if a == e {
                    continue;
                }
                let cell = row * st.nx + a;
                let out = &mut out[cell - base..cell - base + (e - a)];
                row_stencil(system, &st, s, row, a, e, |t, d, vc, ns| {
                    out[t] = if d != 0.0 { d * vc - ns } else { 0.0 };
                });
                acc += dot_slice(&s[cell..cell + (e - a)], out);
            }
            acc
        })
        .collect_into_vec(sums);
    sums.iter().sum()
}

/// `x += α·s`, `r −= α·q` on the unknown spans; returns the new `‖r‖∞`.
fn update_xr(
    layout: &Layout,
    alpha: f64,
    s: &[f64],
    q: &[f64],
    x: &mut [f64],
    r: &mut [f64],
) -> f64 {
    let len = layout.strides.chunk_len();
    x.par_chunks_mut(len)
        .zip(r.par_chunks_mut(len))
        .enumerate()
        .with_min_len(layout.min_chunks)
        .map(|(ci, (xc, rc))| {
            let mut m = 0.0f64;
            layout.for_spans(ci, |o, cell, n| {
                let (xs, rs) = (&mut xc[o..o + n], &mut rc[o..o + n]);
                let (ss, qs) = (&s[cell..cell + n], &q[cell..cell + n]);
                for t in 0..n {
                    xs[t] += alpha * ss[t];
                    rs[t] -= alpha * qs[t];
                }
                m = nan_max(m, max_abs_slice(rs));
            });
            m
        })
        .reduce(|| 0.0, nan_max)
}

/// `s = z + β·s` on the unknown spans.
fn update_s(layout: &Layout, beta: f64, z: &[f64], s: &mut [f64]) {
    s.par_chunks_mut(layout.strides.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .for_each(|(ci, sc)| {
            layout.for_spans(ci, |o, cell, n| {
                for (s, &z) in sc[o..o + n].iter_mut().zip(&z[cell..cell + n]) {
                    *s = z + beta * *s;
                }
            });
        });
}

/// Whether some unknown row has a Dirichlet contribution: a diagonal larger than the sum of its
/// couplings (beyond `f32` rounding).
fn has_dirichlet_row(system: &PoissonSystem, layout: &Layout) -> bool {
    let st = layout.strides;
    (0..st.chunks)
        .into_par_iter()
        .with_min_len(layout.min_chunks)
        .any(|ci| {
            st.chunk_rows(ci).any(|row| {
                let (a, e) = layout.spans[row];
                let (j, k) = (row % st.ny, row / st.ny);
                (a..e).any(|i| {
                    let c = row * st.nx + i;
                    let d = f64::from(system.diag[c]);
                    if d == 0.0 {
                        return false;
                    }
                    let f = |v: &[f32], c: usize| f64::from(v[c]);
                    let mut sum = 0.0;
                    if i + 1 < st.nx {
                        sum += f(&system.plus_x, c);
                    }
                    if i > 0 {
                        sum += f(&system.plus_x, c - 1);
                    }
                    if j + 1 < st.ny {
                        sum += f(&system.plus_y, c);
                    }
                    if j > 0 {
                        sum += f(&system.plus_y, c - st.nx);
                    }
                    if k + 1 < st.nz {
                        sum += f(&system.plus_z, c);
                    }
                    if k > 0 {
                        sum += f(&system.plus_z, c - st.nxy);
                    }
                    d - sum > 1e-5 * d
                })
            })
        })
}

/// Subtracts the mean over the unknowns from the unknown entries of `v` (entries that are not
/// unknowns stay 0).
fn remove_mean(system: &PoissonSystem, layout: &Layout, v: &mut [f64], sums: &mut Vec<f64>) {
    if layout.unknowns == 0 {
        return;
    }
    let mean = sum_spans(layout, v, sums) / layout.unknowns as f64;
    v.par_chunks_mut(layout.strides.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .for_each(|(ci, vc)| {
            layout.for_spans(ci, |o, cell, n| {
                for (x, &d) in vc[o..o + n].iter_mut().zip(&system.diag[cell..cell + n]) {
                    if d != 0.0 {
                        *x -= mean;
                    }
                }
            });
        });
}

/// A preconditioner of [`cg`]: an SPD operator `M⁻¹` applied to residuals.
pub(super) trait Preconditioner {
    /// Builds what [`Self::apply`] needs for `system` (called once per solve, after the workspace
    /// layout is refreshed).
    fn prepare(&mut self, system: &PoissonSystem, layout: &Layout);

    /// `z = M⁻¹·r` on the unknown spans (entries outside them stay 0); returns `z·r` when it comes
    /// for free, else `None` and the caller sums it.
    fn apply(
        &mut self,
        system: &PoissonSystem,
        layout: &Layout,
        r: &[f64],
        z: &mut [f64],
    ) -> Option<f64>;
}

/// MIC(0) as a [`Preconditioner`]: the separator slab of its ordering (see [`mic0_separator`]) and
/// the factor `ip` (see [`build_mic0`]).
struct Mic0<'a> {
    sep: &'a mut Option<usize>,
    ip: &'a mut Vec<f64>,
}

impl Preconditioner for Mic0<'_> {
    fn prepare(&mut self, system: &PoissonSystem, layout: &Layout) {
        // Read at neighbours outside the spans (times zero couplings): zero, not stale.
        self.ip.resize(system.len(), 0.0);
        self.ip
            .par_chunks_mut(super::CHUNK_CELLS)
            .with_min_len(super::FILL_MIN_CHUNKS * super::min_items(super::CHUNK_CELLS))
            .for_each(|c| c.fill(0.0));
        *self.sep = mic0_separator(layout);
        build_mic0(system, layout, *self.sep, self.ip);
    }

    fn apply(
        &mut self,
        system: &PoissonSystem,
        layout: &Layout,
        r: &[f64],
        z: &mut [f64],
    ) -> Option<f64> {
        Some(apply_mic0(system, layout, *self.sep, self.ip, r, z))
    }
}

/// MIC(0)-PCG solve; see [`super::solve`] and the module docs.
pub(super) fn solve(
    system: &PoissonSystem,
    rhs: &[f64],
    x: &mut [f64],
    params: &SolveParams,
    work: &mut SolverWorkspace,
) -> SolveReport {
    solve_checked(system, rhs, x, params, work, false)
}

/// [`solve`] for a system the caller knows to be positive definite (`definite`): the singular-system
/// test and its mean projection are skipped. That test compares each diagonal with the sum of its
/// couplings, which cannot tell `I + αL` with a large α from a singular Laplacian.
pub(super) fn solve_checked(
    system: &PoissonSystem,
    rhs: &[f64],
    x: &mut [f64],
    params: &SolveParams,
    work: &mut SolverWorkspace,
    definite: bool,
) -> SolveReport {
    if begin(system, rhs, x, work, CG_VECTORS) == 0.0 {
        return SolveReport {
            iterations: 0,
            residual: 0.0,
            converged: true,
        };
    }
    let SolverWorkspace {
        vectors,
        layout,
        sums,
        precon,
        precon_separator,
        ..
    } = work;
    cg(
        system,
        rhs,
        x,
        params,
        &mut vectors[..CG_VECTORS],
        layout,
        sums,
        &mut Mic0 {
            sep: precon_separator,
            ip: precon,
        },
        definite,
    )
}

/// Work vectors [`cg`] takes from the workspace.
pub(super) const CG_VECTORS: usize = 5;

/// Preconditioned CG from the warm start in `x` (Bridson 2015, §5.4's loop with `precon` in place
/// of MIC(0)), with the stopping, restart and singular-system rules of the module docs (the
/// singular test skipped when the caller says the system is `definite`). The caller
/// has run [`begin`] (with [`CG_VECTORS`] vectors, which `vectors` holds) and found `‖b‖∞ > 0`.
#[allow(
    clippy::too_many_arguments,
    reason = "the split borrows of one workspace"
)]
pub(super) fn cg(
    system: &PoissonSystem,
    rhs: &[f64],
    x: &mut [f64],
    params: &SolveParams,
    vectors: &mut [Vec<f64>],
    layout: &Layout,
    sums: &mut Vec<f64>,
    precon: &mut impl Preconditioner,
    definite: bool,
) -> SolveReport {
    let zero = SolveReport {
        iterations: 0,
        residual: 0.0,
        converged: true,
    };
    let [r, z, s, q, bp] = vectors else {
        unreachable!("the caller passes CG_VECTORS vectors")
    };
    // z and s are read at neighbours outside the spans (times zero couplings).
    par_zero(z);
    par_zero(s);

    let singular = !definite && !has_dirichlet_row(system, layout);
    let b: &[f64] = if singular {
        // Solve the compatible part of b: b − mean(b) on the unknowns.
        par_zero(bp);
        copy_spans(layout, rhs, bp);
        // Non-unknown entries inside a span were copied from rhs; clear them.
        super::zero_non_unknowns(system, bp);
        remove_mean(system, layout, bp, sums);
        remove_mean(system, layout, x, sums);
        bp
    } else {
        rhs
    };
    let bnorm = super::max_abs_unknowns(system, layout, b);
    if bnorm == 0.0 {
        // b is constant on a singular system: p = 0 (up to the null space) solves it exactly.
        par_zero(x);
        return zero;
    }
    let tol = params.tolerance * bnorm;

    precon.prepare(system, layout);

    let mut rnorm = residual(system, layout, b, x, r);
    let mut iterations = 0;
    let mut converged = rnorm <= tol;
    // z = M⁻¹r (mean-free on a singular system); returns z·r.
    let mut precondition = |r: &[f64], z: &mut [f64], sums: &mut Vec<f64>| -> f64 {
        let rho = precon.apply(system, layout, r, z);
        if singular {
            remove_mean(system, layout, z, sums);
            dot_spans(layout, z, r, sums)
        } else {
            rho.unwrap_or_else(|| dot_spans(layout, z, r, sums))
        }
    };
    // (Re)starts CG from the residual in r: z = M⁻¹r, s = z.
    let mut rho = 0.0;
    if !converged {
        rho = precondition(r, z, sums);
        copy_spans(layout, z, s);
    }
    while !converged && iterations < params.max_iterations && rnorm.is_finite() {
        let sq = matvec_dot(system, layout, s, q, sums);
        if !(sq > 0.0 && sq.is_finite() && rho.is_finite()) {
            // Breakdown: A not positive definite on s (a malformed system) or a NaN.
            break;
        }
        let alpha = rho / sq;
        rnorm = update_xr(layout, alpha, s, q, x, r);
        iterations += 1;
        if rnorm <= tol {
            // The recursive residual says converged: check the true one, and restart from it if
            // not.
            rnorm = residual(system, layout, b, x, r);
            if rnorm <= tol {
                converged = true;
                break;
            }
            rho = precondition(r, z, sums);
            copy_spans(layout, z, s);
            continue;
        }
        let rho_new = precondition(r, z, sums);
        let beta = rho_new / rho;
        rho = rho_new;
        update_s(layout, beta, z, s);
    }
    if singular {
        remove_mean(system, layout, x, sums);
    }
    if !converged {
        // Report the true residual of what is returned.
        rnorm = residual(system, layout, b, x, r);
    } else if singular {
        // Removing the mean changes A·x only by rounding; report the residual of the returned x.
        rnorm = residual(system, layout, b, x, r);
    }
    let residual = rnorm / bnorm;
    SolveReport {
        iterations,
        residual,
        converged: residual <= params.tolerance,
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Layout, PoissonSystem, SolveParams, SolverWorkspace, solve};
    use super::{apply_mic0, build_mic0, mic0_separator};
    use surge_core::{CellType, Grid, PressureSolver};

    /// splitmix64, for reproducible test data without a dependency.
    fn hash(x: u64) -> u64 {
        let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn unit(x: u64) -> f64 {
        (hash(x) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn params(tolerance: f64) -> SolveParams {
        SolveParams {
            method: PressureSolver::Pcg,
            tolerance,
            max_iterations: 50,
            sor_omega: None,
        }
    }

    /// On a 1-D chain the incomplete factor has no dropped fill, so MIC(0) is the exact Cholesky
    /// factor and PCG converges in one iteration.
    #[test]
    fn mic0_is_exact_on_a_chain() {
        let n = 37;
        let sys = PoissonSystem {
            dims: [n, 1, 1],
            diag: (0..n).map(|i| if i == 0 { 3.0 } else { 2.0 }).collect(),
            plus_x: (0..n).map(|i| if i + 1 < n { 1.0 } else { 0.0 }).collect(),
            plus_y: vec![0.0; n],
            plus_z: vec![0.0; n],
        };
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut p = vec![0.0; n];
        let rep = solve(
            &sys,
            &b,
            &mut p,
            &params(1e-12),
            &mut SolverWorkspace::default(),
        );
        assert!(rep.converged, "{rep:?}");
        assert_eq!(rep.iterations, 1, "{rep:?}");
    }

    /// A chain along z long enough to be split keeps that: both blocks are eliminated towards the
    /// separator, so the cells next to it have it as their only neighbour after them and nothing
    /// is dropped. (With the upper block in lexicographic order this took 3 iterations.) The chain
    /// is diagonally dominant so that 1e-10 is within reach of `f64` at 40 000 cells.
    #[test]
    fn mic0_is_exact_on_a_split_z_chain() {
        let n = 40_000;
        let sys = PoissonSystem {
            dims: [1, 1, n],
            diag: vec![2.5; n],
            plus_x: vec![0.0; n],
            plus_y: vec![0.0; n],
            plus_z: (0..n).map(|i| if i + 1 < n { 1.0 } else { 0.0 }).collect(),
        };
        let mut work = SolverWorkspace::default();
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut p = vec![0.0; n];
        let rep = solve(&sys, &b, &mut p, &params(1e-10), &mut work);
        assert_eq!(work.precon_separator, Some(n / 2 - 1));
        assert!(rep.converged, "{rep:?}");
        assert_eq!(rep.iterations, 1, "{rep:?}");
    }

    /// Fluid where `fluid(i, j, k)`, air elsewhere, walls outside the grid solid.
    fn system(dims: [usize; 3], fluid: impl Fn(usize, usize, usize) -> bool) -> PoissonSystem {
        let grid = Grid::new(dims, 0.1);
        let types: Vec<CellType> = (0..grid.cell_count())
            .map(|c| {
                let [i, j, k] = grid.cell_coords(c);
                if fluid(i, j, k) {
                    CellType::Fluid
                } else {
                    CellType::Air
                }
            })
            .collect();
        PoissonSystem::from_cell_types(&grid, &types)
    }

    fn separator(sys: &PoissonSystem) -> Option<usize> {
        let mut layout = Layout::default();
        layout.update(sys);
        mic0_separator(&layout)
    }

    /// The split follows the work: none for a small system or for liquid in too few slabs; in the
    /// middle of a dam break that spans z; in the middle of the liquid, not of the grid, when it
    /// fills only part of z. The grid of `solves_are_bit_identical_across_thread_counts`
    /// (`tests/poisson.rs`) is split, so that test covers both blocks.
    #[test]
    fn the_separator_halves_the_work() {
        // peer64-sized: 15×15×30 fluid, 6750 unknowns.
        assert_eq!(
            separator(&system([62, 30, 30], |i, j, _| i < 15 && j < 15)),
            None
        );
        // peer128-sized: 31×31×62 fluid; equal slabs, so the middle one.
        assert_eq!(
            separator(&system([126, 62, 62], |i, j, _| i < 31 && j < 31)),
            Some(30)
        );
        // The same liquid in the first 40 of 62 slabs.
        assert_eq!(
            separator(&system([126, 62, 62], |i, j, k| i < 31 && j < 42 && k < 40)),
            Some(19)
        );
        // 12 slabs of liquid hold enough cells but would make blocks of under 8 slabs.
        assert_eq!(
            separator(&system([126, 62, 62], |_, j, k| j < 40 && k < 12)),
            None
        );
        let dims = [96, 48, 48];
        assert!(separator(&system(dims, |i, j, _| i < 60 && j < 36)).is_some());
    }

    /// MIC(0) straight from its definition, for any elimination `order` of the unknowns: per cell
    /// the pivot of [`build_mic0`]'s formula, then the two sweeps over `order` and back. Returns
    /// the factor and `z = M⁻¹r`.
    fn reference_mic0(sys: &PoissonSystem, order: &[usize], r: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let [nx, ny, nz] = sys.dims;
        let nxy = nx * ny;
        let n = sys.len();
        let mut pos = vec![usize::MAX; n];
        for (p, &c) in order.iter().enumerate() {
            pos[c] = p;
        }
        let nbrs = |c: usize| {
            let (i, j, k) = (c % nx, c / nx % ny, c / nxy);
            let f = |v: &[f32], c: usize| f64::from(v[c]);
            let mut out = Vec::new();
            if i + 1 < nx {
                out.push((c + 1, f(&sys.plus_x, c)));
            }
            if i > 0 {
                out.push((c - 1, f(&sys.plus_x, c - 1)));
            }
            if j + 1 < ny {
                out.push((c + nx, f(&sys.plus_y, c)));
            }
            if j > 0 {
                out.push((c - nx, f(&sys.plus_y, c - nx)));
            }
            if k + 1 < nz {
                out.push((c + nxy, f(&sys.plus_z, c)));
            }
            if k > 0 {
                out.push((c - nxy, f(&sys.plus_z, c - nxy)));
            }
            out.retain(|&(m, w)| w != 0.0 && pos[m] != usize::MAX);
            out
        };
        let mut ip = vec![0.0; n];
        for &c in order {
            let d = f64::from(sys.diag[c]);
            let mut off = 0.0;
            for (m, w) in nbrs(c).into_iter().filter(|&(m, _)| pos[m] < pos[c]) {
                let after: f64 = nbrs(m)
                    .into_iter()
                    .filter(|&(q, _)| q != c && pos[q] > pos[m])
                    .map(|(_, w)| w)
                    .sum();
                off += w * ip[m] * (w + super::TAU * after);
            }
            let piv = d - off;
            ip[c] = 1.0 / if piv < super::SIGMA * d { d } else { piv };
        }
        let mut z = vec![0.0; n];
        for &c in order {
            let lower: f64 = nbrs(c)
                .into_iter()
                .filter(|&(m, _)| pos[m] < pos[c])
                .map(|(m, w)| w * z[m])
                .sum();
            z[c] = ip[c] * (r[c] + lower);
        }
        for &c in order.iter().rev() {
            let upper: f64 = nbrs(c)
                .into_iter()
                .filter(|&(m, _)| pos[m] > pos[c])
                .map(|(m, w)| w * z[m])
                .sum();
            z[c] += ip[c] * upper;
        }
        (ip, z)
    }

    /// The factor and `z = M⁻¹r` of the fast code match [`reference_mic0`] in lexicographic order
    /// (no separator) and in the split order of the module docs (lower block lexicographic, upper
    /// block from the top slab down, separator last), on random cell types with random coupling
    /// weights, so that every τ term differs.
    #[test]
    fn mic0_matches_its_definition_in_both_orders() {
        let dims = [7, 5, 12];
        let grid = Grid::new(dims, 0.1);
        let types: Vec<CellType> = (0..grid.cell_count() as u64)
            .map(|c| match hash(c ^ 0x51) % 6 {
                0 => CellType::Air,
                1 => CellType::Solid,
                _ => CellType::Fluid,
            })
            .collect();
        let mut sys = PoissonSystem::from_cell_types(&grid, &types);
        for (c, w) in sys
            .plus_x
            .iter_mut()
            .chain(sys.plus_y.iter_mut())
            .chain(sys.plus_z.iter_mut())
            .enumerate()
        {
            *w *= (0.5 + unit(c as u64 + 7)) as f32;
        }
        let n = sys.len();
        let r: Vec<f64> = (0..n as u64).map(|c| unit(c + 1000) - 0.5).collect();
        let mut layout = Layout::default();
        layout.update(&sys);
        let [nx, ny, nz] = dims;
        let unknowns = (0..n).filter(|&c| sys.diag[c] != 0.0);
        for sep in [None, Some(5)] {
            // Sort key: lower block, upper block (slabs descending), separator; then j, i.
            let mut order: Vec<usize> = unknowns.clone().collect();
            order.sort_by_key(|&c| {
                let (i, j, k) = (c % nx, c / nx % ny, c / (nx * ny));
                match sep {
                    Some(s) if k == s => (2, 0, j, i),
                    Some(s) if k > s => (1, nz - k, j, i),
                    _ => (0, k, j, i),
                }
            });
            let (want_ip, want_z) = reference_mic0(&sys, &order, &r);
            let mut ip = vec![0.0; n];
            build_mic0(&sys, &layout, sep, &mut ip);
            let mut z = vec![0.0; n];
            let rho = apply_mic0(&sys, &layout, sep, &ip, &r, &mut z);
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
            for c in unknowns.clone() {
                assert!(close(ip[c], want_ip[c]), "{sep:?} ip at {c}");
                assert!(
                    close(z[c], want_z[c]),
                    "{sep:?} z at {c}: {} vs {}",
                    z[c],
                    want_z[c]
                );
            }
            let want_rho: f64 = unknowns.clone().map(|c| want_z[c] * r[c]).sum();
            assert!(close(rho, want_rho), "{sep:?}: z·r {rho} vs {want_rho}");
        }
    }
}
