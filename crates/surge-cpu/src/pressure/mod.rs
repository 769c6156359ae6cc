//! Pressure Poisson solvers (pass 9 of docs/ARCHITECTURE.md, "The step"; the system is in
//! docs/NUMERICS.md, "Pressure projection").
//!
//! The system is stored the way Bridson (2015, §5.3) stores it: per cell a diagonal and the three
//! couplings to the `+x`, `+y`, `+z` neighbours. Row `c` reads
//!
//! ```text
//! diag[c]·p[c] − plus_x[c]·p[c+x] − plus_x[c−x]·p[c−x] − plus_y[c]·p[c+y] − … = b[c]
//! ```
//!
//! Cells with `diag == 0` are not unknowns (air, solid): their pressure is 0 and they are never
//! written. The matrix is unscaled (unit Laplacian in cells); the caller scales the right-hand side
//! so that the solution is the pressure in Pa. A Dirichlet neighbour adds its weight to `diag` only
//! (1 for p = 0 at the air cell's centre, 1/θ for a ghost-fluid surface at fraction θ); a solid
//! neighbour adds nothing (∂p/∂n = 0).
//!
//! Vectors are `f64` on the CPU: this backend is the accurate reference the GPU is compared with,
//! and a relative residual of 1e-5 on a 128×64×64 grid needs more than `f32` sums. Every reduction
//! sums fixed-size chunks in a fixed order, so results do not depend on the rayon thread count
//! (MIC(0)'s `z·r` is summed along its sweeps instead, in parts fixed by the system: see `pcg.rs`).
//!
//! Beyond "0 where either is not an unknown", the couplings are 0 across the domain boundary too:
//! `plus_x` of the last cell of every x-row, `plus_y` of the last row of every z-slab and `plus_z`
//! of the last slab (there is no neighbour there). [`PoissonSystem::rebuild`] produces such
//! systems; a system built by hand must keep to it, since the solvers read the flat neighbour index
//! without re-checking the grid position away from the first and last z-slab.
//!
//! # Layout of the work
//!
//! Every pass walks x-rows (fixed `j`, `k`) and, in each row, only the span from its first to its
//! last unknown: air and solid cells outside the span are never touched, which matters for a dam
//! break where four fifths of the grid is air. Parallel passes split the grid into chunks of whole
//! rows of about [`CHUNK_CELLS`] cells (the split depends on the grid only). A reduction sums each
//! chunk in a fixed order and adds the chunk sums sequentially, so dot products are bit-identical
//! whatever the thread count; max-norms need no such care.

mod jacobi;
mod mgpcg;
mod pcg;
mod rbgs;

pub use mgpcg::level_dims as multigrid_levels;

use std::ops::Range;

use rayon::prelude::*;
use surge_core::{CellType, Grid, PressureSolver};

/// Cells per reduction chunk, rounded down to whole x-rows (at least one). Fixed, so the partial
/// sums of a reduction, and the order in which they are added, depend on the grid only.
pub const CHUNK_CELLS: usize = 4096;

/// Least work, in cells, worth handing to another rayon thread. A fork-join costs some 10–20 µs
/// (waking a sleeping worker), as much as a sweep over ~10⁴ cells, so small systems (a 62×30×30 dam
/// break has ~10⁴ unknowns) run each pass on the calling thread. Only the grouping of chunks into
/// tasks depends on it, never the chunks themselves, so results are the same either way.
pub(crate) const PAR_MIN_CELLS: usize = 16_384;

/// How many items of `cells_per_item` cells make one parallel task of at least [`PAR_MIN_CELLS`].
#[inline]
pub(crate) fn min_items(cells_per_item: usize) -> usize {
    PAR_MIN_CELLS.div_ceil(cells_per_item.max(1)).max(1)
}

/// The pressure system of one substep, see the module docs for the row layout.
#[derive(Clone, Debug, Default)]
pub struct PoissonSystem {
    /// Cells along x, y and z.
    pub dims: [usize; 3],
    /// Diagonal of each row; 0 marks a cell that is not an unknown.
    pub diag: Vec<f32>,
    /// Coupling (negated off-diagonal, ≥ 0) between cell `c` and `c + x̂`; 0 where either is not an
    /// unknown.
    pub plus_x: Vec<f32>,
    /// Coupling between cell `c` and `c + ŷ`.
    pub plus_y: Vec<f32>,
    /// Coupling between cell `c` and `c + ẑ`.
    pub plus_z: Vec<f32>,
}

/// Settings of one solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveParams {
    /// Which solver.
    pub method: PressureSolver,
    /// Stop once `‖b − Ap‖∞ ≤ tolerance·‖b‖∞`.
    pub tolerance: f64,
    /// Iteration cap; the report says when it was hit.
    pub max_iterations: u32,
    /// SOR factor of `rbgs`; `None` uses `2/(1 + sin(π/n))`, n the largest dimension.
    pub sor_omega: Option<f64>,
}

