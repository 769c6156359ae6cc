//! The ghost-fluid free surface (Gibou et al. 2002, Enright et al. 2003; docs/NUMERICS.md, "The
//! free surface boundary"): p = 0 at the liquid surface between a fluid cell and an air cell
//! instead of at the air cell's centre.
//!
//! The surface's position comes from a particle level set φ sampled at the cell centres (negative
//! in the liquid). Across a face between fluid cell i and air cell j the surface lies at the
//! fraction `θ = φ_i/(φ_i − φ_j)` of the way from i's centre to j's, and the ghost pressure on the
//! air side is the linear extrapolation through p = 0 there, `p_j^G = p_i·(1 − 1/θ)`. So
//!
//! - the Poisson row of i gets `w/θ` on its diagonal for that face instead of `w` (w the face's
//!   open fraction, 1 without obstacles): [`add_ghost_diagonal`], applied to the system that
//!   `PoissonSystem::rebuild` or `SolidField::rebuild_system` built;
//! - the projection subtracts `(0 − p_i)/(θΔx)` across the face instead of `(0 − p_i)/Δx`
//!   ([`face_theta`], used by `project` and `SolidField::project`).
//!
//! # The level set
//! Zhu & Bridson's (2005) averaged-position field, cheap and local: at a cell centre x,
//! `φ(x) = |x − x̄| − r`, x̄ the mean of the particles within `R` of x weighted by
//! `(1 − d²/R²)³`, r = [`surge_core::surface::GHOST_RADIUS_PER_SPACING`] particle spacings and
//! `R` = [`KERNEL_CELLS`] cells, so every particle it needs is binned in the cell's 3×3×3
//! neighbourhood. With no particle within R, φ = R − r (where a last particle leaving the ball
//! takes it). The constants were chosen on the seeded lattice (8 particles a cell): a flat
//! surface at a cell face is placed 0.01Δx above its height, one half-way through a cell 0.07Δx
//! above it, where the cell-centre condition puts it 0.5Δx and 1Δx above.
//!
//! # Obstacles
//! Beside a solid the particles the kernel would gather are missing, inside it, so without a
//! correction x̄ moves away from the solid: a still pool around a sphere piercing its surface had
//! cut cells at the waterline whose centres the level set called air (φ = +0.13Δx, θ at
//! [`THETA_MIN`], p ≈ 0 inside the liquid) and moved at 0.27 m/s after one frame. Two measures
//! correct that, in this order:
//!
//! 1. The solids mirror the particles as the walls do ([`cell_phi_with_solids`]): in a band cell
//!    whose kernel can reach a solid ([`reaches_solid`]), each gathered particle within R of one
//!    also counts its image across the vertical plane through its nearest point of the solid's
//!    surface (vertical: holding gravity's direction, so that images keep their heights and a
//!    level surface stays level). Alone, that left the pool moving at 1.9e-2 m/s after one frame
//!    and 4.0e-2 m/s at most over a second: the images of the seeding lattice across a curved
//!    surface are no lattice, so the surface beside the sphere was placed up to 0.1Δx off the
//!    level elsewhere.
//! 2. A band cell within a solid's reach then takes φ, bit for bit, from the nearest band cell of
//!    its own type out of every solid's reach along a level face direction
//!    (`extend_beside_solids`): a level surface is placed beside the solid exactly where it is
//!    placed away from it, as if it met the solid at a right angle. That pool stays at rest
//!    (7.6e-7 m/s at most over a second; the cell-centre condition: 6.5e-7 m/s), and so do
//!    pools around an axis-aligned, a turned and a tilted box, a vertical cylinder, a sphere
//!    beside a wall, and over a box's top one or half a cell under the surface, 6 or 18 cells
//!    long (5.7e-7 to 8.3e-7 m/s). Where no such cell lies within [`surge_core::surface::GHOST_EXTEND_STEPS`]
//!    cells (a gap between solids or between a solid and a wall on every side, a surface that
//!    crosses a cell layer on the way), the cell keeps its mirrored level set.
//!
//! Near-level solids (a box's top under the surface) move no particle into the solid by a
//! vertical plane, so there the mirror plane tilts towards the solid's tangent plane
//! ([`mirror_step`]), which mirrors the liquid above onto the liquid missing below.
//!
//! The liquid fill of the obstacles' classification (`SolidField::classify`) used to fill the cut
//! cells of a solid piercing the surface above the waterline too, one pass at a time: those
//! empty FLUID cells had no particle within R, φ = R − r > 0, so p ≈ 0 inside a liquid whose
//! surface lay below them (a still pool around a cylinder moved at 8e-2 m/s). A cut cell beside or
//! above open air is no longer filled.
//!
//! Cells out of the solids' reach compute exactly what they compute without obstacles.
//!
//! Only the surface band needs φ: fluid cells with an air face-neighbour and air cells with a
//! fluid face-neighbour. Other cells get φ = −r (fluid, solid) or R − r (air) without a search, so
//! a deep tank costs one pass over the band. The GPU twin (`shaders/ghost_phi.wgsl`) evaluates
//! the same sums in the same order in f32.
//!
//! # Limits of θ
//! θ is clamped to `[THETA_MIN, 1]`. The level set and the cell types come from the same particles
//! but not by the same rule, so they can disagree: an air cell whose centre the level set calls
//! liquid (φ_j ≤ 0) gets θ = 1, the cell-centre condition; a fluid cell whose centre it calls air
//! (φ_i ≥ 0, a few particles in a corner) gets [`THETA_MIN`], p close to 0 there.

