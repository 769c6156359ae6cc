//! Conjugate gradient preconditioned by one geometric multigrid V-cycle per iteration (MGPCG,
//! McAdams, Sifakis & Teran 2010), all in `f64`, deterministic whatever the thread count.
//!
//! The CG loop is `pcg.rs`'s (stopping on the true residual, restarts, the mean projection of a
//! singular system); only the preconditioner differs: `z = M⁻¹r` is one V-cycle from `z = 0`.
//!
//! # Levels
//! Each level halves every axis, coarse `n = ceil(n/2)` (an odd axis gives its last coarse cell one
//! child; an axis of 1 stays 1), until the shortest axis is at most [`COARSEST_AXIS`] cells and the
//! coarsest system is small enough to factor ([`COARSEST_BAND_WORK`]); a small enough fine grid is
//! its own coarsest level, and then the preconditioner is exact (one CG iteration).
//!
//! Cells have one of three classes on every level: *unknown*, *Dirichlet* (p = 0: air) or
//! *Neumann* (solid). A coarse cell is Dirichlet if any child is Dirichlet, else an unknown if any
//! child is one, else Neumann (McAdams et al. 2010, §4; ALGORITHMS.md). On the fine level the class
//! is read off the matrix, which does not store the cell types: a cell with `diag ≠ 0` is an
//! unknown; any other cell is Dirichlet when it neighbours an unknown whose diagonal exceeds the
//! sum of its couplings (that unknown has a Dirichlet neighbour), else Neumann. On a system built
//! from cell types this finds every air cell next to the liquid; it also calls Dirichlet a solid
//! cell next to a surface cell (one with an air neighbour) and Neumann an air cell that touches no
//! liquid. Both only make the hierarchy slightly different from the cell-type rule: the
//! preconditioner stays symmetric positive definite and the solution is the same.
//!
//! # Coarse operators, restriction and prolongation
//! Prolongation `P` is piecewise constant: a fine unknown takes the value of its parent, 0 under a
//! Dirichlet parent. Restriction is `R = α·Pᵀ` (the sum over the children, times α), the transpose
//! up to a scale, so the V-cycle is symmetric. The coarse matrix is the Galerkin product `PᵀAP`,
//! which for a 7-point fine matrix is again a 7-point matrix in the layout of [`PoissonSystem`]:
//! the coupling of two coarse unknowns is the sum of the fine couplings across their shared face,
//! and the diagonal is the sum of the children's diagonals less twice the couplings inside the
//! block. That *is* the fine matrix's convention rediscretised on the coarse cells, scaled by the
//! face area (4 in 3-D): a fluid neighbour across a fully open face couples with 4·1, an air
//! neighbour adds 4·1 to the diagonal, a solid one or a domain wall nothing, a ghost Dirichlet face
//! of weight w adds 4·w; where a coarse face is only partly open (some fine pairs across it solid,
//! an odd axis's half-cell at the end) the weight is the open fraction, which the cell-type rule
//! would round to 0 or 1.
//!
//! Why piecewise constant: its Galerkin coarse matrix keeps the 7-point structure (trilinear
//! prolongation would give 27-point coarse stencils, or a rediscretisation that is not `PᵀAP`),
//! needs no interpolation weights at walls and free surfaces, and costs one pass each way. Its
//! known defect is that `PᵀAP` overestimates the smooth-error energy by a factor 2 (Braess 1995):
//! the rediscretised coarse operator (unit Laplacian on cells of size 2h) is `PᵀAP/4`, and the
//! consistent coarse right-hand side is `(2h/h)²·mean = Σ/2` of the children, i.e. `α = 2` on
//! `PᵀAP`: [`OVERCORRECTION`].
//!
//! # Smoothing and the coarsest level
//! Red-black Gauss–Seidel, [`PRE_SWEEPS`] sweeps (red then black) before the coarse correction and
//! [`POST_SWEEPS`] after it in the reverse colour order (black then red). Each colour update is
//! self-adjoint in the A-inner product, so the post-smoother is the adjoint of the pre-smoother and
//! the V-cycle is a symmetric operator; it is positive definite since the smoother converges and
//! the coarse correction is `P·(SPD)·Pᵀ` (by induction from an SPD coarsest solve): what CG needs.
//! As in `rbgs.rs`, a half-sweep reads one buffer and writes the other.
//!
//! The coarsest level is solved exactly by a banded LDLᵀ factorisation (natural order, band
//! `nx·ny`). A closed region with no Dirichlet cell is singular: its last pivot vanishes, and that
//! cell is pinned to 0 (removed from the system), which keeps the coarsest solve symmetric
//! positive semi-definite and the V-cycle positive definite.

