//! Surface tension (docs/NUMERICS.md, "Surface tension"): the pressure jump σκ across the liquid's
//! surface, κ its mean curvature, placed at the surface by the ghost-fluid boundary
//! (`crate::ghost`).
//!
//! # The jump in the boundary
//! Across a face between fluid cell i and air cell j the surface lies at θ of the way from i's
//! centre to j's (`crate::ghost::theta`). With surface tension the liquid's pressure there is not
//! 0 but `p_Γ = σκ_Γ` (the air's pressure is 0), so the ghost pressure on the air side is the
//! line through p_i and p_Γ, `p_j^G = p_i + (p_Γ − p_i)/θ`:
//!
//! - the Poisson row of i keeps the ghost diagonal `w/θ` and its right-hand side gains
//!   `w·p_Γ/θ` ([`add_jump`]; w the face's open fraction);
//! - the projection subtracts `(p_Γ − p_i)/(θΔx)` across the face (`crate::ghost::Interface`).
//!
//! `p_Γ` is the fluid cell's own jump σκ_i, at every one of its air faces. Two refinements that
//! place κ more exactly at the surface both failed (docs/NUMERICS.md, "Surface tension"):
//! interpolating between the fluid and the air cell's κ (the indicator's thin tail on the air
//! side makes its curvature too large), and carrying κ_i out to the surface θΔx away as a sphere's
//! curvature falls with its radius, `J/(1 + J·θΔx/(2σ))`, which made p_Γ fall where the surface
//! bulges out: an anti-restoring force that grew grid-scale bumps until the droplet burst (at
//! 0.45 s, its currents 3e-2 → 1e-1 m/s); without it the currents decay (1.9e-4 m/s at 0.5 s).
//!
//! # The curvature
//! κ = −∇·n, n = ∇c/|∇c| the inward normal of a smooth indicator c of the liquid (Brackbill et al.
//! 1992's continuum surface, here only for κ): at a cell centre x, `c(x) = Σ_p (1 − d²/h²)³` over
//! the particles within h = [`KERNEL_CELLS`] cells. Particles move continuously, so c does too,
//! where a count of particles per cell would jump as one crosses a face. The normals live at the
//! cell corners, each from the eight cells around it (the mean of four differences per axis), and
//! κ at a cell centre is the divergence of its eight corners' normals: a compact stencil, so κ is
//! needed only at the fluid cells of the surface band (those with an air face-neighbour) and c only
//! within one cell of them (`near_band`).
//! The domain's walls are mirrors (the surface meets them at right angles): the indicator sums
//! the particles' mirror images across them too, and a corner's difference along an axis counts
//! only pairs of cells that are both open (inside the domain and not solid), so the normal at a
//! wall lies along it. Obstacles' solid cells hold no indicator and are not mirrored.
//!
//! κ is clamped to ±[`MAX_CURVATURE_CELLS`]/Δx: the grid cannot resolve a radius of curvature
//! below a cell, and a stray particle's indicator would otherwise give a jump without bound. Then
//! [`SMOOTHING_PASSES`] passes average σκ over the band: the particles' layers leave steps in the
//! surface whose corners' curvature is far above that of the surface they approximate.
//!
//! The GPU twin (`shaders/tension_curvature.wgsl`, `shaders/tension_faces.wgsl`) evaluates the
//! same sums in the same order in f32.

use glam::Vec3;
use rayon::prelude::*;
use surge_core::{CellType, Grid};

use crate::bin::CellBins;
use crate::field::FaceArrays;
use crate::ghost::{Interface, in_band};

/// Whether cell `c` is a fluid cell of the surface band (an air face-neighbour): the cells that
/// hold κ.
fn holds_jump(grid: &Grid, cell_type: &[CellType], c: usize) -> bool {
    cell_type[c] == CellType::Fluid && in_band(grid, cell_type, c)
}

/// Kernel radius h of the indicator, cells. Two cells reach from an air cell beside the surface
/// to the particles under it, so every corner of the surface band has a gradient; the particles
/// it needs lie in the 5×5×5 cells around a centre.
pub const KERNEL_CELLS: f32 = surge_core::surface::TENSION_KERNEL_CELLS;

/// Largest |κ|, per cell size: a sphere of one cell's diameter has κ = 4/Δx; the grid resolves
/// none below about two cells' radius, which this bounds (1/Δx is a sphere of two cells' radius).
pub const MAX_CURVATURE_CELLS: f32 = surge_core::surface::TENSION_MAX_CURVATURE_CELLS;

/// Passes of the band's smoothing of the jump: each replaces a band cell's σκ by the mean over the
/// band cells among its 27 neighbours (itself included). Measured on the capillary wave
/// (`tests/tension.rs`, with the jump then carried to the surface, since dropped): 0, 2 and 4
/// passes gave +1.97 %, +0.56 % and −0.50 % off theory, and the droplet's pressure at 0.1 s
/// −1.2 %, +1.0 % and +4.1 % off Laplace's.
pub const SMOOTHING_PASSES: u32 = surge_core::surface::TENSION_SMOOTHING_PASSES;