use rayon::prelude::*;
use surge_core::{CellType, Grid};

use crate::bin::CellBins;
use crate::field::FaceArrays;
use crate::pressure::PoissonSystem;

/// Smallest θ: the surface no closer to a fluid cell's centre than 1 % of a cell. Keeps the
/// diagonal (at most 100 per face) and the face factor finite where φ_i ≥ 0 or the surface nearly
/// touches the centre; the row is then nearly p = 0, which is what a surface that close means.
pub const THETA_MIN: f32 = surge_core::surface::GHOST_THETA_MIN;

/// Kernel radius R of the level set's weighted mean, in cells. 1.5 is the most the 3×3×3
/// neighbourhood of a cell centre holds whole.
pub const KERNEL_CELLS: f32 = surge_core::surface::GHOST_KERNEL_CELLS;

/// The level set's radius r and kernel radius R (m) for cells of `dx` m seeded with
/// `particles_per_cell` particles.
pub fn radii(dx: f32, particles_per_cell: u32) -> (f32, f32) {
    surge_core::surface::ghost_radii(dx, particles_per_cell)
}

/// The fraction θ of the way from a fluid cell's centre (level set `phi_fluid`) to an air cell's
/// (`phi_air`) at which the surface lies, clamped as the module docs say.
#[inline]
pub fn theta(phi_fluid: f32, phi_air: f32) -> f32 {
    // Written so that a NaN takes the branch of the clamped cases (NaN φ_air: θ = 1).
    if phi_air > 0.0 {
        if phi_fluid < 0.0 {
            (phi_fluid / (phi_fluid - phi_air)).clamp(THETA_MIN, 1.0)
        } else {
            THETA_MIN
        }
    } else {
        1.0
    }
}

/// The free surface's condition as the projection and the surface tension's right-hand side see
/// it: where the surface lies between a fluid and an air cell centre (θ from the level set `phi`,
/// or 1, the air cell's centre, without it) and the liquid's pressure there (`jump`,
/// `crate::tension`, or 0 without surface tension).
#[derive(Clone, Copy, Debug, Default)]
pub struct Interface<'a> {
    /// The level set at the cell centres (ghost fluid), m.
    pub phi: Option<&'a [f32]>,
    /// The surface tension's pressure jump σκ at the centres of the fluid cells with an air
    /// face-neighbour, Pa (0 elsewhere; `crate::tension`).
    pub jump: Option<&'a [f32]>,
}

impl Interface<'_> {
    /// θ of the face between fluid cell `fluid` and air cell `air`, and the liquid's pressure
    /// p_Γ at the surface across it, Pa: the fluid cell's jump σκ (`crate::tension`).
    #[inline]
    pub fn across(&self, fluid: usize, air: usize) -> (f32, f64) {
        let theta = self.phi.map_or(1.0, |phi| theta(phi[fluid], phi[air]));
        let p = self.jump.map_or(0.0, |j| f64::from(j[fluid]));
        (theta, p)
    }

    /// The pressure difference `p_hi − p_lo` the projection subtracts across the face between
    /// cells `lo` and `hi` (types `a`, `b`; one fluid, neither solid) from the solved `pressure`:
    /// across a fluid–air face the air side holds the ghost pressure, so the difference is
    /// `(p_Γ − p_fluid)/θ` in the face's direction (the air cell's own entry, 0, is added so
    /// that without a jump this is the plain difference over θ, bit for bit).
    #[inline]
    pub fn difference(
        &self,
        (a, b): (CellType, CellType),
        lo: usize,
        hi: usize,
        pressure: &[f64],
    ) -> f64 {
        match (a, b) {
            (CellType::Fluid, CellType::Air) => {
                let (theta, p) = self.across(lo, hi);
                ((pressure[hi] + p) - pressure[lo]) / f64::from(theta)
            }
            (CellType::Air, CellType::Fluid) => {
                let (theta, p) = self.across(hi, lo);
                (pressure[hi] - (pressure[lo] + p)) / f64::from(theta)
            }
            _ => pressure[hi] - pressure[lo],
        }
    }
}