use rayon::prelude::*;

use super::pcg::{self, CG_VECTORS, Preconditioner};
use super::{
    Layout, PoissonSystem, SolveParams, SolveReport, SolverWorkspace, Strides, begin, min_items,
    par_zero, row_stencil,
};

/// Gauss–Seidel sweeps before the coarse correction.
pub(crate) const PRE_SWEEPS: usize = 2;
/// Gauss–Seidel sweeps after the coarse correction (in the reverse colour order).
pub(crate) const POST_SWEEPS: usize = 2;
/// Over-relaxation of the smoother (1 = plain Gauss–Seidel).
const SMOOTH_OMEGA: f64 = 1.0;
/// Scale α of the restriction `α·Pᵀ` on the Galerkin coarse matrix `PᵀAP` (see the module docs).
pub(crate) const OVERCORRECTION: f64 = 2.0;
/// The coarsest level has at most this many cells on its shortest axis.
pub(crate) const COARSEST_AXIS: usize = 8;
/// Largest `cells·band²` (the flops of the banded factorisation) a coarsest level may have.
pub(crate) const COARSEST_BAND_WORK: usize = 1 << 25;

/// Class of a cell that is an unknown.
const UNKNOWN: u8 = 0;
/// Class of a cell that holds p = 0 (air).
const DIRICHLET: u8 = 1;
/// Class of a cell that drops out (solid).
const NEUMANN: u8 = 2;

/// A diagonal exceeding the sum of the couplings by more than this fraction has a Dirichlet
/// contribution (beyond `f32` rounding; as in `pcg.rs`'s singularity test).
const EXCESS_FRACTION: f64 = 1e-5;

/// One coarse level: its system, classes, layout and vectors.
#[derive(Clone, Debug, Default)]
struct Level {
    /// The Galerkin coarse matrix.
    system: PoissonSystem,
    /// Class of each cell ([`UNKNOWN`], [`DIRICHLET`], [`NEUMANN`]).
    class: Vec<u8>,
    /// Unknown spans.
    layout: Layout,
    /// Right-hand side (the restricted residual).
    b: Vec<f64>,
    /// Solution (the coarse correction).
    x: Vec<f64>,
    /// Second buffer of the smoother.
    tmp: Vec<f64>,
}

/// The multigrid hierarchy of one solve, kept in the workspace so that it allocates only when the
/// grid grows.
#[derive(Clone, Debug, Default)]
pub(crate) struct Multigrid {
    /// Class of each fine cell.
    fine_class: Vec<u8>,
    /// Second buffer of the fine smoother.
    fine_tmp: Vec<f64>,
    /// Coarse levels, finest first; only the first `used` belong to the current system.
    levels: Vec<Level>,
    /// Coarse levels of the current system (0: the fine level is the coarsest).
    used: usize,
    /// Factor of the coarsest level.
    coarsest: BandLdlt,
}

/// Whether a level of `dims` is coarse enough to be the coarsest.
fn is_coarsest(dims: [usize; 3]) -> bool {
    let shortest = dims.iter().copied().min().unwrap_or(0);
    let n: usize = dims.iter().product();
    let band = band_width(dims);
    dims.iter().all(|&d| d <= 1)
        || (shortest <= COARSEST_AXIS
            && n.saturating_mul(band.saturating_mul(band)) <= COARSEST_BAND_WORK)
}

/// Lower bandwidth of a 7-point matrix on `dims` in natural order: the flat offset of the farthest
/// coupled neighbour.
fn band_width(dims: [usize; 3]) -> usize {
    let [nx, ny, nz] = dims;
    if nz > 1 {
        nx * ny
    } else if ny > 1 {
        nx
    } else {
        1
    }
}

/// `diag − Σ couplings` of cell `c` (an unknown), over its in-grid neighbours.
#[inline]
fn excess(system: &PoissonSystem, st: &Strides, c: usize) -> f64 {
    let [i, j, k] = [c % st.nx, (c / st.nx) % st.ny, c / st.nxy];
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
    f(&system.diag, c) - sum
}