/// Work arrays of the pass (empty while σ = 0).
#[derive(Clone, Debug, Default)]
pub struct TensionScratch {
    /// Whether each cell is a fluid cell of the surface band (an air face-neighbour).
    pub band: Vec<bool>,
    /// The indicator c at the cells beside the band, 0 elsewhere.
    pub indicator: Vec<f32>,
    /// The jump σκ at each band cell's centre, Pa (0 elsewhere), smoothed.
    pub jump: Vec<f32>,
    /// The jump after a smoothing pass (swapped with `jump`).
    pub smoothed: Vec<f32>,
}

/// The cells `(i, j, k) + o`, o in {−reach ..= reach}³, that lie inside the grid (x fastest).
fn around(grid: &Grid, [i, j, k]: [usize; 3], reach: i64) -> impl Iterator<Item = usize> + '_ {
    let [nx, ny, nz] = grid.dims.map(|n| n as i64);
    let (i, j, k) = (i as i64, j as i64, k as i64);
    (k - reach..=k + reach)
        .filter(move |&z| (0..nz).contains(&z))
        .flat_map(move |z| {
            (j - reach..=j + reach)
                .filter(move |&y| (0..ny).contains(&y))
                .flat_map(move |y| {
                    (i - reach..=i + reach)
                        .filter(move |&x| (0..nx).contains(&x))
                        .map(move |x| (x + nx * (y + ny * z)) as usize)
                })
        })
}

/// Whether cell `c` is within one cell (of 27) of a band cell: the cells whose indicator the band's
/// corner normals read.
fn near_band(grid: &Grid, band: &[bool], c: usize) -> bool {
    around(grid, grid.cell_coords(c), 1).any(|n| band[n])
}

/// The cell at `n + o` along an axis of `len` cells, and how its particles are seen: `Some((m, 0))`
/// inside, `Some((m, −1))` / `Some((m, 1))` for the mirror image across the low / high wall of cell
/// m inside (so that a wall does not thin the indicator beside it), `None` beyond a mirror image.
fn reach(n: usize, o: i64, len: usize) -> Option<(usize, i8)> {
    let (m, len) = (n as i64 + o, len as i64);
    let (m, side) = if m < 0 {
        (-1 - m, -1)
    } else if m >= len {
        (2 * len - 1 - m, 1)
    } else {
        (m, 0)
    };
    (0..len).contains(&m).then_some((m as usize, side))
}

/// The indicator c at the centre of cell `(i, j, k)` (module docs), with the particles mirrored
/// across the domain's walls.
fn indicator_at(grid: &Grid, positions: &[Vec3], bins: &CellBins, ijk: [usize; 3]) -> f32 {
    let h = KERNEL_CELLS * grid.dx;
    let inv_h2 = 1.0 / (h * h);
    let x = Vec3::new(
        ijk[0] as f32 + 0.5,
        ijk[1] as f32 + 0.5,
        ijk[2] as f32 + 0.5,
    ) * grid.dx;
    let extent = grid.extent();
    let r = KERNEL_CELLS.ceil() as i64;
    let mut c = 0.0f32;
    for ok in -r..=r {
        let Some((kk, mz)) = reach(ijk[2], ok, grid.dims[2]) else {
            continue;
        };
        for oj in -r..=r {
            let Some((jj, my)) = reach(ijk[1], oj, grid.dims[1]) else {
                continue;
            };
            for oi in -r..=r {
                let Some((ii, mx)) = reach(ijk[0], oi, grid.dims[0]) else {
                    continue;
                };
                let mirror = [mx, my, mz];
                for &p in bins.cell(grid.cell_index(ii, jj, kk)) {
                    let mut xp = positions[p as usize];
                    for a in 0..3 {
                        match mirror[a] {
                            -1 => xp[a] = -xp[a],
                            1 => xp[a] = 2.0 * extent[a] - xp[a],
                            _ => {}
                        }
                    }
                    let d = xp - x;
                    let q = (d.x * d.x + d.y * d.y + d.z * d.z) * inv_h2;
                    if q < 1.0 {
                        let s = 1.0 - q;
                        c += s * s * s;
                    }
                }
            }
        }
    }
    c
}

