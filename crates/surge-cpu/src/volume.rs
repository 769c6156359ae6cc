//! Pass 12b: volume (density) correction by particle displacement (docs/NUMERICS.md, "Volume
//! correction").
//!
//! FLIP particles drift: they cluster in some cells and thin out in others. After the projection
//! and extrapolation, just before G2P (so that G2P samples the grid where the particles end the
//! substep, and its sample serves as the next advection's first stage), while the particles still
//! sit where binning counted them, this pass solves a second Poisson problem on the substep's
//! pressure system (the same matrix `A`, a density right-hand side) and moves the particles, not
//! their velocities, down its gradient (positional drift correction in the spirit of Kugelstadt et
//! al. 2019's density projection):
//!
//! - a fluid cell holding `n` particles where the seeding put `ppc` has the excess
//!   `e = (n − ppc ∓ DEAD_BAND)/ppc` beyond a dead band of [`DEAD_BAND`] particles either side of
//!   the rest count (0 within it), clamped to `[−MAX_DEFICIT, MAX_EXCESS]` in an *interior* cell
//!   (none of its 6 face neighbours is air; the domain walls count as solid) and to
//!   `[0, MAX_EXCESS]` in a cell beside air: a thinned cell inside the liquid draws particles in,
//!   while a surface cell, legitimately part empty where the surface crosses it, is never pulled
//!   inwards ([`excess`], [`is_interior`]);
//! - `A q = b` with `b_c = κ·e_c·Δx²` (A the unit Laplacian of the pressure system, q = 0 in air,
//!   solved from q = 0 with the scene's pressure solver, to the looser of the scene's tolerance
//!   and [`SOLVE_TOLERANCE`]);
//! - the face displacement `D_f = −(q_hi − q_lo)/Δx` (metres) on faces between a fluid cell and
//!   a fluid or air cell, 0 on walls and faces of solid cells, so the net outflow of `D` from cell
//!   c is `κ·e_c·Δx`: the cell's particles spread over the fraction κ of its excess (or, for
//!   e < 0, draw in the fraction κ of its deficit);
//! - each particle moves by `D` interpolated inside its own cell (linear along each axis between
//!   the cell's two faces of that axis, a divergence-conforming field, so only the cell's own faces
//!   are read and no extrapolation is needed), each component clamped to ±[`MAX_SHIFT`] cells, and
//!   is clamped into the domain as advection does;
//! - with obstacles, particles of a cell with a corner node closer than [`SOLID_CLEARANCE`] cells
//!   to a solid (node φ_s, at the substep's end) stay where they are: a particle moves at most
//!   √3·[`MAX_SHIFT`] cells from its cell, which then cannot reach a solid (φ_s is a distance, or
//!   close to one), so the correction never undoes the obstacles' push-out; and such a cell's
//!   count is left out of the right-hand side ([`volume_rhs`]), as the solid takes part of it.
//!
//! Why signed, and why the dead band (issue 18 item 3; docs/NUMERICS.md, "Volume correction").
//! Measured by the enclosed volume of the surface mesh (`surge-io/tests/surface.rs`, the 32-cell
//! sloshing tank), the liquid keeps its volume uncorrected (0.10 % over the first second) while
//! `Σ min(1, n/ppc)·Δx³` reads up to 7.9 % less: disorder leaves cells over and under the rest
//! count about evenly. The one-sided excess of before (`max(n/ppc − 1, 0)`: only the over-dense
//! spread) answered that misreading by spreading the liquid: +11.7 % in the first second at
//! κ = 0.01, +37 % at κ = 0.1. The signed excess of interior cells balances it: 0.23 % and
//! 0.86 % without a dead band, but over ten seconds the mesh volume then shrinks, by 0.41 % at
//! κ = 0.01, 8.9 % at κ = 0.1 and 20 % at κ = 0.5. The cell counts are then right but the
//! particles sit on the cell faces and walls (measured at κ = 0.5 after ten seconds: a third of
//! them in each eighth of the tank's width beside its two z walls, an eighth at the start): a cell a particle or two off rest is
//! evened out by moving the particles nearest a face across it, they land beside the face, and
//! the next substep trades them back; the counts cannot see where inside a cell the particles
//! sit, the mesh can. Leaving cells within [`DEAD_BAND`] = 2 particles of rest alone stops the
//! trade: over the first second 0.27 % (κ = 0.01) and 1.25 % (κ = 0.1), over ten seconds
//! within 0.33 %, 1.8 % and 1.2 % at κ = 0.01, 0.1 and 0.5 (one particle of dead band: 12.7 % at κ = 0.5, three: 0.96 %, with
//! less reach; the dead band and [`MAX_DEFICIT`] were chosen on this tank, whose particles move
//! in mirror pairs across its two-cell width, and on the collapsing column of
//! `surge-gpu/tests/gpu_volume.rs`). [`MAX_DEFICIT`] = 0.5 measured within noise of 1 (0.27 %
//! and 1.25 % against 0.27 % and 1.25 %; 0.25: 0.27 % and 1.11 %, but 1.7 % at κ = 0.5 over ten
//! seconds); it bounds the pull of a nearly empty interior cell, a pocket of air the liquid closed
//! over the moment one particle enters it.
//!
//! The velocities, and so the momentum and the FLIP history, are untouched; nothing persists
//! between substeps (q starts from 0), so checkpoints carry no extra state. κ = 0 switches the pass
//! off: nothing is solved or moved and the step is the uncorrected one, bit for bit. The counts
//! are integers, so the GPU twin (`shaders/volume.wgsl`, from the binning pass's `cell_count`) sees
//! the same ones; its solve and displacement run in f32, this one's solve in f64. The GPU solves to
//! the scene's tolerance (its pressure pass has one tolerance uniform), tighter than this pass's
//! [`SOLVE_TOLERANCE`]: the two agree to that tolerance, far inside what the twin tests compare.