/// θ of the face between cells `a` and `b` when one is fluid and the other air, else 1: the
/// projection divides that face's pressure difference by it.
#[inline]
pub fn face_theta(cell_type: &[CellType], phi: &[f32], a: usize, b: usize) -> f32 {
    match (cell_type[a], cell_type[b]) {
        (CellType::Fluid, CellType::Air) => theta(phi[a], phi[b]),
        (CellType::Air, CellType::Fluid) => theta(phi[b], phi[a]),
        _ => 1.0,
    }
}

/// Whether cell `c` lies in the surface band: fluid with an air face-neighbour or air with a fluid
/// one.
pub fn in_band(grid: &Grid, cell_type: &[CellType], c: usize) -> bool {
    let other = match cell_type[c] {
        CellType::Fluid => CellType::Air,
        CellType::Air => CellType::Fluid,
        CellType::Solid => return false,
    };
    let [nx, ny, nz] = grid.dims;
    let [i, j, k] = grid.cell_coords(c);
    let (nxy, t) = (nx * ny, |n: usize| cell_type[n] == other);
    (i > 0 && t(c - 1))
        || (i + 1 < nx && t(c + 1))
        || (j > 0 && t(c - nx))
        || (j + 1 < ny && t(c + nx))
        || (k > 0 && t(c - nxy))
        || (k + 1 < nz && t(c + nxy))
}

/// The level set at every cell centre (module docs), m, into `phi` (resized to the cell count).
/// `positions` are the particles' world positions, `bins` their binning by cell. Without
/// obstacles; [`cell_phi_with_solids`] mirrors the particles across them too.
pub fn cell_phi(
    grid: &Grid,
    cell_type: &[CellType],
    positions: &[glam::Vec3],
    bins: &CellBins,
    particles_per_cell: u32,
    phi: &mut Vec<f32>,
) {
    cell_phi_with_solids(
        grid,
        cell_type,
        positions,
        bins,
        particles_per_cell,
        None,
        glam::Vec3::ZERO,
        phi,
    );
}

/// The obstacles' signed distance φ_s (m, negative inside) and its gradient at world position `x`,
/// trilinear in the node values `node_phi` (`SolidField::node_phi`, (nx+1)(ny+1)(nz+1) nodes,
/// x fastest; `x` is clamped to the grid). The gradient is that of the trilinear interpolant in
/// the node cell holding `x` (dimensionless and not normalised: shorter than 1 where the surface
/// curves within the cell).
pub fn solid_distance(grid: &Grid, node_phi: &[f32], x: glam::Vec3) -> (f32, glam::Vec3) {
    let [nx, ny, nz] = grid.dims;
    let (mx, my) = (nx + 1, ny + 1);
    let inv_dx = 1.0 / grid.dx;
    // Base node and fraction per axis; the base stays one node short of the last, so that the
    // cell's eight nodes exist, and the fraction is clamped to the cell.
    let axis = |v: f32, n: usize| -> (usize, f32) {
        let f = v * inv_dx;
        let b = (f.floor().max(0.0) as usize).min(n - 1);
        (b, (f - b as f32).clamp(0.0, 1.0))
    };
    let (i, tx) = axis(x.x, nx);
    let (j, ty) = axis(x.y, ny);
    let (k, tz) = axis(x.z, nz);
    let n = |a: usize, b: usize, c: usize| node_phi[(i + a) + mx * ((j + b) + my * (k + c))];
    let (sx, sy, sz) = (1.0 - tx, 1.0 - ty, 1.0 - tz);
    // The four edges along x, their values at tx and their differences along x.
    let e00 = sx * n(0, 0, 0) + tx * n(1, 0, 0);
    let e10 = sx * n(0, 1, 0) + tx * n(1, 1, 0);
    let e01 = sx * n(0, 0, 1) + tx * n(1, 0, 1);
    let e11 = sx * n(0, 1, 1) + tx * n(1, 1, 1);
    let d00 = n(1, 0, 0) - n(0, 0, 0);
    let d10 = n(1, 1, 0) - n(0, 1, 0);
    let d01 = n(1, 0, 1) - n(0, 0, 1);
    let d11 = n(1, 1, 1) - n(0, 1, 1);
    let f0 = sy * e00 + ty * e10;
    let f1 = sy * e01 + ty * e11;
    let value = sz * f0 + tz * f1;
    let gx = sz * (sy * d00 + ty * d10) + tz * (sy * d01 + ty * d11);
    let gy = sz * (e10 - e00) + tz * (e11 - e01);
    let gz = f1 - f0;
    (value, glam::Vec3::new(gx, gy, gz) * inv_dx)
}