/// Classes of the fine cells read off the matrix (see the module docs), one z-slab per task.
fn classify_fine(system: &PoissonSystem, class: &mut Vec<u8>) {
    let st = Strides::new(system.dims);
    class.resize(st.n, NEUMANN);
    if st.n == 0 {
        return;
    }
    let diag = &system.diag;
    let has_dirichlet = |m: usize| {
        let d = f64::from(diag[m]);
        d != 0.0 && excess(system, &st, m) > EXCESS_FRACTION * d
    };
    class
        .par_chunks_mut(st.nxy)
        .enumerate()
        .with_min_len(min_items(st.nxy))
        .for_each(|(k, slab)| {
            for (l, out) in slab.iter_mut().enumerate() {
                let c = k * st.nxy + l;
                if diag[c] != 0.0 {
                    *out = UNKNOWN;
                    continue;
                }
                let (i, j) = (l % st.nx, l / st.nx);
                let nbrs = [
                    (i > 0).then(|| c - 1),
                    (i + 1 < st.nx).then(|| c + 1),
                    (j > 0).then(|| c - st.nx),
                    (j + 1 < st.ny).then(|| c + st.nx),
                    (k > 0).then(|| c - st.nxy),
                    (k + 1 < st.nz).then(|| c + st.nxy),
                ];
                *out = if nbrs.into_iter().flatten().any(has_dirichlet) {
                    DIRICHLET
                } else {
                    NEUMANN
                };
            }
        });
}

/// The children of coarse index `c` along an axis of `n` fine cells: `2c .. min(2c + 2, n)`.
#[inline]
fn children(c: usize, n: usize) -> std::ops::Range<usize> {
    2 * c..(2 * c + 2).min(n)
}