use glam::Vec3;
use rayon::prelude::*;
use surge_core::{CellType, Grid};

use crate::advect::WALL_MARGIN;
use crate::bin::CellBins;
use crate::pressure::{PoissonSystem, SolveParams, SolveReport, SolverWorkspace, solve};

/// The largest density excess n/ppc − 1 a cell's right-hand side uses (a cell packed three times
/// over spreads as one packed twice).
pub const MAX_EXCESS: f64 = 1.0;

/// The largest displacement of a particle per substep along each axis, cells.
pub const MAX_SHIFT: f32 = 0.5;

/// The loosest relative residual `‖b − Aq‖∞ / ‖b‖∞` the simulation's correction solve stops at (the
/// scene's `solver.tolerance` when that is looser; [`correct_volume`] itself solves to the
/// tolerance it is given). The correction is a gentle nudge (κ of a cell's excess
/// per substep, at most [`MAX_SHIFT`] cells): an error of 1 % of the largest cell's nudge changes
/// nothing that matters, and it halves the solve (peer64 dam break, PCG: 7.2 iterations a substep
/// against 15.1 at 1e-5, with the one-sided excess of before). With the signed excess, by the
/// sloshing tank's mesh volume (`surge-io/tests/surface.rs`, sloshing tests): worst 0.27 % over
/// the first second at κ = 0.01 (0.26 % at 1e-5), 1.25 % at κ = 0.1 (1.39 %), 1.2 % over ten
/// seconds at κ = 0.5 (0.77 %).
pub const SOLVE_TOLERANCE: f64 = 1e-2;

/// With obstacles, the particles of a cell move only when every corner node of the cell is at least
/// this far from the solids (φ_s), cells.
pub const SOLID_CLEARANCE: f32 = 2.0;

/// The largest density deficit 1 − n/ppc an interior cell's right-hand side uses (a cell holding
/// nearly nothing draws as one holding half its rest count; module docs for the measurements).
pub const MAX_DEFICIT: f64 = 0.5;

/// A cell within this many particles of its rest count has no excess; beyond it, the excess counts
/// from the band's edge (module docs: without it the pass keeps trading the particles nearest a
/// face between two cells a particle or two off, which piles them on the faces and walls).
pub const DEAD_BAND: u32 = 2;

/// The density excess of a cell holding `count` particles: `(n − ppc ∓ DEAD_BAND)/ppc` beyond the
/// dead band (0 inside it), clamped to `[−MAX_DEFICIT, MAX_EXCESS]` in an `interior` cell and to
/// `[0, MAX_EXCESS]` in one beside air.
#[inline]
pub fn excess(count: u32, particles_per_cell: u32, interior: bool) -> f64 {
    let ppc = particles_per_cell.max(1);
    let rest = f64::from(ppc);
    let beyond = if count > ppc + DEAD_BAND {
        f64::from(count - ppc - DEAD_BAND)
    } else if count + DEAD_BAND < ppc {
        -f64::from(ppc - DEAD_BAND - count)
    } else {
        0.0
    };
    let floor = if interior { -MAX_DEFICIT } else { 0.0 };
    (beyond / rest).clamp(floor, MAX_EXCESS)
}