/// [`cell_phi`] with obstacles (`node_phi`: `SolidField::node_phi`, `None` without any, which is
/// [`cell_phi`] bit for bit): as the domain walls reflect the particles, so do the solids, so that
/// a solid does not push x̄ away from itself (module docs, "Obstacles"). `down` is gravity's unit
/// direction (zero without gravity); the images keep their heights along it.
#[allow(clippy::too_many_arguments)]
pub fn cell_phi_with_solids(
    grid: &Grid,
    cell_type: &[CellType],
    positions: &[glam::Vec3],
    bins: &CellBins,
    particles_per_cell: u32,
    node_phi: Option<&[f32]>,
    down: glam::Vec3,
    phi: &mut Vec<f32>,
) {
    let (r, big_r) = radii(grid.dx, particles_per_cell);
    let inv_r2 = 1.0 / (big_r * big_r);
    let [nx, ny, nz] = grid.dims;
    phi.resize(grid.cell_count(), 0.0);
    phi.par_iter_mut().enumerate().for_each(|(c, out)| {
        if !in_band(grid, cell_type, c) {
            *out = if cell_type[c] == CellType::Air {
                big_r - r
            } else {
                -r
            };
            return;
        }
        let [i, j, k] = grid.cell_coords(c);
        let x = glam::Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * grid.dx;
        let extent = grid.extent();
        // Whether a solid lies within reach of this cell's kernel: only then are the particles'
        // mirror images across it searched for. A particle's image lies within R of x only if
        // the solid's surface does, so the test is φ_s(x) < R, on the mean of the cell's eight
        // node values, with a cell's margin for the interpolation's error on a curved surface.
        let solids = node_phi.filter(|np| reaches_solid(grid, np, [i, j, k], big_r));
        let (mut sw, mut sx) = (0.0f32, glam::Vec3::ZERO);
        // One particle (or image) at offset d from x into the weighted sums: weight (1 − d²/R²)³
        // within R (shaders/ghost_phi.wgsl's `add_term`, the same operations in the same order).
        let mut add = |d: glam::Vec3| {
            let q = (d.x * d.x + d.y * d.y + d.z * d.z) * inv_r2;
            if q < 1.0 {
                let s = 1.0 - q;
                let w = s * s * s;
                sw += w;
                sx += w * d;
            }
        };
        // Neighbour offsets −1, 0, 1 per axis; one beyond a domain wall reads the mirror image of
        // the cell inside it (particles reflected across the wall), so that the wall does not
        // pull x̄ inwards and a level surface stays level up to the wall.
        let side = |n: usize, len: usize, o: i32| -> (usize, i32) {
            match (n as i64 + i64::from(o), o) {
                (-1, _) => (0, -1),
                (m, _) if m == len as i64 => (len - 1, 1),
                (m, _) => (m as usize, 0),
            }
        };
        for ok in -1..=1 {
            let (kk, mz) = side(k, nz, ok);
            for oj in -1..=1 {
                let (jj, my) = side(j, ny, oj);
                for oi in -1..=1 {
                    let (ii, mx) = side(i, nx, oi);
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
                        add(d);
                        let Some(np) = solids else { continue };
                        // The particle's image across the solid: reflected across the vertical
                        // plane (the one holding gravity's direction `down`) through the nearest
                        // point of the solid's surface, p − 2φ_s(p)·(n − (n·ĝ)ĝ), n the unit
                        // gradient of φ_s (the trilinear gradient is shorter than 1 where the
                        // surface curves); where the solid is near level, a plane tilted towards
                        // its tangent plane ([`mirror_step`]). A reflection across a vertical plane keeps every
                        // point's height, so a level surface's image is level at the same height:
                        // across the solid's own tangent plane instead, a surface meeting a
                        // sloping solid (a sphere below its equator) would be mirrored into a
                        // slope and bend the level set (a still pool around a piercing sphere
                        // then moved at 0.11 m/s, 0.04 this way). Without gravity ĝ = 0 and it
                        // is the tangent plane's reflection. Only particles within R of a solid
                        // have an image within R of x, and only images inside a solid count
                        // (where the solid's surface is level, n − (n·ĝ)ĝ vanishes and the image
                        // would be the particle itself). Its offset from x is the wall-mirrored
                        // particle's offset d minus the wall-mirrored shift, the same image as
                        // mirroring the solid's image across the walls, with the offsets' finer
                        // rounding.
                        let xp = positions[p as usize];
                        let (phi_s, g) = solid_distance(grid, np, xp);
                        let len = g.length();
                        if !(phi_s < big_r && len > 0.0) {
                            continue;
                        }
                        let n = g / len;
                        let mut step = mirror_step(n, down, phi_s);
                        let inside = solid_distance(grid, np, xp - step).0 < 0.0;
                        if !inside {
                            continue;
                        }
                        for a in 0..3 {
                            if mirror[a] != 0 {
                                step[a] = -step[a];
                            }
                        }
                        add(d - step);
                    }
                }
            }
        }
        // x̄ − x is summed from the offsets x_p − x, not from the positions: offsets of a cell or
        // so round far finer than positions of the domain's size, which left columns of a still
        // tank with level sets a few 1e-9 m apart and the liquid moving at 1e-6 m/s.
        *out = if sw > 0.0 {
            (sx / sw).length() - r
        } else {
            big_r - r
        };
    });
    if let Some(np) = node_phi {
        extend_beside_solids(grid, cell_type, np, down, big_r, phi);
    }
}