/// Builds `coarse` (dims `ceil(fine/2)`) from the fine system and classes: classes and diagonals,
/// then the couplings (which need the neighbours' final classes). See the module docs.
fn coarsen(fine: &PoissonSystem, fine_class: &[u8], coarse: &mut Level) {
    let fs = Strides::new(fine.dims);
    let dims = fine.dims.map(|n| n.div_ceil(2));
    let cs = Strides::new(dims);
    let sys = &mut coarse.system;
    sys.dims = dims;
    for v in [
        &mut sys.diag,
        &mut sys.plus_x,
        &mut sys.plus_y,
        &mut sys.plus_z,
    ] {
        v.resize(cs.n, 0.0);
    }
    coarse.class.resize(cs.n, NEUMANN);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    // A coarse slab reads two fine slabs.
    let slab_min = min_items(8 * cs.nxy);
    sys.diag
        .par_chunks_mut(cs.nxy)
        .zip(coarse.class.par_chunks_mut(cs.nxy))
        .enumerate()
        .with_min_len(slab_min)
        .for_each(|(ck, (diag, class))| {
            for cj in 0..cs.ny {
                for ci in 0..cs.nx {
                    let l = ci + cs.nx * cj;
                    let (mut any_dirichlet, mut any_unknown) = (false, false);
                    let (mut sum_diag, mut inner) = (0.0f64, 0.0f64);
                    for k in children(ck, fs.nz) {
                        for j in children(cj, fs.ny) {
                            for i in children(ci, fs.nx) {
                                let c = i + fs.nx * (j + fs.ny * k);
                                match fine_class[c] {
                                    DIRICHLET => any_dirichlet = true,
                                    UNKNOWN => {
                                        any_unknown = true;
                                        sum_diag += f(&fine.diag, c);
                                        // Couplings to the +x, +y, +z neighbour inside the block.
                                        if i == 2 * ci && i + 1 < fs.nx {
                                            inner += f(&fine.plus_x, c);
                                        }
                                        if j == 2 * cj && j + 1 < fs.ny {
                                            inner += f(&fine.plus_y, c);
                                        }
                                        if k == 2 * ck && k + 1 < fs.nz {
                                            inner += f(&fine.plus_z, c);
                                        }
                                    }
                                    _ => {}
                                }
                            }
                        }
                    }
                    let d = sum_diag - 2.0 * inner;
                    // A block whose unknowns couple only among themselves, with no Dirichlet
                    // contribution, is a closed region by itself: no unknown on this level.
                    let unknown = !any_dirichlet && any_unknown && d > 1e-6 * sum_diag;
                    class[l] = if any_dirichlet {
                        DIRICHLET
                    } else if unknown {
                        UNKNOWN
                    } else {
                        NEUMANN
                    };
                    diag[l] = if unknown { d as f32 } else { 0.0 };
                }
            }
        });
    let class = &coarse.class;
    sys.plus_x
        .par_chunks_mut(cs.nxy)
        .zip(sys.plus_y.par_chunks_mut(cs.nxy))
        .zip(sys.plus_z.par_chunks_mut(cs.nxy))
        .enumerate()
        .with_min_len(slab_min)
        .for_each(|(ck, ((px, py), pz))| {
            for cj in 0..cs.ny {
                for ci in 0..cs.nx {
                    let l = ci + cs.nx * cj;
                    let cc = l + ck * cs.nxy;
                    let both = |n: usize| class[cc] == UNKNOWN && class[n] == UNKNOWN;
                    // Σ of the fine couplings from the children on the +x face (i = 2ci + 1).
                    px[l] = 0.0;
                    if ci + 1 < cs.nx && both(cc + 1) {
                        let i = 2 * ci + 1;
                        let mut s = 0.0f64;
                        for k in children(ck, fs.nz) {
                            for j in children(cj, fs.ny) {
                                s += f(&fine.plus_x, i + fs.nx * (j + fs.ny * k));
                            }
                        }
                        px[l] = s as f32;
                    }
                    py[l] = 0.0;
                    if cj + 1 < cs.ny && both(cc + cs.nx) {
                        let j = 2 * cj + 1;
                        let mut s = 0.0f64;
                        for k in children(ck, fs.nz) {
                            for i in children(ci, fs.nx) {
                                s += f(&fine.plus_y, i + fs.nx * (j + fs.ny * k));
                            }
                        }
                        py[l] = s as f32;
                    }
                    pz[l] = 0.0;
                    if ck + 1 < cs.nz && both(cc + cs.nxy) {
                        let k = 2 * ck + 1;
                        let mut s = 0.0f64;
                        for j in children(cj, fs.ny) {
                            for i in children(ci, fs.nx) {
                                s += f(&fine.plus_z, i + fs.nx * (j + fs.ny * k));
                            }
                        }
                        pz[l] = s as f32;
                    }
                }
            }
        });
    coarse.layout.update(&coarse.system);
    for v in [&mut coarse.b, &mut coarse.x, &mut coarse.tmp] {
        v.resize(cs.n, 0.0);
        par_zero(v);
    }
}

/// The exact solve of the coarsest level: `A = L·D·Lᵀ` in natural cell order with unit lower
/// triangular L of bandwidth `band` (see the module docs for pinned pivots).
#[derive(Clone, Debug, Default)]
struct BandLdlt {
    /// Cells (rows).
    n: usize,
    /// Lower bandwidth.
    band: usize,
    /// Row `i` holds `L[i][i − band + t]` at `t = 0..band` (0 before column 0).
    l: Vec<f64>,
    /// `1/D[i]`; 0 for a row that is not an unknown or was pinned.
    dinv: Vec<f64>,
    /// Work vector of the solves.
    y: Vec<f64>,
}