/// Whether none of the 6 face neighbours of cell `(i, j, k)` is air (fluid, solid or a domain
/// wall, which counts as solid): such a cell is inside the liquid, and a deficit there is a hole to
/// fill; a cell beside air may be legitimately part empty (the surface crosses it).
#[inline]
pub fn is_interior(grid: &Grid, cell_type: &[CellType], [i, j, k]: [usize; 3]) -> bool {
    let [nx, ny, nz] = grid.dims;
    let c = grid.cell_index(i, j, k);
    let air = |n: usize| cell_type[n] == CellType::Air;
    !((i > 0 && air(c - 1))
        || (i + 1 < nx && air(c + 1))
        || (j > 0 && air(c - nx))
        || (j + 1 < ny && air(c + nx))
        || (k > 0 && air(c - nx * ny))
        || (k + 1 < nz && air(c + nx * ny)))
}

/// Work vectors of the pass (empty while it is off).
#[derive(Clone, Debug, Default)]
pub struct VolumeScratch {
    /// Right-hand side `κ·e·Δx²`, m².
    pub rhs: Vec<f64>,
    /// Solution q, m² (its gradient is the displacement).
    pub q: Vec<f64>,
    /// Face displacements of q, metres, per component ([`face_shifts`]).
    pub shift: [Vec<f32>; 3],
}

/// Fills `rhs` with `b_c = κ·e_c·Δx²` for fluid cells (0 elsewhere); returns whether any is ≠ 0.
/// With obstacles (`node_phi`, the solids' node distances), a cell that is not clear of them
/// ([`SOLID_CLEARANCE`]) has no say either: its particles stay (module docs), and its count is no
/// measure of the liquid's density, as the solid and the push-out margin take part of the cell
/// (a submerged sphere's cut cells read as permanent deficits, and the correction then nudged the
/// whole liquid, its surface included, every substep: a still pool around it moved at 2e-3 m/s
/// under the ghost-fluid surface).
pub fn volume_rhs(
    grid: &Grid,
    bins: &CellBins,
    cell_type: &[CellType],
    (kappa, particles_per_cell): (f64, u32),
    node_phi: Option<&[f32]>,
    rhs: &mut Vec<f64>,
) -> bool {
    let dx = f64::from(grid.dx);
    let scale = kappa * dx * dx;
    rhs.clear();
    rhs.resize(grid.cell_count(), 0.0);
    rhs.par_iter_mut()
        .enumerate()
        .map(|(c, b)| {
            let ijk = grid.cell_coords(c);
            if cell_type[c] == CellType::Fluid
                && node_phi.is_none_or(|phi| clear_of_solids(grid, phi, ijk))
            {
                let interior = is_interior(grid, cell_type, ijk);
                *b = scale * excess(bins.count(c), particles_per_cell, interior);
            }
            *b != 0.0
        })
        .reduce(|| false, |a, b| a || b)
}

#[cfg(test)]
/// Displacement of face `(i, j, k)` of component `axis`, metres (module docs; the plain definition
/// that [`face_shifts`] computes row by row, kept for the tests): `−(q_hi − q_lo)/Δx`
/// between a fluid cell and a fluid or air cell, else 0.
#[inline]
fn face_shift(
    grid: &Grid,
    cell_type: &[CellType],
    q: &[f64],
    axis: usize,
    [i, j, k]: [usize; 3],
) -> f64 {
    let f = [i, j, k];
    if f[axis] == 0 || f[axis] == grid.dims[axis] {
        return 0.0;
    }
    let hi = grid.cell_index(i, j, k);
    let mut lo_ijk = f;
    lo_ijk[axis] -= 1;
    let lo = grid.cell_index(lo_ijk[0], lo_ijk[1], lo_ijk[2]);
    let (a, b) = (cell_type[lo], cell_type[hi]);
    if a == CellType::Solid || b == CellType::Solid {
        return 0.0;
    }
    if a != CellType::Fluid && b != CellType::Fluid {
        return 0.0;
    }
    -(q[hi] - q[lo]) / f64::from(grid.dx)
}