/// Outcome of one solve.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SolveReport {
    /// Iterations taken (sweeps for Jacobi/RBGS, CG iterations for PCG and MGPCG).
    pub iterations: u32,
    /// Final relative residual `‖b − Ap‖∞ / ‖b‖∞` (0 when b = 0).
    pub residual: f64,
    /// Whether `residual ≤ tolerance` was reached.
    pub converged: bool,
}

/// Work vectors reused from substep to substep (part of the scratch set), so a solve allocates
/// nothing once warmed up.
#[derive(Clone, Debug, Default)]
pub struct SolverWorkspace {
    /// Per-cell `f64` vectors; each solver takes the first few it needs, resized to the cell count.
    pub(crate) vectors: Vec<Vec<f64>>,
    /// Strides and unknown spans of the system being solved.
    pub(crate) layout: Layout,
    /// One partial sum per chunk of a reduction.
    pub(crate) sums: Vec<f64>,
    /// The MIC(0) factor of `pcg` (`1/e_c` per cell, see `pcg.rs`).
    pub(crate) precon: Vec<f64>,
    /// The separator slab of `pcg`'s MIC(0) ordering, if it splits the system (see `pcg.rs`).
    pub(crate) precon_separator: Option<usize>,
    /// The multigrid hierarchy of `mgpcg` (see `mgpcg.rs`).
    pub(crate) multigrid: mgpcg::Multigrid,
}

impl SolverWorkspace {
    /// Refreshes the layout for `system` and makes sure at least `count` vectors of `system.len()`
    /// entries exist. Allocates only when the grid grew or on first use.
    pub(crate) fn prepare(&mut self, system: &PoissonSystem, count: usize) {
        self.layout.update(system);
        let n = system.len();
        if self.vectors.len() < count {
            self.vectors.resize_with(count, Vec::new);
        }
        for v in &mut self.vectors[..count] {
            if v.len() != n {
                v.resize(n, 0.0);
            }
        }
        if self.sums.capacity() < self.layout.strides.chunks {
            self.sums
                .reserve(self.layout.strides.chunks - self.sums.len());
        }
    }
}

/// Grid strides and the fixed chunking of parallel passes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Strides {
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Cells along z.
    pub nz: usize,
    /// Cells in a z-slab, `nx·ny`.
    pub nxy: usize,
    /// Cells in all.
    pub n: usize,
    /// x-rows in all, `ny·nz`.
    pub rows: usize,
    /// x-rows per chunk.
    pub rows_per_chunk: usize,
    /// Number of chunks.
    pub chunks: usize,
}

impl Strides {
    /// Strides of a grid of `dims` cells.
    pub fn new(dims: [usize; 3]) -> Self {
        let [nx, ny, nz] = dims;
        let rows = ny * nz;
        let rows_per_chunk = (CHUNK_CELLS / nx.max(1)).max(1);
        Self {
            nx,
            ny,
            nz,
            nxy: nx * ny,
            n: nx * ny * nz,
            rows,
            rows_per_chunk,
            chunks: rows.div_ceil(rows_per_chunk),
        }
    }

    /// Cells in a chunk (the last one may be shorter); the length for `par_chunks_mut`.
    #[inline]
    pub fn chunk_len(&self) -> usize {
        (self.rows_per_chunk * self.nx).max(1)
    }

    /// The rows of chunk `ci`.
    #[inline]
    pub fn chunk_rows(&self, ci: usize) -> Range<usize> {
        let start = ci * self.rows_per_chunk;
        start..(start + self.rows_per_chunk).min(self.rows)
    }
}

/// Where the unknowns are: per x-row the span `[first, last + 1)` of its unknown cells in `i`.
#[derive(Clone, Debug, Default)]
pub(crate) struct Layout {
    /// Strides of the system's grid.
    pub strides: Strides,
    /// Span of unknowns of each row, `(start, end)` in `i`; `start == end` when the row has none.
    pub spans: Vec<(usize, usize)>,
    /// Number of unknowns (cells with `diag != 0`).
    pub unknowns: usize,
    /// Chunks per parallel task (`with_min_len`) for passes over the spans, so that a task has
    /// about [`PAR_MIN_CELLS`] cells of work.
    pub min_chunks: usize,
}

