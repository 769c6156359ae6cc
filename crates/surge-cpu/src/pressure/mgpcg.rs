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
//! child is one, else Neumann (McAdams et al. 2010, §4; docs/NUMERICS.md, "Pressure projection").
//! On the fine level the class is read off the matrix, which does not store the cell types: a cell
//! with `diag ≠ 0` is an unknown; any other cell is Dirichlet when it neighbours an unknown whose
//! diagonal exceeds the sum of its couplings (that unknown has a Dirichlet neighbour), else
//! Neumann. On a system built from cell types this finds every air cell next to the liquid; it also
//! calls Dirichlet a solid cell next to a surface cell (one with an air neighbour) and Neumann an
//! air cell that touches no liquid. Both only make the hierarchy slightly different from the
//! cell-type rule: the preconditioner stays symmetric positive definite and the solution is the
//! same.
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
//! Why piecewise constant (McAdams et al. use trilinear prolongation): its Galerkin coarse
//! matrix keeps the 7-point structure (trilinear prolongation would give 27-point coarse stencils,
//! or a rediscretisation that is not `PᵀAP`), it needs no interpolation weights at walls and free
//! surfaces, and it costs one pass each way. Its known defect: a piecewise-constant function jumps
//! by `2h·∇u` once per coarse cell where the smooth one changes by `h·∇u` twice, so `PᵀAP` puts
//! twice the energy on smooth errors and the Galerkin correction is half what it should be. The
//! rediscretised coarse operator (unit Laplacian on cells of size 2h) is `PᵀAP/4`, and the
//! consistent coarse right-hand side is `(2h/h)²·mean = Σ/2` of the children, i.e. `α = 2` on
//! `PᵀAP` ([`OVERCORRECTION`], also the best of the values measured); over-correcting this way is
//! the usual fix of aggregation multigrid (Braess 1995).
//!
//! # Smoothing and the coarsest level
//! Red-black Gauss–Seidel over-relaxed by [`SMOOTH_OMEGA`]: [`PRE_SWEEPS`] sweeps (red then black)
//! before the coarse correction and [`POST_SWEEPS`] after it in the reverse colour order (black
//! then red). Each colour update is self-adjoint in the A-inner product, so the post-smoother is
//! the adjoint of the pre-smoother and the V-cycle is a symmetric operator; it is positive definite
//! since the smoother converges and the coarse correction is `P·(SPD)·Pᵀ` (by induction from an
//! SPD coarsest solve): what CG needs. As in `rbgs.rs`, a half-sweep reads one buffer and writes
//! the other.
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
/// Over-relaxation of the smoother. Each colour update `x ← x + ω·D_c⁻¹(b − A·x)` is self-adjoint
/// in the A-inner product for any ω, and the smoother converges for 0 < ω < 2, so the V-cycle
/// stays symmetric positive definite. Measured (random b to 1e-5 on the tank and dam break at 32³
/// to 128³): ω = 1.15 takes 0–1 CG iteration fewer than plain Gauss–Seidel (53 vs 57 over the
/// eight cases of `mgpcg_vs_pcg_timing`), ω = 1.3 none fewer.
const SMOOTH_OMEGA: f64 = 1.15;
/// Scale α of the restriction `α·Pᵀ` on the Galerkin coarse matrix `PᵀAP` (see the module docs).
/// Measured over the eight cases of `mgpcg_vs_pcg_timing`: α = 2 takes 53 CG iterations in all,
/// α = 1.6 59, α = 2.5 73.
pub(crate) const OVERCORRECTION: f64 = 2.0;
/// The coarsest level has at most this many cells on its shortest axis.
pub(crate) const COARSEST_AXIS: usize = 8;
/// Largest `cells·band²` (the flops of the banded factorisation) a coarsest level may have.
pub(crate) const COARSEST_BAND_WORK: usize = 1 << 21;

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
    /// `1/diag` (0 off the unknowns).
    inv: Vec<f64>,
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
    /// First-pass flags of [`classify_fine`].
    fine_flags: Vec<u8>,
    /// Second buffer of the fine smoother.
    fine_tmp: Vec<f64>,
    /// `1/diag` of the fine system (0 off the unknowns).
    fine_inv: Vec<f64>,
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