/// Whether every corner node of cell `(i, j, k)` is at least [`SOLID_CLEARANCE`] cells from the
/// solids (`node_phi`: φ_s at the nodes, x fastest, metres).
#[inline]
fn clear_of_solids(grid: &Grid, node_phi: &[f32], [i, j, k]: [usize; 3]) -> bool {
    let [nx, ny, _] = grid.dims;
    let clearance = SOLID_CLEARANCE * grid.dx;
    (0..8).all(|c| {
        let (a, b, d) = (i + (c & 1), j + ((c >> 1) & 1), k + (c >> 2));
        node_phi[a + (nx + 1) * (b + (ny + 1) * d)] >= clearance
    })
}

/// Fills `shift` (one array per component, the face lattices of `grid`) with the displacement of
/// every face, rounded to `f32` (module docs: `−(q_hi − q_lo)/Δx` between a fluid cell and a fluid
/// or air cell, else 0): each face is computed once, not once per particle beside it, row
/// by row (the face row between two cell rows reads both rows in step).
pub fn face_shifts(grid: &Grid, cell_type: &[CellType], q: &[f64], shift: &mut [Vec<f32>; 3]) {
    let [nx, ny, nz] = grid.dims;
    let dx = f64::from(grid.dx);
    // `out[t]` = the shift of the face between cells `lo + t` and `hi + t`.
    let row = |lo: usize, hi: usize, out: &mut [f32]| {
        let (ta, tb) = (
            &cell_type[lo..lo + out.len()],
            &cell_type[hi..hi + out.len()],
        );
        let (qa, qb) = (&q[lo..lo + out.len()], &q[hi..hi + out.len()]);
        for (t, o) in out.iter_mut().enumerate() {
            let (a, b) = (ta[t], tb[t]);
            let open = a != CellType::Solid
                && b != CellType::Solid
                && (a == CellType::Fluid || b == CellType::Fluid);
            *o = if open {
                (-(qb[t] - qa[t]) / dx) as f32
            } else {
                0.0
            };
        }
    };
    for (axis, out) in shift.iter_mut().enumerate() {
        let fd = grid.face_dims(axis);
        out.resize(fd[0] * fd[1] * fd[2], 0.0);
        out.par_chunks_mut(fd[0] * fd[1])
            .enumerate()
            .with_min_len(crate::pressure::min_items(fd[0] * fd[1]))
            .for_each(|(k, slab)| {
                for (j, faces) in slab.chunks_mut(fd[0]).enumerate() {
                    let cells = nx * (j + ny * k);
                    match axis {
                        0 => {
                            faces[0] = 0.0;
                            faces[nx] = 0.0;
                            row(cells, cells + 1, &mut faces[1..nx]);
                        }
                        1 if j > 0 && j < ny => row(cells - nx, cells, faces),
                        2 if k > 0 && k < nz => row(cells - nx * ny, cells, faces),
                        _ => faces.fill(0.0),
                    }
                }
            });
    }
}

/// Moves each particle by the displacement field of `q` interpolated inside its cell (module docs)
/// and clamps it into the domain. Particles in a cell that is not fluid, or (with obstacles,
/// `node_phi` given) not clear of the solids, stay. `shift` is work space for the face
/// displacements ([`face_shifts`]).
pub fn displace_particles(
    grid: &Grid,
    cell_type: &[CellType],
    q: &[f64],
    node_phi: Option<&[f32]>,
    shift: &mut [Vec<f32>; 3],
    positions: &mut [Vec3],
) {
    Displacement::new(grid, cell_type, q, node_phi, shift).displace(positions);
}

/// The face displacements of one correction and what moving a particle by them needs.
struct Displacement<'a> {
    grid: &'a Grid,
    cell_type: &'a [CellType],
    node_phi: Option<&'a [f32]>,
    shift: &'a [Vec<f32>; 3],
    /// The domain less the wall margin, as advection clamps.
    lo: Vec3,
    hi: Vec3,
    /// [`MAX_SHIFT`] in metres.
    limit: f32,
    inv: f32,
    /// Flat-index step from a cell's lower face of each component to its upper one.
    step: [usize; 3],
}