impl Layout {
    /// Recomputes strides and spans for `system` (one parallel pass over the diagonal).
    pub fn update(&mut self, system: &PoissonSystem) {
        let st = Strides::new(system.dims);
        self.strides = st;
        self.spans.resize(st.rows, (0, 0));
        if st.n == 0 {
            self.unknowns = 0;
            self.min_chunks = 1;
            return;
        }
        let diag = &system.diag;
        // Scanning a cell is far cheaper than a stencil, hence the larger tasks.
        let scan_min = min_items(st.chunk_len() / 4);
        let (unknowns, span_cells) = self
            .spans
            .par_chunks_mut(st.rows_per_chunk)
            .enumerate()
            .with_min_len(scan_min)
            .map(|(ci, spans)| {
                let (mut count, mut cells) = (0, 0);
                for (row, span) in st.chunk_rows(ci).zip(spans.iter_mut()) {
                    let row_cells = &diag[row * st.nx..(row + 1) * st.nx];
                    let first = row_cells.iter().position(|&d| d != 0.0);
                    *span = match first {
                        Some(a) => {
                            // Some whenever `position` found one; `a` keeps the span non-empty
                            // regardless.
                            let e = row_cells.iter().rposition(|&d| d != 0.0).unwrap_or(a) + 1;
                            count += row_cells[a..e].iter().filter(|&&d| d != 0.0).count();
                            cells += e - a;
                            (a, e)
                        }
                        None => (0, 0),
                    };
                }
                (count, cells)
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        self.unknowns = unknowns;
        // Average span cells per chunk decides how many chunks make a task.
        self.min_chunks = min_items(span_cells / st.chunks.max(1));
    }

    /// Calls `f(offset_in_chunk, cell, len)` for each non-empty span of chunk `ci`: the span covers
    /// cells `cell..cell + len`, which sit at `offset_in_chunk..` in the chunk's slice.
    #[inline(always)]
    pub fn for_spans(&self, ci: usize, mut f: impl FnMut(usize, usize, usize)) {
        let st = &self.strides;
        let base = ci * st.rows_per_chunk * st.nx;
        for row in st.chunk_rows(ci) {
            let (a, e) = self.spans[row];
            if a < e {
                let cell = row * st.nx + a;
                f(cell - base, cell, e - a);
            }
        }
    }
}

/// The larger of `a` and `b`, NaN if either is NaN (so a blown-up solve cannot look converged).
#[inline]
pub(crate) fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || a > b { a } else { b }
}

/// `max |v|` over a slice, NaN if any entry is NaN. Four independent lanes and a separate NaN flag
/// keep the loop free of a serial compare-select chain, so it vectorises.
#[inline]
pub(crate) fn max_abs_slice(v: &[f64]) -> f64 {
    let mut m = [0.0f64; 4];
    let mut nan = false;
    let (v4, rest) = v.split_at(v.len() - v.len() % 4);
    for x in v4.chunks_exact(4) {
        for l in 0..4 {
            let a = x[l].abs();
            nan |= a.is_nan();
            m[l] = if a > m[l] { a } else { m[l] };
        }
    }
    for x in rest {
        let a = x.abs();
        nan |= a.is_nan();
        m[0] = if a > m[0] { a } else { m[0] };
    }
    if nan {
        f64::NAN
    } else {
        m[0].max(m[1]).max(m[2].max(m[3]))
    }
}

/// `Σ a·b` over two equal-length slices with four interleaved partial sums (a fixed function of the
/// slices, so deterministic, and not bound by the latency of one long chain of additions).
#[inline]
pub(crate) fn dot_slice(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let mut acc = [0.0f64; 4];
    let (a4, ar) = a.split_at(len - len % 4);
    let (b4, br) = b.split_at(len - len % 4);
    for (x, y) in a4.chunks_exact(4).zip(b4.chunks_exact(4)) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ar.iter().zip(br) {
        tail += x * y;
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + tail
}

/// `Σ a·b` over the unknown spans, summed chunk by chunk and then over the chunks in order.
pub(crate) fn dot_spans(layout: &Layout, a: &[f64], b: &[f64], sums: &mut Vec<f64>) -> f64 {
    (0..layout.strides.chunks)
        .into_par_iter()
        .with_min_len(layout.min_chunks)
        .map(|ci| {
            let mut acc = 0.0;
            layout.for_spans(ci, |_, cell, len| {
                acc += dot_slice(&a[cell..cell + len], &b[cell..cell + len]);
            });
            acc
        })
        .collect_into_vec(sums);
    sums.iter().sum()
}

/// `Σ v` over the unknown spans (cells outside unknowns hold 0 in every vector this is used on).
pub(crate) fn sum_spans(layout: &Layout, v: &[f64], sums: &mut Vec<f64>) -> f64 {
    (0..layout.strides.chunks)
        .into_par_iter()
        .with_min_len(layout.min_chunks)
        .map(|ci| {
            let mut acc = 0.0;
            layout.for_spans(ci, |_, cell, len| {
                acc += v[cell..cell + len].iter().sum::<f64>();
            });
            acc
        })
        .collect_into_vec(sums);
    sums.iter().sum()
}

/// `max |v|` over the unknown rows.
pub(crate) fn max_abs_unknowns(system: &PoissonSystem, layout: &Layout, v: &[f64]) -> f64 {
    (0..layout.strides.chunks)
        .into_par_iter()
        .with_min_len(layout.min_chunks)
        .map(|ci| {
            let mut m = 0.0f64;
            layout.for_spans(ci, |_, cell, len| {
                let d = &system.diag[cell..cell + len];
                for (x, &d) in v[cell..cell + len].iter().zip(d) {
                    if d != 0.0 {
                        m = nan_max(m, x.abs());
                    }
                }
            });
            m
        })
        .reduce(|| 0.0, nan_max)
}

/// Sets every non-unknown entry of `v` to 0 (a full pass: the solvers promise 0 there and read
/// those entries, times a zero coupling, as neighbours).
pub(crate) fn zero_non_unknowns(system: &PoissonSystem, v: &mut [f64]) {
    let len = system.layout_chunk_len();
    v.par_chunks_mut(len)
        .zip(system.diag.par_chunks(len))
        .with_min_len(FILL_MIN_CHUNKS * min_items(len))
        .for_each(|(v, d)| {
            for (x, &d) in v.iter_mut().zip(d) {
                if d == 0.0 {
                    *x = 0.0;
                }
            }
        });
}

/// Extra factor on [`min_items`] for passes that only fill memory (no arithmetic per cell).
pub(crate) const FILL_MIN_CHUNKS: usize = 4;

/// Sets all of `v` to 0, in parallel.
pub(crate) fn par_zero(v: &mut [f64]) {
    v.par_chunks_mut(CHUNK_CELLS)
        .with_min_len(FILL_MIN_CHUNKS * min_items(CHUNK_CELLS))
        .for_each(|c| c.fill(0.0));
}

/// Copies `src` into `dst` on the unknown spans.
pub(crate) fn copy_spans(layout: &Layout, src: &[f64], dst: &mut [f64]) {
    dst.par_chunks_mut(layout.strides.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .for_each(|(ci, out)| {
            layout.for_spans(ci, |o, cell, len| {
                out[o..o + len].copy_from_slice(&src[cell..cell + len]);
            });
        });
}

/// Walks the cells `a..b` of x-row `row`, calling `f(t, diag, v[c], Σ_n coupling(c, n)·v[n])` with
/// `c = row·nx + a + t`, the sum over the six neighbours.
///
/// Rows away from the first and last z-slab take a path over equal-length sub-slices, free of
/// bounds checks, that reads the flat neighbours `c ± 1`, `c ± nx`, `c ± nx·ny` without asking
/// whether they lie in the grid: the coupling across a domain face is 0 (see the module docs), so a
/// wrapped neighbour is multiplied by 0. The two boundary slabs take a checked path. Both add the
/// terms in the same order (+x, −x, +y, −y, +z, −z).
#[inline(always)]
pub(crate) fn row_stencil(
    system: &PoissonSystem,
    st: &Strides,
    v: &[f64],
    row: usize,
    a: usize,
    b: usize,
    mut f: impl FnMut(usize, f64, f64, f64),
) {
    let (nx, nxy) = (st.nx, st.nxy);
    let (j, k) = (row % st.ny, row / st.ny);
    let s0 = row * nx + a;
    let len = b - a;
    let (dg, px, py, pz) = (&system.diag, &system.plus_x, &system.plus_y, &system.plus_z);
    if k > 0 && k + 1 < st.nz {
        let d = &dg[s0..s0 + len];
        let vc = &v[s0..s0 + len];
        let vxp = &v[s0 + 1..s0 + 1 + len];
        let vxm = &v[s0 - 1..s0 - 1 + len];
        let vyp = &v[s0 + nx..s0 + nx + len];
        let vym = &v[s0 - nx..s0 - nx + len];
        let vzp = &v[s0 + nxy..s0 + nxy + len];
        let vzm = &v[s0 - nxy..s0 - nxy + len];
        let axp = &px[s0..s0 + len];
        let axm = &px[s0 - 1..s0 - 1 + len];
        let ayp = &py[s0..s0 + len];
        let aym = &py[s0 - nx..s0 - nx + len];
        let azp = &pz[s0..s0 + len];
        let azm = &pz[s0 - nxy..s0 - nxy + len];
        for t in 0..len {
            let ns = f64::from(axp[t]) * vxp[t]
                + f64::from(axm[t]) * vxm[t]
                + f64::from(ayp[t]) * vyp[t]
                + f64::from(aym[t]) * vym[t]
                + f64::from(azp[t]) * vzp[t]
                + f64::from(azm[t]) * vzm[t];
            f(t, f64::from(d[t]), vc[t], ns);
        }
    } else {
        for t in 0..len {
            let i = a + t;
            let c = s0 + t;
            let mut ns = 0.0;
            if i + 1 < nx {
                ns += f64::from(px[c]) * v[c + 1];
            }
            if i > 0 {
                ns += f64::from(px[c - 1]) * v[c - 1];
            }
            if j + 1 < st.ny {
                ns += f64::from(py[c]) * v[c + nx];
            }
            if j > 0 {
                ns += f64::from(py[c - nx]) * v[c - nx];
            }
            if k + 1 < st.nz {
                ns += f64::from(pz[c]) * v[c + nxy];
            }
            if k > 0 {
                ns += f64::from(pz[c - nxy]) * v[c - nxy];
            }
            f(t, f64::from(dg[c]), v[c], ns);
        }
    }
}

/// `r = b − A·x` on the unknown spans (0 on gap cells inside a span); returns `‖r‖∞`.
pub(crate) fn residual(
    system: &PoissonSystem,
    layout: &Layout,
    b: &[f64],
    x: &[f64],
    r: &mut [f64],
) -> f64 {
    let st = layout.strides;
    r.par_chunks_mut(st.chunk_len())
        .enumerate()
        .with_min_len(layout.min_chunks)
        .map(|(ci, out)| {
            let mut m = 0.0f64;
            let base = ci * st.rows_per_chunk * st.nx;
            for row in st.chunk_rows(ci) {
                let (a, e) = layout.spans[row];
                if a == e {
                    continue;
                }
                let cell = row * st.nx + a;
                let out = &mut out[cell - base..cell - base + (e - a)];
                let b = &b[cell..cell + (e - a)];
                row_stencil(system, &st, x, row, a, e, |t, d, vc, ns| {
                    let res = if d != 0.0 { b[t] - (d * vc - ns) } else { 0.0 };
                    out[t] = res;
                    m = nan_max(m, res.abs());
                });
            }
            m
        })
        .reduce(|| 0.0, nan_max)
}

impl PoissonSystem {
    /// The system of a MAC grid's cell types: every fluid cell is an unknown; a fluid or air
    /// neighbour adds 1 to the diagonal (air holds p = 0 at its centre), a solid neighbour or a
    /// domain wall adds nothing; fluid–fluid pairs couple with weight 1.
    ///
    /// # Panics
    /// If `cell_type` does not hold one entry per cell of `grid`.
    pub fn from_cell_types(grid: &Grid, cell_type: &[CellType]) -> Self {
        let mut s = Self::default();
        s.rebuild(grid, cell_type);
        s
    }

    /// [`Self::from_cell_types`] reusing this system's storage.
    ///
    /// The weights are those of Bridson (2015, §5.3) in units of the cell Laplacian: the
    /// caller folds `Δt/(ρΔx²)` into the right-hand side.
    ///
    /// # Panics
    /// If `cell_type` does not hold one entry per cell of `grid`.
    pub fn rebuild(&mut self, grid: &Grid, cell_type: &[CellType]) {
        let st = Strides::new(grid.dims);
        assert_eq!(
            cell_type.len(),
            st.n,
            "cell_type has {} entries for a grid of {:?} cells",
            cell_type.len(),
            grid.dims
        );
        self.dims = grid.dims;
        for v in [
            &mut self.diag,
            &mut self.plus_x,
            &mut self.plus_y,
            &mut self.plus_z,
        ] {
            v.resize(st.n, 0.0);
        }
        if st.n == 0 {
            return;
        }
        let (nx, ny, nz, nxy) = (st.nx, st.ny, st.nz, st.nxy);
        // One z-slab per task: the slabs are independent and each reads its neighbours' cell types.
        self.diag
            .par_chunks_mut(nxy)
            .zip(self.plus_x.par_chunks_mut(nxy))
            .zip(self.plus_y.par_chunks_mut(nxy))
            .zip(self.plus_z.par_chunks_mut(nxy))
            .enumerate()
            .with_min_len(min_items(nxy))
            .for_each(|(k, (((diag, px), py), pz))| {
                for j in 0..ny {
                    for i in 0..nx {
                        let c = i + nx * (j + ny * k);
                        let l = i + nx * j;
                        if cell_type[c] != CellType::Fluid {
                            diag[l] = 0.0;
                            px[l] = 0.0;
                            py[l] = 0.0;
                            pz[l] = 0.0;
                            continue;
                        }
                        // Neighbours inside the grid, in the order −x, +x, −y, +y, −z, +z; outside
                        // the grid is a solid wall and drops out.
                        let nbrs = [
                            (i > 0).then(|| c - 1),
                            (i + 1 < nx).then(|| c + 1),
                            (j > 0).then(|| c - nx),
                            (j + 1 < ny).then(|| c + nx),
                            (k > 0).then(|| c - nxy),
                            (k + 1 < nz).then(|| c + nxy),
                        ];
                        let open = nbrs
                            .iter()
                            .flatten()
                            .filter(|&&n| cell_type[n] != CellType::Solid)
                            .count();
                        diag[l] = open as f32;
                        let fluid =
                            |n: Option<usize>| n.is_some_and(|n| cell_type[n] == CellType::Fluid);
                        px[l] = if fluid(nbrs[1]) { 1.0 } else { 0.0 };
                        py[l] = if fluid(nbrs[3]) { 1.0 } else { 0.0 };
                        pz[l] = if fluid(nbrs[5]) { 1.0 } else { 0.0 };
                    }
                }
            });
    }

    /// Number of cells (rows, unknown or not).
    pub fn len(&self) -> usize {
        self.diag.len()
    }

    /// Whether the system has no cells.
    pub fn is_empty(&self) -> bool {
        self.diag.is_empty()
    }

    /// Chunk length of full-grid parallel passes.
    fn layout_chunk_len(&self) -> usize {
        Strides::new(self.dims).chunk_len()
    }

    /// Panics with a message unless the four arrays hold one entry per cell of `dims`.
    fn check_shape(&self) {
        let n = self.dims[0] * self.dims[1] * self.dims[2];
        for (name, v) in [
            ("diag", &self.diag),
            ("plus_x", &self.plus_x),
            ("plus_y", &self.plus_y),
            ("plus_z", &self.plus_z),
        ] {
            assert_eq!(
                v.len(),
                n,
                "PoissonSystem::{name} has {} entries for {:?} cells",
                v.len(),
                self.dims
            );
        }
    }

    /// `out = A·p` on unknown rows (0 elsewhere).
    ///
    /// # Panics
    /// If the system's arrays, `p` or `out` do not hold one entry per cell.
    pub fn apply(&self, p: &[f64], out: &mut [f64]) {
        self.check_shape();
        let st = Strides::new(self.dims);
        assert_eq!(p.len(), st.n, "p has {} entries, system {}", p.len(), st.n);
        assert_eq!(
            out.len(),
            st.n,
            "out has {} entries, system {}",
            out.len(),
            st.n
        );
        if st.n == 0 {
            return;
        }
        out.par_chunks_mut(st.chunk_len())
            .enumerate()
            .with_min_len(min_items(st.chunk_len()))
            .for_each(|(ci, out)| {
                for (r, row) in st.chunk_rows(ci).enumerate() {
                    let out = &mut out[r * st.nx..(r + 1) * st.nx];
                    row_stencil(self, &st, p, row, 0, st.nx, |t, d, vc, ns| {
                        out[t] = if d != 0.0 { d * vc - ns } else { 0.0 };
                    });
                }
            });
    }
}

/// Solves `A·p = b` with the chosen method, starting from the values in `pressure` (warm start) and
/// leaving the solution there. Non-unknown rows of `pressure` are set to 0.
///
/// With `b = 0` on the unknown rows the answer is `p = 0` after 0 iterations. Rows of `rhs` that
/// are not unknowns are ignored.
///
/// # Panics
/// If the system's arrays, `rhs` or `pressure` do not hold one entry per cell.
pub fn solve(
    system: &PoissonSystem,
    rhs: &[f64],
    pressure: &mut [f64],
    params: &SolveParams,
    work: &mut SolverWorkspace,
) -> SolveReport {
    system.check_shape();
    let n = system.len();
    assert_eq!(rhs.len(), n, "rhs has {} entries, system {n}", rhs.len());
    assert_eq!(
        pressure.len(),
        n,
        "pressure has {} entries, system {n}",
        pressure.len()
    );
    let unknowns = || system.diag.iter().filter(|&&d| d != 0.0).count();
    let method = match params.method {
        PressureSolver::Auto => params.method.on_cpu(unknowns()),
        m => m,
    };
    match method {
        PressureSolver::Jacobi => jacobi::solve(system, rhs, pressure, params, work),
        PressureSolver::Rbgs => rbgs::solve(system, rhs, pressure, params, work),
        // `on_cpu` never answers `Auto`.
        PressureSolver::Pcg | PressureSolver::Auto => {
            pcg::solve(system, rhs, pressure, params, work)
        }
        PressureSolver::Mgpcg => mgpcg::solve(system, rhs, pressure, params, work),
    }
}

/// MIC(0)-PCG ([`PressureSolver::Pcg`]) on a system known to be symmetric positive definite, such
/// as the viscosity system `I + νΔt·L` (`crate::viscosity`): as [`solve`], without the test for a
/// singular all-Neumann system (which a large `νΔt` would fool) and its mean projection.
/// `params.method` is ignored.
///
/// # Panics
/// If the system's arrays, `rhs` or `x` do not hold one entry per cell.
pub fn solve_definite(
    system: &PoissonSystem,
    rhs: &[f64],
    x: &mut [f64],
    params: &SolveParams,
    work: &mut SolverWorkspace,
) -> SolveReport {
    system.check_shape();
    let n = system.len();
    assert_eq!(rhs.len(), n, "rhs has {} entries, system {n}", rhs.len());
    assert_eq!(x.len(), n, "x has {} entries, system {n}", x.len());
    pcg::solve_checked(system, rhs, x, params, work, true)
}

/// Common start of every solver: refreshes the workspace (`count` vectors), zeroes the non-unknown
/// rows of `pressure` and returns `‖b‖∞` over the unknown rows. When that is 0 it also zeroes
/// `pressure` entirely: the answer is `p = 0`.
pub(crate) fn begin(
    system: &PoissonSystem,
    rhs: &[f64],
    pressure: &mut [f64],
    work: &mut SolverWorkspace,
    count: usize,
) -> f64 {
    work.prepare(system, count);
    let bnorm = max_abs_unknowns(system, &work.layout, rhs);
    if bnorm == 0.0 {
        par_zero(pressure);
    } else {
        zero_non_unknowns(system, pressure);
    }
    bnorm
}

#[cfg(test)]
mod tests {
    use super::*;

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

    fn random_types(dims: [usize; 3], seed: u64) -> Vec<CellType> {
        (0..dims[0] * dims[1] * dims[2])
            .map(|c| match hash(seed ^ ((c as u64) << 8)) % 5 {
                0 => CellType::Air,
                1 => CellType::Solid,
                _ => CellType::Fluid,
            })
            .collect()
    }

    #[test]
    fn rebuild_follows_the_cell_rules() {
        let dims = [5, 4, 3];
        let grid = Grid::new(dims, 0.1);
        let types = random_types(dims, 7);
        let sys = PoissonSystem::from_cell_types(&grid, &types);
        let at = |i: i64, j: i64, k: i64| -> CellType {
            if i < 0 || j < 0 || k < 0 || i >= 5 || j >= 4 || k >= 3 {
                CellType::Solid
            } else {
                types[grid.cell_index(i as usize, j as usize, k as usize)]
            }
        };
        for k in 0..3i64 {
            for j in 0..4i64 {
                for i in 0..5i64 {
                    let c = grid.cell_index(i as usize, j as usize, k as usize);
                    let me = at(i, j, k);
                    let nb = [
                        at(i - 1, j, k),
                        at(i + 1, j, k),
                        at(i, j - 1, k),
                        at(i, j + 1, k),
                        at(i, j, k - 1),
                        at(i, j, k + 1),
                    ];
                    let fluid = me == CellType::Fluid;
                    let want_diag = if fluid {
                        nb.iter().filter(|&&t| t != CellType::Solid).count() as f32
                    } else {
                        0.0
                    };
                    let couple = |t: CellType| {
                        if fluid && t == CellType::Fluid {
                            1.0
                        } else {
                            0.0
                        }
                    };
                    assert_eq!(sys.diag[c], want_diag, "diag at {i},{j},{k}");
                    assert_eq!(sys.plus_x[c], couple(nb[1]), "plus_x at {i},{j},{k}");
                    assert_eq!(sys.plus_y[c], couple(nb[3]), "plus_y at {i},{j},{k}");
                    assert_eq!(sys.plus_z[c], couple(nb[5]), "plus_z at {i},{j},{k}");
                }
            }
        }
        // Rebuilding into the same storage for other types gives the same as building afresh.
        let types2 = random_types(dims, 8);
        let mut again = sys.clone();
        again.rebuild(&grid, &types2);
        let fresh = PoissonSystem::from_cell_types(&grid, &types2);
        assert_eq!(again.diag, fresh.diag);
        assert_eq!(again.plus_x, fresh.plus_x);
    }

    /// A·p against a plain triple loop over (i, j, k) with explicit neighbour checks, on a grid
    /// with more than 2 z-slabs (so the unchecked interior path runs) and more than one chunk.
    #[test]
    fn apply_matches_a_plain_stencil() {
        let dims = [70, 9, 6];
        let grid = Grid::new(dims, 0.1);
        let types = random_types(dims, 3);
        let sys = PoissonSystem::from_cell_types(&grid, &types);
        let n = grid.cell_count();
        let p: Vec<f64> = (0..n as u64).map(|c| unit(c) - 0.5).collect();
        let mut out = vec![f64::NAN; n];
        sys.apply(&p, &mut out);
        let [nx, ny, nz] = dims;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let c = grid.cell_index(i, j, k);
                    let mut want = f64::from(sys.diag[c]) * p[c];
                    if i + 1 < nx {
                        want -= f64::from(sys.plus_x[c]) * p[c + 1];
                    }
                    if i > 0 {
                        want -= f64::from(sys.plus_x[c - 1]) * p[c - 1];
                    }
                    if j + 1 < ny {
                        want -= f64::from(sys.plus_y[c]) * p[c + nx];
                    }
                    if j > 0 {
                        want -= f64::from(sys.plus_y[c - nx]) * p[c - nx];
                    }
                    if k + 1 < nz {
                        want -= f64::from(sys.plus_z[c]) * p[c + nx * ny];
                    }
                    if k > 0 {
                        want -= f64::from(sys.plus_z[c - nx * ny]) * p[c - nx * ny];
                    }
                    if sys.diag[c] == 0.0 {
                        want = 0.0;
                    }
                    assert!(
                        (out[c] - want).abs() <= 1e-12,
                        "A·p at {i},{j},{k}: {} vs {want}",
                        out[c]
                    );
                }
            }
        }
    }