/// The shift `p − p'` from a particle p at distance `phi_s` (m) outside a solid to its image p'
/// across the plane through its nearest solid point whose unit normal is `m/|m|`,
/// `m = n − s(n·ĝ)ĝ`: n the solid's unit normal at p, ĝ = `down`, and
/// `s = min(1, |n − (n·ĝ)ĝ| / GHOST_LEVEL_PART)` ([`surge_core::surface::GHOST_LEVEL_PART`]).
/// Where the solid is steep (s = 1) that is the vertical plane, which keeps every point's height,
/// so that a level surface's image is level at the same height: across the solid's tangent plane
/// instead, a surface meeting a sloping solid (a sphere below its equator) would be mirrored into
/// a slope and bend the level set (a still pool around a piercing sphere moved at 0.11 m/s, 0.04
/// this way). Where the solid is level (s = 0: a box's top under the surface) the vertical plane
/// would move no particle into the solid, and the tangent plane mirrors the liquid above it onto
/// the liquid missing below: the seeding lattice onto itself when the top lies on a multiple of
/// half a cell. Without gravity it is the tangent plane. The shift is `2φ_s(n·m)/|m|²·m`.
#[inline]
pub fn mirror_step(n: glam::Vec3, down: glam::Vec3, phi_s: f32) -> glam::Vec3 {
    let nd = n.x * down.x + n.y * down.y + n.z * down.z;
    let level = n - nd * down;
    let part = (level.x * level.x + level.y * level.y + level.z * level.z).sqrt();
    let s = (part / surge_core::surface::GHOST_LEVEL_PART).min(1.0);
    let m = n - (s * nd) * down;
    let mm = m.x * m.x + m.y * m.y + m.z * m.z;
    let nm = n.x * m.x + n.y * m.y + n.z * m.z;
    m * (2.0 * phi_s * nm / mm)
}

/// Whether a solid lies within reach of the level set's kernel (radius `big_r`, m) at the centre
/// of cell `[i, j, k]`: the mean of the cell's eight node distances (`node_phi`) below R + Δx, a
/// cell's margin for the trilinear interpolation's error on a curved surface. A particle's image
/// across a solid lies within R of the centre only if the solid's surface does.
pub fn reaches_solid(grid: &Grid, node_phi: &[f32], ijk: [usize; 3], big_r: f32) -> bool {
    crate::solid::cell_centre_phi(grid, node_phi, ijk) < big_r + grid.dx
}