impl BandLdlt {
    /// Factors `system` (row-oriented banded LDLᵀ, about `n·band²/2` multiply-adds). A pivot that
    /// is not above `1e-10·A[i][i]` (the last cell of a closed region) pins its cell to 0.
    fn factor(&mut self, system: &PoissonSystem) {
        let st = Strides::new(system.dims);
        let (n, band) = (st.n, band_width(system.dims));
        self.n = n;
        self.band = band;
        self.l.clear();
        self.l.resize(n * band, 0.0);
        self.dinv.clear();
        self.dinv.resize(n, 0.0);
        self.y.resize(n, 0.0);
        let f = |v: &[f32], c: usize| f64::from(v[c]);
        for i in 0..n {
            let a_ii = f(&system.diag, i);
            if a_ii == 0.0 {
                continue;
            }
            let (done, rest) = self.l.split_at_mut(i * band);
            let row = &mut rest[..band];
            // Column j of row i sits at t = j + band − i; the lower entries are −(coupling) to the
            // −x, −y and −z neighbours (0 across a domain face, as the layout promises).
            let t0 = band.saturating_sub(i);
            if i >= 1 {
                row[band - 1] = -f(&system.plus_x, i - 1);
            }
            if st.ny > 1 && i >= st.nx {
                row[band - st.nx] = -f(&system.plus_y, i - st.nx);
            }
            if st.nz > 1 && i >= st.nxy {
                row[band - st.nxy] = -f(&system.plus_z, i - st.nxy);
            }
            // W[i][j] = A[i][j] − Σ_{k<j} W[i][k]·L[j][k] (kept in `row` until the end), where
            // L[j][k] sits at k + band − j = t_k + (i − j) in row j.
            for tj in t0..band {
                let j = i + tj - band;
                if self.dinv[j] == 0.0 {
                    // L[·][j] = 0: j is no unknown, or pinned.
                    row[tj] = 0.0;
                    continue;
                }
                let lj = &done[j * band..(j + 1) * band];
                let shift = i - j;
                let w = row[tj] - super::dot_slice(&row[t0..tj], &lj[t0 + shift..band]);
                row[tj] = w;
            }
            // D[i] = A[i][i] − Σ_j W[i][j]²/D[j]; then L[i][j] = W[i][j]/D[j].
            let mut d = a_ii;
            for tj in t0..band {
                let dj = self.dinv[i + tj - band];
                d -= row[tj] * row[tj] * dj;
                row[tj] *= dj;
            }
            self.dinv[i] = if d > 1e-10 * a_ii { 1.0 / d } else { 0.0 };
        }
    }

    /// `x = A⁻¹·b` with the factor (pinned and non-unknown rows get 0; `b` is read only on the
    /// other rows).
    fn solve(&mut self, b: &[f64], x: &mut [f64]) {
        let (n, band) = (self.n, self.band);
        let y = &mut self.y;
        for i in 0..n {
            if self.dinv[i] == 0.0 {
                y[i] = 0.0;
                continue;
            }
            let t0 = band.saturating_sub(i);
            let row = &self.l[i * band..(i + 1) * band];
            let yi = b[i] - super::dot_slice(&row[t0..], &y[i + t0 - band..i]);
            y[i] = yi;
        }
        for i in 0..n {
            x[i] = y[i] * self.dinv[i];
        }
        for i in (0..n).rev() {
            let xi = x[i];
            if xi == 0.0 {
                continue;
            }
            let t0 = band.saturating_sub(i);
            let row = &self.l[i * band..(i + 1) * band];
            for (xj, &l) in x[i + t0 - band..i].iter_mut().zip(&row[t0..]) {
                *xj -= l * xi;
            }
        }
    }
}