    #[test]
    fn spans_cover_exactly_the_unknowns() {
        let dims = [9, 5, 4];
        let grid = Grid::new(dims, 0.1);
        let sys = PoissonSystem::from_cell_types(&grid, &random_types(dims, 11));
        let mut layout = Layout::default();
        layout.update(&sys);
        let mut count = 0;
        for row in 0..layout.strides.rows {
            let (a, e) = layout.spans[row];
            for i in 0..9 {
                let unknown = sys.diag[row * 9 + i] != 0.0;
                count += usize::from(unknown);
                if unknown {
                    assert!(a <= i && i < e, "row {row}: cell {i} outside span {a}..{e}");
                }
            }
            if a < e {
                assert!(sys.diag[row * 9 + a] != 0.0 && sys.diag[row * 9 + e - 1] != 0.0);
            }
        }
        assert_eq!(layout.unknowns, count);
    }

    #[test]
    fn max_abs_slice_finds_the_max_and_propagates_nan() {
        for len in [0usize, 1, 3, 4, 5, 17] {
            let v: Vec<f64> = (0..len as u64).map(|x| unit(x) - 0.5).collect();
            let plain = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert_eq!(max_abs_slice(&v), plain);
            for bad in 0..len {
                let mut w = v.clone();
                w[bad] = f64::NAN;
                assert!(max_abs_slice(&w).is_nan(), "len {len}, NaN at {bad}");
            }
        }
    }