/// Flag of [`classify_fine`]'s first pass: not an unknown.
const FLAG_NONE: u8 = 0;
/// Flag: an unknown whose diagonal is the sum of its couplings.
const FLAG_UNKNOWN: u8 = 1;
/// Flag: an unknown with a Dirichlet contribution (diagonal above the sum of its couplings).
const FLAG_EXCESS: u8 = 2;

/// Classes of the fine cells read off the matrix (see the module docs) and `1/diag` of the
/// unknowns, in two passes of one z-slab per task that visit only the unknown spans and their
/// neighbourhood. The first pass flags the unknowns with a Dirichlet contribution (and writes
/// `inv` on the spans; `inv` is read nowhere else); the second makes every cell that is not an
/// unknown Dirichlet if it neighbours such an unknown.
fn classify_fine(
    system: &PoissonSystem,
    layout: &Layout,
    flags: &mut Vec<u8>,
    class: &mut Vec<u8>,
    inv: &mut Vec<f64>,
) {
    let st = layout.strides;
    flags.resize(st.n, FLAG_NONE);
    class.resize(st.n, NEUMANN);
    inv.resize(st.n, 0.0);
    if st.n == 0 {
        return;
    }
    let (nx, ny, nz, nxy) = (st.nx, st.ny, st.nz, st.nxy);
    let (dg, px, py, pz) = (&system.diag, &system.plus_x, &system.plus_y, &system.plus_z);
    let f = |v: &[f32], c: usize| f64::from(v[c]);
    let spans = &layout.spans;
    let slab_min = min_items(nxy);
    flags
        .par_chunks_mut(nxy)
        .zip(inv.par_chunks_mut(nxy))
        .enumerate()
        .with_min_len(slab_min)
        .for_each(|(k, (slab, inv))| {
            slab.fill(FLAG_NONE);
            for j in 0..ny {
                let (a, e) = spans[j + ny * k];
                for i in a..e {
                    let c = i + nx * (j + ny * k);
                    let l = i + nx * j;
                    let d = f(dg, c);
                    if d == 0.0 {
                        inv[l] = 0.0;
                        continue;
                    }
                    inv[l] = 1.0 / d;
                    let mut sum = 0.0;
                    if i + 1 < nx {
                        sum += f(px, c);
                    }
                    if i > 0 {
                        sum += f(px, c - 1);
                    }
                    if j + 1 < ny {
                        sum += f(py, c);
                    }
                    if j > 0 {
                        sum += f(py, c - nx);
                    }
                    if k + 1 < nz {
                        sum += f(pz, c);
                    }
                    if k > 0 {
                        sum += f(pz, c - nxy);
                    }
                    slab[l] = if d - sum > EXCESS_FRACTION * d {
                        FLAG_EXCESS
                    } else {
                        FLAG_UNKNOWN
                    };
                }
            }
        });
    let flags = &flags[..];
    class
        .par_chunks_mut(nxy)
        .enumerate()
        .with_min_len(slab_min)
        .for_each(|(k, slab)| {
            slab.fill(NEUMANN);
            for j in 0..ny {
                let row = j + ny * k;
                // A Dirichlet cell neighbours an unknown: in this row's span (or next to it), or
                // in the span of the row beside it in y or z. Outside that range all is Neumann.
                let mut lo = usize::MAX;
                let mut hi = 0;
                let mut widen = |r: usize, pad: usize| {
                    let (a, e) = spans[r];
                    if a < e {
                        lo = lo.min(a.saturating_sub(pad));
                        hi = hi.max((e + pad).min(nx));
                    }
                };
                widen(row, 1);
                if j > 0 {
                    widen(row - 1, 0);
                }
                if j + 1 < ny {
                    widen(row + 1, 0);
                }
                if k > 0 {
                    widen(row - ny, 0);
                }
                if k + 1 < nz {
                    widen(row + ny, 0);
                }
                let base = nx * row;
                for i in lo..hi {
                    let c = base + i;
                    let excess = |n: usize| flags[n] == FLAG_EXCESS;
                    slab[i + nx * j] = if flags[c] != FLAG_NONE {
                        UNKNOWN
                    } else if (i > 0 && excess(c - 1))
                        || (i + 1 < nx && excess(c + 1))
                        || (j > 0 && excess(c - nx))
                        || (j + 1 < ny && excess(c + nx))
                        || (k > 0 && excess(c - nxy))
                        || (k + 1 < nz && excess(c + nxy))
                    {
                        DIRICHLET
                    } else {
                        NEUMANN
                    };
                }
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
    inverse_diagonal(&coarse.system, &coarse.layout, &mut coarse.inv);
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
            for (w, &dj) in row[t0..].iter_mut().zip(&self.dinv[i + t0 - band..i]) {
                d -= *w * *w * dj;
                *w *= dj;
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

/// `1/diag` of each unknown on the spans of `layout` (0 on the gaps; the smoother multiplies
/// instead of dividing, and reads `inv` on the spans only).
fn inverse_diagonal(system: &PoissonSystem, layout: &Layout, inv: &mut Vec<f64>) {
    inv.resize(system.len(), 0.0);
    let st = layout.strides;
    inv.par_chunks_mut(st.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .for_each(|(ci, out)| {
            layout.for_spans(ci, |o, cell, len| {
                for (v, &d) in out[o..o + len]
                    .iter_mut()
                    .zip(&system.diag[cell..cell + len])
                {
                    *v = if d != 0.0 { 1.0 / f64::from(d) } else { 0.0 };
                }
            });
        });
}

/// Half a Gauss–Seidel sweep: unknowns of colour `colour` (0 red: `i + j + k` even, 1 black) of
/// `src` move [`SMOOTH_OMEGA`] of the way to the value that solves their row from their
/// neighbours, `(b_c + Σ_n coupling·x_n)/diag_c`; the other cells are copied, into `dst` (`inv`
/// holds `1/diag`, 0 on the non-unknowns, which therefore come out 0). With `from_zero`, `src` is
/// taken to be 0 and not read.
#[allow(
    clippy::too_many_arguments,
    reason = "a level's system, its vectors and the colour"
)]
fn half_sweep(
    system: &PoissonSystem,
    layout: &Layout,
    inv: &[f64],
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
                let inv = &inv[cell..cell + (e - a)];
                if from_zero {
                    for (t, o) in out.iter_mut().enumerate() {
                        *o = if (t + shift) & 1 == 0 {
                            SMOOTH_OMEGA * b[t] * inv[t]
                        } else {
                            0.0
                        };
                    }
                    continue;
                }
                // Outside the unknowns `src` is 0 (and `inv` too), so a copied gap cell stays 0.
                row_stencil(system, &st, src, row, a, e, |t, _, vc, ns| {
                    out[t] = if (t + shift) & 1 == 0 {
                        vc + SMOOTH_OMEGA * ((b[t] + ns) * inv[t] - vc)
                    } else {
                        vc
                    };
                });
            }
        });
}

/// Pre-smoothing from `x = 0`: [`PRE_SWEEPS`] sweeps, red then black; the result is in `x`.
fn pre_smooth(
    system: &PoissonSystem,
    layout: &Layout,
    inv: &[f64],
    b: &[f64],
    x: &mut [f64],
    tmp: &mut [f64],
) {
    for sweep in 0..PRE_SWEEPS {
        half_sweep(system, layout, inv, b, x, tmp, 0, sweep == 0);
        half_sweep(system, layout, inv, b, tmp, x, 1, false);
    }
}

/// Post-smoothing: [`POST_SWEEPS`] sweeps, black then red (the adjoint of [`pre_smooth`]).
fn post_smooth(
    system: &PoissonSystem,
    layout: &Layout,
    inv: &[f64],
    b: &[f64],
    x: &mut [f64],
    tmp: &mut [f64],
) {
    for _ in 0..POST_SWEEPS {
        half_sweep(system, layout, inv, b, x, tmp, 1, false);
        half_sweep(system, layout, inv, b, tmp, x, 0, false);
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
    fn build(&mut self, system: &PoissonSystem, layout: &Layout) {
        self.fine_tmp.resize(system.len(), 0.0);
        par_zero(&mut self.fine_tmp);
        self.used = 0;
        if is_coarsest(system.dims) {
            self.coarsest.factor(system);
            return;
        }
        classify_fine(
            system,
            layout,
            &mut self.fine_flags,
            &mut self.fine_class,
            &mut self.fine_inv,
        );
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
        pre_smooth(system, layout, &self.fine_inv, r, z, &mut self.fine_tmp);
        {
            let c = &mut levels[0];
            restrict_residual(system, layout, r, z, &c.system, &c.layout, &mut c.b);
        }
        for l in 1..used {
            let (done, rest) = levels.split_at_mut(l);
            let f = &mut done[l - 1];
            pre_smooth(&f.system, &f.layout, &f.inv, &f.b, &mut f.x, &mut f.tmp);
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
            post_smooth(&f.system, &f.layout, &f.inv, &f.b, &mut f.x, &mut f.tmp);
        }
        let c = &levels[0];
        prolong_add(system, layout, c.system.dims, &c.x, z);
        post_smooth(system, layout, &self.fine_inv, r, z, &mut self.fine_tmp);
    }
}

impl Preconditioner for Multigrid {
    fn prepare(&mut self, system: &PoissonSystem, layout: &Layout) {
        self.build(system, layout);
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
        false,
    )
}

/// The shape of the multigrid hierarchy of `mgpcg` on a grid of `dims`: the dims of every level,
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;
    use surge_core::{CellType, Grid};

    /// splitmix64, for reproducible test data without a dependency.
    fn hash(x: u64) -> u64 {
        let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [−1, 1).
    fn signed(x: u64) -> f64 {
        (hash(x) >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// Random cell types, mostly fluid, some air and solid.
    fn random_types(dims: [usize; 3], seed: u64) -> Vec<CellType> {
        (0..dims.iter().product::<usize>() as u64)
            .map(|c| match hash(seed ^ (c << 8)) % 8 {
                0 => CellType::Air,
                1 => CellType::Solid,
                _ => CellType::Fluid,
            })
            .collect()
    }

    fn system_of(dims: [usize; 3], types: &[CellType]) -> PoissonSystem {
        PoissonSystem::from_cell_types(&Grid::new(dims, 0.1), types)
    }

    /// Random values on the unknowns of `sys`, 0 elsewhere.
    fn random_on_unknowns(sys: &PoissonSystem, seed: u64) -> Vec<f64> {
        (0..sys.len())
            .map(|c| {
                if sys.diag[c] != 0.0 {
                    signed(seed.wrapping_mul(1_000_003) + c as u64)
                } else {
                    0.0
                }
            })
            .collect()
    }

    #[test]
    fn levels_halve_every_axis_rounding_up() {
        assert_eq!(level_dims([13, 7, 5]), vec![[13, 7, 5], [7, 4, 3]]);
        assert_eq!(
            level_dims([64, 64, 64]),
            vec![[64, 64, 64], [32, 32, 32], [16, 16, 16], [8, 8, 8]]
        );
        // The shortest axis reaches 8 at 16×8×8, whose band work is too large: one more.
        assert_eq!(level_dims([128, 64, 64]).last(), Some(&[8, 4, 4]));
        assert_eq!(level_dims([1, 1, 1]), vec![[1, 1, 1]]);
        // A chain has band 1: factored as it is.
        assert_eq!(level_dims([300, 1, 1]), vec![[300, 1, 1]]);
        for dims in [[256, 128, 128], [97, 33, 61], [500, 9, 9]] {
            let last = *level_dims(dims).last().expect("a level");
            assert!(is_coarsest(last), "{dims:?} → {last:?}");
            assert!(last.iter().copied().min().unwrap_or(0) <= COARSEST_AXIS);
        }
    }

    /// The coarse matrix is `P̃ᵀAP̃` with P̃ the piecewise-constant prolongation onto the coarse
    /// unknowns (checked against a brute-force sum over child pairs), the classes follow the
    /// any-Dirichlet / any-unknown rule, and the result keeps the layout contract (couplings 0
    /// where either side is not an unknown and across the domain faces).
    #[test]
    fn coarse_matrix_is_the_galerkin_product_on_odd_dims() {
        let dims = [13, 9, 7];
        let types = random_types(dims, 5);
        let fine = system_of(dims, &types);
        let (mut flags, mut class, mut inv) = (Vec::new(), Vec::new(), Vec::new());
        let mut layout = Layout::default();
        layout.update(&fine);
        classify_fine(&fine, &layout, &mut flags, &mut class, &mut inv);
        let fs = Strides::new(dims);
        // Every air cell next to the liquid is Dirichlet; every unknown is one.
        for (c, &cl) in class.iter().enumerate() {
            assert_eq!(cl == UNKNOWN, fine.diag[c] != 0.0, "cell {c}");
        }
        let mut level = Level::default();
        coarsen(&fine, &class, &mut level);
        let cd = [7, 5, 4];
        assert_eq!(level.system.dims, cd);
        let cs = Strides::new(cd);
        let parent = |c: usize| {
            let [i, j, k] = [c % fs.nx, (c / fs.nx) % fs.ny, c / fs.nxy];
            (i / 2) + cs.nx * ((j / 2) + cs.ny * (k / 2))
        };
        // Coarse classes by the rule.
        let want_class: Vec<u8> = (0..cs.n)
            .map(|cc| {
                let kids: Vec<usize> = (0..fs.n).filter(|&c| parent(c) == cc).collect();
                if kids.iter().any(|&c| class[c] == DIRICHLET) {
                    DIRICHLET
                } else if kids.iter().any(|&c| class[c] == UNKNOWN) {
                    UNKNOWN
                } else {
                    NEUMANN
                }
            })
            .collect();
        // A coarse unknown whose block is closed by itself drops out; none should here.
        assert_eq!(level.class, want_class);
        // Dense fine matrix entry A[c][m].
        let a = |c: usize, m: usize| -> f64 {
            if fine.diag[c] == 0.0 || fine.diag[m] == 0.0 {
                return 0.0;
            }
            if c == m {
                return f64::from(fine.diag[c]);
            }
            let (lo, hi) = (c.min(m), c.max(m));
            let ilo = lo % fs.nx;
            let jlo = (lo / fs.nx) % fs.ny;
            if hi == lo + 1 && ilo + 1 < fs.nx {
                -f64::from(fine.plus_x[lo])
            } else if hi == lo + fs.nx && jlo + 1 < fs.ny {
                -f64::from(fine.plus_y[lo])
            } else if hi == lo + fs.nxy {
                -f64::from(fine.plus_z[lo])
            } else {
                0.0
            }
        };
        let kids_u = |cc: usize| -> Vec<usize> {
            (0..fs.n)
                .filter(|&c| parent(c) == cc && class[c] == UNKNOWN)
                .collect()
        };
        let galerkin = |p: usize, q: usize| -> f64 {
            let (kp, kq) = (kids_u(p), kids_u(q));
            kp.iter()
                .flat_map(|&c| kq.iter().map(move |&m| (c, m)))
                .map(|(c, m)| a(c, m))
                .sum()
        };
        let mut unknowns = 0;
        for cc in 0..cs.n {
            let [i, j, k] = [cc % cs.nx, (cc / cs.nx) % cs.ny, cc / cs.nxy];
            let sys = &level.system;
            if level.class[cc] != UNKNOWN {
                assert_eq!(sys.diag[cc], 0.0, "coarse {cc}");
                assert_eq!(
                    (sys.plus_x[cc], sys.plus_y[cc], sys.plus_z[cc]),
                    (0.0, 0.0, 0.0)
                );
                continue;
            }
            unknowns += 1;
            assert_eq!(
                f64::from(sys.diag[cc]),
                galerkin(cc, cc),
                "diag at {i},{j},{k}"
            );
            for (axis, (v, n, inside)) in [
                (&sys.plus_x, cc + 1, i + 1 < cs.nx),
                (&sys.plus_y, cc + cs.nx, j + 1 < cs.ny),
                (&sys.plus_z, cc + cs.nxy, k + 1 < cs.nz),
            ]
            .into_iter()
            .enumerate()
            {
                let want = if inside && level.class[n] == UNKNOWN {
                    -galerkin(cc, n)
                } else {
                    0.0
                };
                assert_eq!(
                    f64::from(v[cc]),
                    want,
                    "axis {axis} coupling at {i},{j},{k}"
                );
            }
        }
        assert!(unknowns > 20, "only {unknowns} coarse unknowns");
    }

    /// The banded factorisation solves a positive definite system to round-off, and on a closed
    /// (singular) box pins one cell and still solves a compatible right-hand side.
    #[test]
    fn band_ldlt_solves_exactly_and_pins_a_closed_region() {
        let dims = [7, 5, 4];
        let mut types = random_types(dims, 9);
        types[0] = CellType::Air;
        let sys = system_of(dims, &types);
        let b = random_on_unknowns(&sys, 1);
        let mut f = BandLdlt::default();
        f.factor(&sys);
        let mut x = vec![f64::NAN; sys.len()];
        f.solve(&b, &mut x);
        let mut ax = vec![0.0; sys.len()];
        sys.apply(&x, &mut ax);
        for c in 0..sys.len() {
            if sys.diag[c] != 0.0 {
                assert!(
                    (ax[c] - b[c]).abs() <= 1e-12,
                    "row {c}: {} vs {}",
                    ax[c],
                    b[c]
                );
            } else {
                assert_eq!(x[c], 0.0);
            }
        }

        let closed = system_of(dims, &[CellType::Fluid; 140]);
        let mut b = random_on_unknowns(&closed, 2);
        let mean = b.iter().sum::<f64>() / b.len() as f64;
        b.iter_mut().for_each(|v| *v -= mean);
        f.factor(&closed);
        assert_eq!(
            f.dinv.iter().filter(|&&d| d == 0.0).count(),
            1,
            "one pinned cell"
        );
        f.solve(&b, &mut x);
        closed.apply(&x, &mut ax);
        let worst = ax
            .iter()
            .zip(&b)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(worst <= 1e-11, "closed box residual {worst:e}");
    }

    /// The V-cycle is a symmetric positive definite operator (what CG needs): `u·Mv = v·Mu` to
    /// round-off and `u·Mu > 0`, on a multi-level hierarchy of an odd-sized grid with air, solid
    /// and fluid.
    #[test]
    fn vcycle_is_symmetric_positive_definite() {
        let dims = [37, 21, 19];
        let mut types = random_types(dims, 3);
        for (c, t) in types.iter_mut().enumerate() {
            // A free surface on top of the random pattern.
            if (c / 37) % 21 >= 15 {
                *t = CellType::Air;
            }
        }
        let sys = system_of(dims, &types);
        let mut layout = Layout::default();
        layout.update(&sys);
        let mut mg = Multigrid::default();
        mg.build(&sys, &layout);
        assert!(mg.used >= 2, "{} coarse levels", mg.used);
        let apply = |mg: &mut Multigrid, r: &[f64]| {
            let mut z = vec![0.0; r.len()];
            mg.vcycle(&sys, &layout, r, &mut z);
            z
        };
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
        for seed in 0..4 {
            let u = random_on_unknowns(&sys, 10 + seed);
            let v = random_on_unknowns(&sys, 20 + seed);
            let (mu, mv) = (apply(&mut mg, &u), apply(&mut mg, &v));
            let (umv, vmu) = (dot(&u, &mv), dot(&v, &mu));
            let scale = dot(&u, &mu).abs().max(dot(&v, &mv).abs());
            assert!(
                (umv - vmu).abs() <= 1e-12 * scale,
                "u·Mv {umv:e} vs v·Mu {vmu:e}"
            );
            assert!(dot(&u, &mu) > 0.0 && dot(&v, &mv) > 0.0);
            // Zero outside the unknowns.
            for (c, &m) in mu.iter().enumerate() {
                if sys.diag[c] == 0.0 {
                    assert_eq!(m, 0.0, "cell {c}");
                }
            }
        }
    }

    fn best_ms(reps: usize, mut f: impl FnMut()) -> f64 {
        let mut best = f64::INFINITY;
        for _ in 0..reps {
            let t = Instant::now();
            f();
            best = best.min(t.elapsed().as_secs_f64() * 1e3);
        }
        best
    }

    #[test]
    #[ignore = "timing report, run by hand"]
    fn phase_timing() {
        for (dims, fx, fy) in [
            ([62, 30, 30], 15, 15),
            ([128, 64, 64], 32, 48),
            ([128, 64, 64], 128, 32),
        ] {
            let grid = Grid::new(dims, 0.1);
            let types: Vec<CellType> = (0..grid.cell_count())
                .map(|c| {
                    let [i, j, _] = grid.cell_coords(c);
                    if i < fx && j < fy {
                        CellType::Fluid
                    } else {
                        CellType::Air
                    }
                })
                .collect();
            let sys = PoissonSystem::from_cell_types(&grid, &types);
            let mut layout = Layout::default();
            layout.update(&sys);
            let n = sys.len();
            let b: Vec<f64> = (0..n)
                .map(|c| {
                    if sys.diag[c] != 0.0 {
                        ((c * 7919) % 1000) as f64 / 500.0 - 1.0
                    } else {
                        0.0
                    }
                })
                .collect();
            let mut mg = Multigrid::default();
            let (mut flags, mut class, mut inv) = (Vec::new(), Vec::new(), Vec::new());
            let t_class = best_ms(50, || {
                classify_fine(&sys, &layout, &mut flags, &mut class, &mut inv)
            });
            let t_build = best_ms(20, || mg.build(&sys, &layout));
            let coarsest = mg.levels[mg.used - 1].system.clone();
            let mut f = BandLdlt::default();
            let t_factor = best_ms(5, || f.factor(&coarsest));
            let mut x = vec![0.0; n];
            let mut tmp = vec![0.0; n];
            let inv = mg.fine_inv.clone();
            let t_half = best_ms(20, || {
                half_sweep(&sys, &layout, &inv, &b, &x, &mut tmp, 0, false)
            });
            let t_pre = best_ms(20, || pre_smooth(&sys, &layout, &inv, &b, &mut x, &mut tmp));
            let t_restrict = best_ms(5, || {
                let c = &mut mg.levels[0];
                restrict_residual(&sys, &layout, &b, &x, &c.system, &c.layout, &mut c.b)
            });
            let t_prolong = best_ms(5, || {
                let c = &mg.levels[0];
                prolong_add(&sys, &layout, c.system.dims, &c.x, &mut x)
            });
            let mut z = vec![0.0; n];
            let t_v = best_ms(20, || mg.vcycle(&sys, &layout, &b, &mut z));
            for l in 0..mg.used {
                let lv = &mut mg.levels[l];
                let t_pre = best_ms(5, || {
                    pre_smooth(
                        &lv.system,
                        &lv.layout,
                        &lv.inv,
                        &lv.b,
                        &mut lv.x,
                        &mut lv.tmp,
                    )
                });
                println!(
                    "  level {} {:?}: pre-smooth {t_pre:.3} ms, min_chunks {}, chunks {}",
                    l + 1,
                    lv.system.dims,
                    lv.layout.min_chunks,
                    lv.layout.strides.chunks
                );
            }
            let lv = &mg.levels[mg.used - 1];
            let (cb, mut cx) = (lv.b.clone(), lv.x.clone());
            let t_c = best_ms(5, || mg.coarsest.solve(&cb, &mut cx));
            println!("  coarsest solve {t_c:.3} ms");
            let mut ap = vec![0.0; n];
            let t_apply = best_ms(20, || sys.apply(&x, &mut ap));
            println!(
                "{dims:?} fluid {fx}x{fy}: classify {t_class:.2} build {t_build:.2} (factor {t_factor:.2}) | half-sweep {t_half:.2} pre {t_pre:.2} restrict {t_restrict:.2} prolong {t_prolong:.2} | V-cycle {t_v:.2} | A·p (full grid) {t_apply:.2} ms"
            );
        }
    }
}