/// The unit inward normal ∇c/|∇c| at corner node `(a, b, d)` (the corner shared by cells
/// `a − 1 ..= a`, `b − 1 ..= b`, `d − 1 ..= d`), 0 where the gradient vanishes: per axis the mean
/// of the differences across the node of the pairs of open cells (inside the domain, not solid).
fn corner_normal(
    grid: &Grid,
    cell_type: &[CellType],
    indicator: &[f32],
    [a, b, d]: [usize; 3],
) -> Vec3 {
    let [nx, ny, nz] = grid.dims;
    // The cell at offset (oi, oj, ok) ∈ {0, 1}³ from the node's low corner cell, if open.
    let cell = |o: [usize; 3]| -> Option<f32> {
        let (i, j, k) = (a + o[0], b + o[1], d + o[2]);
        if i == 0 || j == 0 || k == 0 || i > nx || j > ny || k > nz {
            return None;
        }
        let c = grid.cell_index(i - 1, j - 1, k - 1);
        (cell_type[c] != CellType::Solid).then(|| indicator[c])
    };
    let mut g = Vec3::ZERO;
    for axis in 0..3 {
        let (mut sum, mut pairs) = (0.0f32, 0u32);
        for t in 0..4usize {
            let mut lo = [0usize; 3];
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            lo[u] = t & 1;
            lo[v] = t >> 1;
            let mut hi = lo;
            hi[axis] = 1;
            if let (Some(l), Some(h)) = (cell(lo), cell(hi)) {
                sum += h - l;
                pairs += 1;
            }
        }
        if pairs > 0 {
            g[axis] = sum / pairs as f32;
        }
    }
    let len = g.length();
    if len > 0.0 { g / len } else { Vec3::ZERO }
}

/// The curvature −∇·n at the centre of cell `(i, j, k)` from its eight corners' normals, 1/m,
/// clamped to ±[`MAX_CURVATURE_CELLS`]/Δx.
fn curvature_at(
    grid: &Grid,
    cell_type: &[CellType],
    indicator: &[f32],
    [i, j, k]: [usize; 3],
) -> f32 {
    let mut div = 0.0f32;
    for corner in 0..8usize {
        let o = [corner & 1, (corner >> 1) & 1, corner >> 2];
        let n = corner_normal(grid, cell_type, indicator, [i + o[0], j + o[1], k + o[2]]);
        for axis in 0..3 {
            // Each axis' difference is the mean over the four corner pairs of the high face
            // minus the low one.
            div += if o[axis] == 1 { n[axis] } else { -n[axis] };
        }
    }
    let kappa = -div / (4.0 * grid.dx);
    let bound = MAX_CURVATURE_CELLS / grid.dx;
    kappa.clamp(-bound, bound)
}

/// The jump σκ (Pa) at every band cell's centre into `scratch.jump` (module docs), from the
/// particles' world `positions` and their binning by cell; 0 at every other cell.
pub fn surface_jump(
    grid: &Grid,
    cell_type: &[CellType],
    positions: &[Vec3],
    bins: &CellBins,
    sigma: f64,
    scratch: &mut TensionScratch,
) {
    let n = grid.cell_count();
    scratch.band.resize(n, false);
    scratch
        .band
        .par_iter_mut()
        .enumerate()
        .for_each(|(c, b)| *b = holds_jump(grid, cell_type, c));
    let band = &scratch.band;
    scratch.indicator.resize(n, 0.0);
    scratch
        .indicator
        .par_iter_mut()
        .enumerate()
        .for_each(|(c, out)| {
            *out = if cell_type[c] != CellType::Solid && near_band(grid, band, c) {
                indicator_at(grid, positions, bins, grid.cell_coords(c))
            } else {
                0.0
            };
        });
    let indicator = &scratch.indicator;
    let sigma = sigma as f32;
    scratch.jump.resize(n, 0.0);
    scratch
        .jump
        .par_iter_mut()
        .enumerate()
        .for_each(|(c, out)| {
            *out = if band[c] {
                sigma * curvature_at(grid, cell_type, indicator, grid.cell_coords(c))
            } else {
                0.0
            };
        });
    for _ in 0..SMOOTHING_PASSES {
        scratch.smoothed.resize(n, 0.0);
        let jump = &scratch.jump;
        scratch
            .smoothed
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, out)| {
                *out = if band[c] {
                    let (mut sum, mut count) = (0.0f32, 0u32);
                    for m in around(grid, grid.cell_coords(c), 1) {
                        if band[m] {
                            sum += jump[m];
                            count += 1;
                        }
                    }
                    sum / count as f32
                } else {
                    0.0
                };
            });
        std::mem::swap(&mut scratch.jump, &mut scratch.smoothed);
    }
}

/// Adds the jump's share of every fluid–air face to the pressure right-hand side `rhs` (Pa, the
/// system of `crate::pressure`): `w·p_Γ/θ` on the fluid cell's row (module docs). `open` holds
/// the obstacles' face open fractions, `None` without obstacles.
pub fn add_jump(
    grid: &Grid,
    cell_type: &[CellType],
    interface: &Interface<'_>,
    open: Option<&FaceArrays>,
    rhs: &mut [f64],
) {
    rhs.par_iter_mut().enumerate().for_each(|(c, b)| {
        if cell_type[c] != CellType::Fluid {
            return;
        }
        for (inside, n, axis, f) in crate::ghost::face_neighbours(grid, grid.cell_coords(c)) {
            if !inside || cell_type[n] != CellType::Air {
                continue;
            }
            let w = open.map_or(1.0, |o| o[axis][grid.face_index(axis, f[0], f[1], f[2])]);
            if w > 0.0 {
                let (theta, p) = interface.across(c, n);
                *b += f64::from(w) * p / f64::from(theta);
            }
        }
    });
}