    #[test]
    fn dot_slice_matches_a_plain_sum_closely() {
        for len in [0usize, 1, 3, 4, 5, 17] {
            let a: Vec<f64> = (0..len as u64).map(unit).collect();
            let b: Vec<f64> = (0..len as u64).map(|x| unit(x + 100)).collect();
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((dot_slice(&a, &b) - plain).abs() <= 1e-14 * (1.0 + plain.abs()));
        }
    }

    /// `auto` runs exactly MIC(0)-PCG below the crossover and exactly MGPCG from it up.
    #[test]
    fn auto_picks_pcg_then_mgpcg_by_unknown_count() {
        // A tank: liquid below, one air layer on top. 29³ fluid cells lie just above the
        // crossover, 20³ well below it.
        for (n, want) in [(20, PressureSolver::Pcg), (29, PressureSolver::Mgpcg)] {
            let dims = [n, n + 1, n];
            let grid = Grid::new(dims, 0.1);
            let types: Vec<CellType> = (0..grid.cell_count())
                .map(|c| {
                    if c / n % (n + 1) == n {
                        CellType::Air
                    } else {
                        CellType::Fluid
                    }
                })
                .collect();
            let system = PoissonSystem::from_cell_types(&grid, &types);
            let unknowns = system.diag.iter().filter(|&&d| d != 0.0).count();
            assert_eq!(unknowns, n * n * n);
            assert_eq!(PressureSolver::Auto.on_cpu(unknowns), want, "{n}³");
            let rhs: Vec<f64> = (0..system.len())
                .map(|c| {
                    if system.diag[c] != 0.0 {
                        unit(c as u64) - 0.5
                    } else {
                        0.0
                    }
                })
                .collect();
            let run = |method| {
                let params = SolveParams {
                    method,
                    tolerance: 1e-5,
                    max_iterations: 500,
                    sor_omega: None,
                };
                let mut p = vec![0.0; system.len()];
                let report = solve(
                    &system,
                    &rhs,
                    &mut p,
                    &params,
                    &mut SolverWorkspace::default(),
                );
                assert!(report.converged, "{method:?} {n}³: {report:?}");
                (p, report)
            };
            let (auto_p, auto_report) = run(PressureSolver::Auto);
            let (want_p, want_report) = run(want);
            assert_eq!(auto_report, want_report, "{n}³");
            assert!(auto_p == want_p, "{n}³: auto differs from {want:?}");
        }
    }
}