impl<'a> Displacement<'a> {
    fn new(
        grid: &'a Grid,
        cell_type: &'a [CellType],
        q: &[f64],
        node_phi: Option<&'a [f32]>,
        shift: &'a mut [Vec<f32>; 3],
    ) -> Self {
        face_shifts(grid, cell_type, q, shift);
        let margin = WALL_MARGIN * grid.dx;
        let ext = grid.extent();
        let [nx, ny, _] = grid.dims;
        Self {
            grid,
            cell_type,
            node_phi,
            shift,
            lo: Vec3::splat(margin),
            hi: Vec3::new(ext[0], ext[1], ext[2]) - Vec3::splat(margin),
            limit: MAX_SHIFT * grid.dx,
            inv: 1.0 / grid.dx,
            step: [1, nx, nx * ny],
        }
    }

    /// Per component, the displacements on the lower and upper face of cell `ijk`, or `None` when
    /// the cell's particles stay (not fluid, or too close to a solid).
    #[inline]
    fn cell_faces(&self, c: usize, ijk: [usize; 3]) -> Option<[[f32; 2]; 3]> {
        if self.cell_type[c] != CellType::Fluid {
            return None;
        }
        if self
            .node_phi
            .is_some_and(|phi| !clear_of_solids(self.grid, phi, ijk))
        {
            return None;
        }
        Some([0, 1, 2].map(|axis| {
            let f = self.grid.face_index(axis, ijk[0], ijk[1], ijk[2]);
            [self.shift[axis][f], self.shift[axis][f + self.step[axis]]]
        }))
    }

    /// Moves the particle at `x`, inside cell `ijk` with the face displacements `faces`.
    #[inline]
    fn move_particle(&self, x: &mut Vec3, ijk: [usize; 3], faces: &[[f32; 2]; 3]) {
        let mut d = Vec3::ZERO;
        for axis in 0..3 {
            let [d0, d1] = faces[axis];
            let t = (x[axis] * self.inv - ijk[axis] as f32).clamp(0.0, 1.0);
            d[axis] = ((1.0 - t) * d0 + t * d1).clamp(-self.limit, self.limit);
        }
        *x = (*x + d).clamp(self.lo, self.hi);
    }

    /// Moves every particle, finding each one's cell.
    fn displace(&self, positions: &mut [Vec3]) {
        positions.par_iter_mut().with_min_len(1024).for_each(|x| {
            let c = crate::bin::cell_of(self.grid, *x);
            let ijk = self.grid.cell_coords(c);
            if let Some(faces) = self.cell_faces(c, ijk) {
                self.move_particle(x, ijk, &faces);
            }
        });
    }

    /// [`Self::displace`] for particles sorted by cell (`bins.contiguous`, built from these
    /// positions): cell by cell, each cell's faces read once for its run of slots. The cells are
    /// the ones [`Self::displace`] finds (binning used the same [`crate::bin::cell_of`]), so the
    /// particles move by the same bits.
    fn displace_by_cell(&self, bins: &CellBins, positions: &mut [Vec3]) {
        let [nx, ny, _] = self.grid.dims;
        let slab = nx * ny;
        let offsets = &bins.offsets;
        // One task per z-slab of cells: its particles are one contiguous run.
        let tasks = crate::bin::cell_runs(offsets, slab, positions);
        tasks.into_par_iter().for_each(|(cells, run, base)| {
            let k = cells.start / slab;
            for j in 0..ny {
                for i in 0..nx {
                    let c = self.grid.cell_index(i, j, k);
                    let (a, b) = (offsets[c] as usize - base, offsets[c + 1] as usize - base);
                    if a == b {
                        continue;
                    }
                    let ijk = [i, j, k];
                    if let Some(faces) = self.cell_faces(c, ijk) {
                        for x in &mut run[a..b] {
                            self.move_particle(x, ijk, &faces);
                        }
                    }
                }
            }
        });
    }
}