/// Carries the level set into the band cells within reach of a solid (module docs, "Obstacles"):
/// such a cell takes, bit for bit, φ of the nearest band cell of its own type out of every
/// solid's reach along the level face directions (±x, ±y, ±z but along the axis gravity leans
/// along most; all six without gravity), within [`surge_core::surface::GHOST_EXTEND_STEPS`]
/// cells, every cell on the way of that type and in the band; at equal distance the direction
/// further from the solid's normal's level part `n − (n·ĝ)ĝ` (ĝ = `down`). Along a level
/// direction a level surface keeps its height, so a still surface beside a solid is placed
/// exactly where it is placed away from it, as if it met the solid at a right angle. A cell that
/// finds no such cell (every path leaves the grid, meets a solid, or meets a cell out of the band
/// or of the other type first) keeps the mirrored level set [`cell_phi_with_solids`] gave it.
/// Reads only cells out of reach and writes only cells within it, so the order does not matter
/// (the GPU twin does it in place).
fn extend_beside_solids(
    grid: &Grid,
    cell_type: &[CellType],
    node_phi: &[f32],
    down: glam::Vec3,
    big_r: f32,
    phi: &mut [f32],
) {
    let dims = grid.dims.map(|n| n as i64);
    let source = |c: usize| -> Option<usize> {
        let q = grid.cell_coords(c);
        if !in_band(grid, cell_type, c) || !reaches_solid(grid, node_phi, q, big_r) {
            return None;
        }
        let x = glam::Vec3::new(q[0] as f32 + 0.5, q[1] as f32 + 0.5, q[2] as f32 + 0.5) * grid.dx;
        let n = solid_distance(grid, node_phi, x).1;
        let level = n - n.dot(down) * down;
        // The level face directions: ±x, ±y, ±z but along the axis gravity leans along most
        // (all six without gravity). The source is the nearest band cell along them, at equal
        // distance the one along the larger e·level (away from the solid), then the first
        // direction. A path towards the solid usually meets it, but may pass a corner.
        let vertical = surge_core::obstacle::fill_up(down.to_array()).map(|(a, _)| a);
        let mut best: Option<(u32, f32, usize)> = None;
        'dirs: for d in 0..6 {
            let (axis, step) = (d / 2, if d % 2 == 0 { 1i64 } else { -1 });
            let score = step as f32 * level[axis];
            if Some(axis) == vertical {
                continue;
            }
            let mut m = q.map(|v| v as i64);
            for steps in 1..=surge_core::surface::GHOST_EXTEND_STEPS {
                m[axis] += step;
                if m[axis] < 0 || m[axis] >= dims[axis] {
                    continue 'dirs;
                }
                let mq = m.map(|v| v as usize);
                let mc = grid.cell_index(mq[0], mq[1], mq[2]);
                if cell_type[mc] != cell_type[c] || !in_band(grid, cell_type, mc) {
                    continue 'dirs;
                }
                if !reaches_solid(grid, node_phi, mq, big_r) {
                    let better = best.is_none_or(|(bs, bscore, _)| {
                        steps < bs || (steps == bs && score > bscore)
                    });
                    if better {
                        best = Some((steps, score, mc));
                    }
                    continue 'dirs;
                }
            }
        }
        best.map(|(_, _, m)| m)
    };
    let sources: Vec<(usize, usize)> = (0..grid.cell_count())
        .into_par_iter()
        .filter_map(|c| source(c).map(|m| (c, m)))
        .collect();
    for (c, m) in sources {
        phi[c] = phi[m];
    }
}

/// The six face-neighbours of cell `(i, j, k)`, −x, +x, −y, +y, −z, +z: whether it lies inside the
/// grid, its cell index (meaningless outside), the axis of the face between and that face's
/// lattice coordinates.
pub(crate) fn face_neighbours(
    grid: &Grid,
    [i, j, k]: [usize; 3],
) -> [(bool, usize, usize, [usize; 3]); 6] {
    let [nx, ny, nz] = grid.dims;
    let (nxy, c) = (nx * ny, grid.cell_index(i, j, k));
    [
        (i > 0, c.wrapping_sub(1), 0, [i, j, k]),
        (i + 1 < nx, c + 1, 0, [i + 1, j, k]),
        (j > 0, c.wrapping_sub(nx), 1, [i, j, k]),
        (j + 1 < ny, c + nx, 1, [i, j + 1, k]),
        (k > 0, c.wrapping_sub(nxy), 2, [i, j, k]),
        (k + 1 < nz, c + nxy, 2, [i, j, k + 1]),
    ]
}