/// Half a Gauss–Seidel sweep: unknowns of colour `colour` (0 red: `i + j + k` even, 1 black) of
/// `src` move by `ω·r/diag`, the other cells are copied, into `dst` (0 on the non-unknowns of the
/// spans). With `from_zero`, `src` is taken to be 0 and not read.
fn half_sweep(
    system: &PoissonSystem,
    layout: &Layout,
    b: &[f64],
    src: &[f64],
    dst: &mut [f64],
    colour: usize,
    from_zero: bool,
) {
    let st = layout.strides;
    dst.par_chunks_mut(st.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .for_each(|(ci, out)| {
            let base = ci * st.rows_per_chunk * st.nx;
            for row in st.chunk_rows(ci) {
                let (a, e) = layout.spans[row];
                if a == e {
                    continue;
                }
                let (j, k) = (row % st.ny, row / st.ny);
                // Cell a + t has the colour (a + t + j + k) mod 2; "t + shift even" means `colour`.
                let shift = (a + j + k + colour) & 1;
                let cell = row * st.nx + a;
                let out = &mut out[cell - base..cell - base + (e - a)];
                let b = &b[cell..cell + (e - a)];
                if from_zero {
                    let d = &system.diag[cell..cell + (e - a)];
                    for (t, o) in out.iter_mut().enumerate() {
                        *o = if d[t] != 0.0 && (t + shift) & 1 == 0 {
                            SMOOTH_OMEGA * b[t] / f64::from(d[t])
                        } else {
                            0.0
                        };
                    }
                    continue;
                }
                row_stencil(system, &st, src, row, a, e, |t, d, vc, ns| {
                    out[t] = if d == 0.0 {
                        0.0
                    } else if (t + shift) & 1 == 0 {
                        vc + SMOOTH_OMEGA * (b[t] - (d * vc - ns)) / d
                    } else {
                        vc
                    };
                });
            }
        });
}

/// Pre-smoothing from `x = 0`: [`PRE_SWEEPS`] sweeps, red then black; the result is in `x`.
fn pre_smooth(system: &PoissonSystem, layout: &Layout, b: &[f64], x: &mut [f64], tmp: &mut [f64]) {
    for sweep in 0..PRE_SWEEPS {
        half_sweep(system, layout, b, x, tmp, 0, sweep == 0);
        half_sweep(system, layout, b, tmp, x, 1, false);
    }
}

/// Post-smoothing: [`POST_SWEEPS`] sweeps, black then red (the adjoint of [`pre_smooth`]).
fn post_smooth(system: &PoissonSystem, layout: &Layout, b: &[f64], x: &mut [f64], tmp: &mut [f64]) {
    for _ in 0..POST_SWEEPS {
        half_sweep(system, layout, b, x, tmp, 1, false);
        half_sweep(system, layout, b, tmp, x, 0, false);
    }
}

/// `coarse_b = α·Pᵀ(b − A·x)`: each coarse unknown sums the fine residuals of its children (the
/// children in (k, j, i) order), one coarse chunk per task.
#[allow(clippy::too_many_arguments, reason = "two levels' worth of inputs")]
fn restrict_residual(
    fine: &PoissonSystem,
    fine_layout: &Layout,
    b: &[f64],
    x: &[f64],
    coarse: &PoissonSystem,
    coarse_layout: &Layout,
    coarse_b: &mut [f64],
) {
    let fs = fine_layout.strides;
    let cs = coarse_layout.strides;
    coarse_b
        .par_chunks_mut(cs.chunk_len())
        .enumerate()
        .with_min_len(coarse_layout.min_chunks)
        .for_each(|(ci, out)| {
            let base = ci * cs.rows_per_chunk * cs.nx;
            for crow in cs.chunk_rows(ci) {
                let (ca, ce) = coarse_layout.spans[crow];
                if ca == ce {
                    continue;
                }
                let (cj, ck) = (crow % cs.ny, crow / cs.ny);
                let cell = crow * cs.nx + ca;
                let out = &mut out[cell - base..cell - base + (ce - ca)];
                out.fill(0.0);
                for k in children(ck, fs.nz) {
                    for j in children(cj, fs.ny) {
                        let row = j + fs.ny * k;
                        let (a, e) = fine_layout.spans[row];
                        // The fine cells under the coarse span.
                        let (a, e) = (a.max(2 * ca), e.min(2 * ce));
                        if a >= e {
                            continue;
                        }
                        let fc = row * fs.nx + a;
                        let bf = &b[fc..fc + (e - a)];
                        row_stencil(fine, &fs, x, row, a, e, |t, d, vc, ns| {
                            if d != 0.0 {
                                out[((a + t) >> 1) - ca] += bf[t] - (d * vc - ns);
                            }
                        });
                    }
                }
                let d = &coarse.diag[cell..cell + (ce - ca)];
                for (o, &d) in out.iter_mut().zip(d) {
                    *o = if d != 0.0 { OVERCORRECTION * *o } else { 0.0 };
                }
            }
        });
}

/// `x += P·e`: every fine unknown adds its parent's correction (0 under a parent that is not an
/// unknown).
fn prolong_add(
    fine: &PoissonSystem,
    fine_layout: &Layout,
    coarse_dims: [usize; 3],
    e: &[f64],
    x: &mut [f64],
) {
    let fs = fine_layout.strides;
    let cs = Strides::new(coarse_dims);
    x.par_chunks_mut(fs.chunk_len())
        .enumerate()
        .with_min_len(fine_layout.min_chunks)
        .for_each(|(ci, xc)| {
            let base = ci * fs.rows_per_chunk * fs.nx;
            for row in fs.chunk_rows(ci) {
                let (a, end) = fine_layout.spans[row];
                if a == end {
                    continue;
                }
                let (j, k) = (row % fs.ny, row / fs.ny);
                let parent_row = (j >> 1) * cs.nx + (k >> 1) * cs.nxy;
                let cell = row * fs.nx + a;
                let xs = &mut xc[cell - base..cell - base + (end - a)];
                let d = &fine.diag[cell..cell + (end - a)];
                for (t, xv) in xs.iter_mut().enumerate() {
                    if d[t] != 0.0 {
                        *xv += e[parent_row + ((a + t) >> 1)];
                    }
                }
            }
        });
}

impl Multigrid {
    /// Builds the hierarchy of `system` (classes, coarse matrices, vectors) and factors the
    /// coarsest level.
    fn build(&mut self, system: &PoissonSystem) {
        self.fine_tmp.resize(system.len(), 0.0);
        par_zero(&mut self.fine_tmp);
        self.used = 0;
        if is_coarsest(system.dims) {
            self.coarsest.factor(system);
            return;
        }
        classify_fine(system, &mut self.fine_class);
        loop {
            if self.levels.len() == self.used {
                self.levels.push(Level::default());
            }
            let (done, rest) = self.levels.split_at_mut(self.used);
            let (fine, fine_class) = match done.last() {
                Some(l) => (&l.system, &l.class[..]),
                None => (system, &self.fine_class[..]),
            };
            coarsen(fine, fine_class, &mut rest[0]);
            self.used += 1;
            let dims = rest[0].system.dims;
            if is_coarsest(dims) {
                self.coarsest.factor(&rest[0].system);
                return;
            }
        }
    }

    /// One V-cycle from `z = 0` for the residual `r` of the fine `system` (spans `layout`).
    fn vcycle(&mut self, system: &PoissonSystem, layout: &Layout, r: &[f64], z: &mut [f64]) {
        let used = self.used;
        if used == 0 {
            self.coarsest.solve(r, z);
            return;
        }
        let levels = &mut self.levels[..used];
        pre_smooth(system, layout, r, z, &mut self.fine_tmp);
        {
            let c = &mut levels[0];
            restrict_residual(system, layout, r, z, &c.system, &c.layout, &mut c.b);
        }
        for l in 1..used {
            let (done, rest) = levels.split_at_mut(l);
            let f = &mut done[l - 1];
            pre_smooth(&f.system, &f.layout, &f.b, &mut f.x, &mut f.tmp);
            let c = &mut rest[0];
            restrict_residual(
                &f.system, &f.layout, &f.b, &f.x, &c.system, &c.layout, &mut c.b,
            );
        }
        {
            let c = &mut levels[used - 1];
            self.coarsest.solve(&c.b, &mut c.x);
        }
        for l in (1..used).rev() {
            let (done, rest) = levels.split_at_mut(l);
            let f = &mut done[l - 1];
            let c = &rest[0];
            prolong_add(&f.system, &f.layout, c.system.dims, &c.x, &mut f.x);
            post_smooth(&f.system, &f.layout, &f.b, &mut f.x, &mut f.tmp);
        }
        let c = &levels[0];
        prolong_add(system, layout, c.system.dims, &c.x, z);
        post_smooth(system, layout, r, z, &mut self.fine_tmp);
    }
}

impl Preconditioner for Multigrid {
    fn prepare(&mut self, system: &PoissonSystem, _layout: &Layout) {
        self.build(system);
    }

    fn apply(
        &mut self,
        system: &PoissonSystem,
        layout: &Layout,
        r: &[f64],
        z: &mut [f64],
    ) -> Option<f64> {
        self.vcycle(system, layout, r, z);
        None
    }
}

/// MGPCG solve; see [`super::solve`] and the module docs.
pub(super) fn solve(
    system: &PoissonSystem,
    rhs: &[f64],
    x: &mut [f64],
    params: &SolveParams,
    work: &mut SolverWorkspace,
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
        multigrid,
        ..
    } = work;
    pcg::cg(
        system,
        rhs,
        x,
        params,
        &mut vectors[..CG_VECTORS],
        layout,
        sums,
        multigrid,
    )
}

/// The shape of the hierarchy [`Multigrid`] builds for a grid of `dims`: the dims of every level,
/// fine first (for tests and reports).
pub fn level_dims(dims: [usize; 3]) -> Vec<[usize; 3]> {
    let mut out = vec![dims];
    let mut d = dims;
    while !is_coarsest(d) {
        d = d.map(|n| n.div_ceil(2));
        out.push(d);
    }
    out
}