/// The whole pass on the substep's `system` (already built for these cell types): the right-hand
/// side, the solve from q = 0 with `params`, the displacement (`node_phi`: the obstacles' node
/// distances, `None` without obstacles). `kappa` is the scene's `physics.volume_correction`;
/// returns the solve's report, or `None` when nothing was to be corrected (κ = 0 or no cell with
/// an excess beyond the dead band: nothing moved). [`solve_correction`] then [`apply_correction`].
#[allow(clippy::too_many_arguments)]
pub fn correct_volume(
    grid: &Grid,
    bins: &CellBins,
    cell_type: &[CellType],
    kappa_ppc: [f64; 2],
    system: &PoissonSystem,
    params: &SolveParams,
    node_phi: Option<&[f32]>,
    work: (&mut VolumeScratch, &mut SolverWorkspace),
    positions: &mut [Vec3],
) -> Option<SolveReport> {
    let (scratch, solver) = work;
    let report = solve_correction(
        grid,
        bins,
        cell_type,
        kappa_ppc,
        system,
        params,
        node_phi,
        (scratch, solver),
    );
    apply_correction(grid, bins, cell_type, report, node_phi, scratch, positions);
    report
}

/// The pass's solve: the right-hand side and q (in `work.0`), from the binning's counts, the cell
/// types, the solids' node distances (`node_phi`, with obstacles) and the substep's system only. It reads neither the velocities nor the pressure, so the
/// simulation runs it beside the pressure solve. Returns `None` when nothing is to be corrected
/// (κ = 0 or no cell with an excess ≠ 0).
#[allow(clippy::too_many_arguments)]
pub fn solve_correction(
    grid: &Grid,
    bins: &CellBins,
    cell_type: &[CellType],
    [kappa, particles_per_cell]: [f64; 2],
    system: &PoissonSystem,
    params: &SolveParams,
    node_phi: Option<&[f32]>,
    work: (&mut VolumeScratch, &mut SolverWorkspace),
) -> Option<SolveReport> {
    if kappa <= 0.0 {
        return None;
    }
    let (scratch, solver) = work;
    let ppc = particles_per_cell as u32;
    if !volume_rhs(
        grid,
        bins,
        cell_type,
        (kappa, ppc),
        node_phi,
        &mut scratch.rhs,
    ) {
        return None;
    }
    scratch.q.clear();
    scratch.q.resize(grid.cell_count(), 0.0);
    Some(solve(system, &scratch.rhs, &mut scratch.q, params, solver))
}