/// Adds the ghost-fluid diagonal to `system` (built for `cell_type` with the first-order rule,
/// each open air face adding its weight w to the diagonal): `w·(1/θ − 1)` per fluid–air face.
/// `open` holds the obstacles' face open fractions (`SolidField::open`), `None` without obstacles
/// (every interior face open).
pub fn add_ghost_diagonal(
    system: &mut PoissonSystem,
    grid: &Grid,
    cell_type: &[CellType],
    phi: &[f32],
    open: Option<&FaceArrays>,
) {
    let [nx, ny, _] = grid.dims;
    let nxy = nx * ny;
    system
        .diag
        .par_chunks_mut(nxy.max(1))
        .enumerate()
        .for_each(|(k, diag)| {
            for j in 0..ny {
                for i in 0..nx {
                    let c = grid.cell_index(i, j, k);
                    if cell_type[c] != CellType::Fluid || diag[i + nx * j] == 0.0 {
                        continue;
                    }
                    let mut extra = 0.0f32;
                    for (inside, n, axis, f) in face_neighbours(grid, [i, j, k]) {
                        if !inside || cell_type[n] != CellType::Air {
                            continue;
                        }
                        let w =
                            open.map_or(1.0, |o| o[axis][grid.face_index(axis, f[0], f[1], f[2])]);
                        if w > 0.0 {
                            extra += w * (1.0 / theta(phi[c], phi[n]) - 1.0);
                        }
                    }
                    diag[i + nx * j] += extra;
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bin::bin_particles;

    #[test]
    fn theta_is_the_zero_crossing_and_clamped() {
        assert!((theta(-0.25, 0.75) - 0.25).abs() < 1e-7);
        assert_eq!(theta(-1.0, 1.0), 0.5);
        assert_eq!(theta(-0.5, -0.1), 1.0, "air centre inside the liquid");
        assert_eq!(
            theta(0.1, 0.5),
            THETA_MIN,
            "fluid centre outside the liquid"
        );
        assert_eq!(theta(-1e-6, 1.0), THETA_MIN);
        assert_eq!(theta(-0.5, f32::NAN), 1.0);
    }

    /// A flat surface seeded on the 8-a-cell lattice: the zero crossing of φ between the top fluid
    /// cell's centre and the air cell's above lies within 0.1Δx of the surface, for a surface on a
    /// cell face and one half-way through a cell (the first-order condition puts it 0.5Δx and Δx
    /// off).
    #[test]
    fn flat_surface_is_placed_within_a_tenth_of_a_cell() {
        let dx = 0.01f32;
        let grid = Grid::new([6, 8, 6], dx);
        for h_cells in [4.0f32, 4.5] {
            let mut positions = Vec::new();
            for k in 0..12 {
                for j in 0..16 {
                    for i in 0..12 {
                        let p = glam::Vec3::new(
                            (i as f32 + 0.5) * 0.5,
                            (j as f32 + 0.5) * 0.5,
                            (k as f32 + 0.5) * 0.5,
                        );
                        if p.y < h_cells {
                            positions.push(p * dx);
                        }
                    }
                }
            }
            let mut bins = CellBins::default();
            bin_particles(&grid, &positions, &mut bins);
            let cell_type: Vec<CellType> = (0..grid.cell_count())
                .map(|c| {
                    if bins.count(c) > 0 {
                        CellType::Fluid
                    } else {
                        CellType::Air
                    }
                })
                .collect();
            let mut phi = Vec::new();
            cell_phi(&grid, &cell_type, &positions, &bins, 8, &mut phi);
            let jf = (h_cells - 0.25).floor() as usize;
            let (f, a) = (grid.cell_index(3, jf, 3), grid.cell_index(3, jf + 1, 3));
            assert_eq!(
                (cell_type[f], cell_type[a]),
                (CellType::Fluid, CellType::Air)
            );
            let surface = jf as f32 + 0.5 + theta(phi[f], phi[a]);
            assert!(
                (surface - h_cells).abs() < 0.1,
                "surface at {h_cells} cells placed at {surface} (φ {} {})",
                phi[f],
                phi[a]
            );
        }
    }
}