/// The pass's displacement of the particles by the q of [`solve_correction`] (whose `report` it
/// takes): nothing when there was nothing to correct or the solve did not give a finite residual.
pub fn apply_correction(
    grid: &Grid,
    bins: &CellBins,
    cell_type: &[CellType],
    report: Option<SolveReport>,
    node_phi: Option<&[f32]>,
    scratch: &mut VolumeScratch,
    positions: &mut [Vec3],
) {
    if report.is_some_and(|r| r.residual.is_finite()) {
        let field = Displacement::new(grid, cell_type, &scratch.q, node_phi, &mut scratch.shift);
        if bins.contiguous
            && bins
                .offsets
                .last()
                .is_some_and(|&n| n as usize == positions.len())
        {
            field.displace_by_cell(bins, positions);
        } else {
            field.displace(positions);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn excess_is_clamped_and_signed_only_inside() {
        for interior in [false, true] {
            for n in 6..=10 {
                assert_eq!(excess(n, 8, interior), 0.0, "{n} in the dead band");
            }
            assert_eq!(excess(12, 8, interior), 0.25);
            assert_eq!(excess(18, 8, interior), 1.0);
            assert_eq!(excess(40, 8, interior), MAX_EXCESS);
        }
        assert_eq!(excess(1, 8, false), 0.0);
        assert_eq!(excess(4, 8, false), 0.0);
        assert_eq!(excess(4, 8, true), -0.25);
        assert_eq!(excess(2, 8, true), -MAX_DEFICIT);
        assert_eq!(excess(1, 8, true), -MAX_DEFICIT);
    }

    /// The row-by-row face displacements are the plain definition's, bit for bit, on every face of
    /// an awkward grid with every pair of cell types.
    #[test]
    fn face_shifts_match_the_plain_definition() {
        let grid = Grid::new([7, 5, 4], 0.1);
        let kinds = [CellType::Fluid, CellType::Air, CellType::Solid];
        let cell_type: Vec<CellType> = (0..grid.cell_count())
            .map(|c| kinds[(c * 7 + c / 5) % 3])
            .collect();
        let q: Vec<f64> = (0..grid.cell_count())
            .map(|c| ((c * 37 % 101) as f64 - 50.0) * 1e-4)
            .collect();
        let mut shift: [Vec<f32>; 3] = Default::default();
        face_shifts(&grid, &cell_type, &q, &mut shift);
        for (axis, s) in shift.iter().enumerate() {
            let fd = grid.face_dims(axis);
            assert_eq!(s.len(), grid.face_count(axis));
            for k in 0..fd[2] {
                for j in 0..fd[1] {
                    for i in 0..fd[0] {
                        let want = face_shift(&grid, &cell_type, &q, axis, [i, j, k]) as f32;
                        let got = s[grid.face_index(axis, i, j, k)];
                        assert_eq!(
                            got.to_bits(),
                            want.to_bits(),
                            "axis {axis} face {:?}",
                            [i, j, k]
                        );
                    }
                }
            }
        }
        assert!(shift.iter().flatten().any(|&d| d != 0.0));
    }

    /// A 5×5×5 box of liquid under one layer of air (j = 5), every liquid cell holding
    /// `count(c, ppc)` particles spread over it; the box's grid, cell types, particles and
    /// pressure system, and solver parameters tight enough to check the outflows exactly.
    fn liquid_box(
        count: impl Fn(usize, u32) -> u32,
    ) -> (Grid, Vec<CellType>, Vec<Vec3>, PoissonSystem, SolveParams) {
        use surge_core::PressureSolver;
        let grid = Grid::new([5, 6, 5], 0.1);
        let ppc = 8;
        let mut cell_type = vec![CellType::Fluid; grid.cell_count()];
        let mut positions = Vec::new();
        for (c, t) in cell_type.iter_mut().enumerate() {
            let [i, j, k] = grid.cell_coords(c);
            if j == 5 {
                *t = CellType::Air;
                continue;
            }
            for p in 0..count(c, ppc) {
                let f = |m: u32| ((p * 7 + m * 3) % 16) as f32 / 16.0 + 1.0 / 32.0;
                positions.push(Vec3::new(
                    (i as f32 + f(1)) * grid.dx,
                    (j as f32 + f(2)) * grid.dx,
                    (k as f32 + f(5)) * grid.dx,
                ));
            }
        }
        let mut system = PoissonSystem::default();
        system.rebuild(&grid, &cell_type);
        let params = SolveParams {
            method: PressureSolver::Pcg,
            tolerance: 1e-10,
            max_iterations: 1000,
            sor_omega: None,
        };
        (grid, cell_type, positions, system, params)
    }

    /// The net outflow of the face displacements of `q` from fluid cell `c`, metres.
    fn outflow(grid: &Grid, cell_type: &[CellType], q: &[f64], c: usize) -> f64 {
        let [i, j, k] = grid.cell_coords(c);
        let shift = |axis, f| face_shift(grid, cell_type, q, axis, f);
        (shift(0, [i + 1, j, k]) - shift(0, [i, j, k]))
            + (shift(1, [i, j + 1, k]) - shift(1, [i, j, k]))
            + (shift(2, [i, j, k + 1]) - shift(2, [i, j, k]))
    }

    #[test]
    fn interior_cells_are_those_without_an_air_neighbour() {
        let (grid, cell_type, ..) = liquid_box(|_, ppc| ppc);
        for c in 0..cell_type.len() {
            let ijk = grid.cell_coords(c);
            // The domain walls count as solid: only the row under the air (and the air) is not.
            let want = ijk[1] < 4;
            assert_eq!(is_interior(&grid, &cell_type, ijk), want, "{ijk:?}");
        }
    }

    /// In the same box, an interior cell holding half its rest count (4 of 8: e = −1/4 past the
    /// dead band) draws particles in: its outflow is −κ·Δx/4, the particles of its six neighbours move towards it on
    /// average; a surface cell (beside the air) holding half its rest count draws nothing (its
    /// outflow is 0), so the surface is never pulled in.
    #[test]
    fn under_dense_interior_cell_draws_particles_in_and_surface_cell_does_not() {
        let (hole, thin) = (2 + 5 * (2 + 6 * 2), 2 + 5 * (4 + 6 * 2));
        let (grid, cell_type, mut positions, system, params) =
            liquid_box(|c, ppc| if c == hole || c == thin { ppc / 2 } else { ppc });
        assert_eq!(excess(4, 8, true), -0.25);
        assert!(is_interior(&grid, &cell_type, grid.cell_coords(hole)));
        assert!(!is_interior(&grid, &cell_type, grid.cell_coords(thin)));
        let mut bins = CellBins::default();
        crate::bin::bin_particles(&grid, &positions, &mut bins);
        let mut scratch = VolumeScratch::default();
        let mut solver = SolverWorkspace::default();
        let kappa = 0.5;
        let before = positions.clone();
        let report = correct_volume(
            &grid,
            &bins,
            &cell_type,
            [kappa, 8.0],
            &system,
            &params,
            None,
            (&mut scratch, &mut solver),
            &mut positions,
        )
        .expect("solved");
        assert!(report.residual <= 1e-10, "{report:?}");
        let dx = f64::from(grid.dx);
        for (c, &t) in cell_type.iter().enumerate() {
            if t != CellType::Fluid {
                continue;
            }
            let got = outflow(&grid, &cell_type, &scratch.q, c);
            let want = if c == hole { kappa * -0.25 * dx } else { 0.0 };
            assert!(
                (got - want).abs() < 1e-8 * dx,
                "cell {:?}: outflow {got}, want {want}",
                grid.cell_coords(c)
            );
        }
        let centre = Vec3::splat(2.5 * grid.dx);
        let [i, j, k] = grid.cell_coords(hole);
        for n in [
            [i - 1, j, k],
            [i + 1, j, k],
            [i, j - 1, k],
            [i, j + 1, k],
            [i, j, k - 1],
            [i, j, k + 1],
        ] {
            let cell = bins.cell(grid.cell_index(n[0], n[1], n[2]));
            let inwards: f32 = cell
                .iter()
                .map(|&p| {
                    let p = p as usize;
                    (positions[p] - before[p]).dot((centre - before[p]).normalize())
                })
                .sum();
            assert!(inwards > 0.0, "neighbour {n:?}: {inwards}");
        }
    }

    /// A 5×5×5 box of liquid under one layer of air with one cell holding twice its rest count
    /// (e = 6/8 past the dead band): the displacement's net outflow is κ·e·Δx from that cell and 0 from every other liquid
    /// cell (to the solver tolerance), the particles of the packed cell move outwards, and with
    /// κ = 0 nothing moves.
    #[test]
    fn displacement_spreads_exactly_the_excess() {
        let packed = 2 + 5 * (2 + 6 * 2);
        let (grid, cell_type, mut positions, system, params) =
            liquid_box(|c, ppc| if c == packed { 2 * ppc } else { ppc });
        assert_eq!(packed, grid.cell_index(2, 2, 2));
        assert_eq!(excess(16, 8, true), 0.75);
        let ppc = 8;
        let mut bins = CellBins::default();
        crate::bin::bin_particles(&grid, &positions, &mut bins);
        let mut scratch = VolumeScratch::default();
        let mut solver = SolverWorkspace::default();
        let kappa = 0.5;
        let before = positions.clone();
        let off = correct_volume(
            &grid,
            &bins,
            &cell_type,
            [0.0, f64::from(ppc)],
            &system,
            &params,
            None,
            (&mut scratch, &mut solver),
            &mut positions,
        );
        assert!(off.is_none());
        assert_eq!(positions, before);
        let report = correct_volume(
            &grid,
            &bins,
            &cell_type,
            [kappa, f64::from(ppc)],
            &system,
            &params,
            None,
            (&mut scratch, &mut solver),
            &mut positions,
        )
        .expect("solved");
        assert!(report.residual <= 1e-10, "{report:?}");
        let dx = f64::from(grid.dx);
        for (c, &t) in cell_type.iter().enumerate() {
            if t != CellType::Fluid {
                continue;
            }
            let outflow = outflow(&grid, &cell_type, &scratch.q, c);
            let want = if c == packed { kappa * 0.75 * dx } else { 0.0 };
            assert!(
                (outflow - want).abs() < 1e-8 * dx,
                "cell {:?}: outflow {outflow}, want {want}",
                grid.cell_coords(c)
            );
        }
        // The packed cell's particles moved away from its centre, on average.
        let centre = Vec3::splat(2.5 * grid.dx);
        let spread = |x: &[Vec3]| -> f32 {
            bins.cell(packed)
                .iter()
                .map(|&p| (x[p as usize] - centre).length())
                .sum()
        };
        assert!(spread(&positions) > spread(&before));
    }
}
