//! Obstacles on the CPU: the solid's signed distance at grid nodes, the open fraction of
//! every face, and the passes that read them — classification, the solid boundary condition, the
//! variational (face-weighted) pressure system of Batty, Bertails & Bridson (2007), the projection,
//! and the particle constraint that keeps every particle out of every solid.
//!
//! # Faces
//! φ_s is evaluated at the cell corners (nodes) at the substep's end. A face's open fraction
//! `w ∈ [0, 1]` is one minus the fraction of its square inside the solid, from its four corner
//! values ([`surge_core::obstacle::face_open_fraction`]); the domain walls have `w = 0`. Fractions
//! below [`MIN_OPEN`] count as closed, so no row of the pressure system has a vanishing diagonal.
//! A cell all of whose six faces are closed is SOLID; the others are FLUID (holding a particle) or
//! AIR as without obstacles. `u_s` on a face is the normal component of the nearest obstacle's
//! rigid velocity at the face centre (0 for obstacles at rest).
//!
//! # Pressure (Batty et al. 2007; Bridson 2015 §7.1.3)
//! With the face-area weights the discrete divergence of a fluid cell is
//! `Δx·d_c = Σ_f ±(w_f u_f + (1 − w_f) u_s,f)` (the liquid's flux plus the solid's through the
//! closed part of each face), the matrix row is `diag = Σ_f w_f` over the faces to non-solid
//! neighbours (an air neighbour is Dirichlet, p = 0), the coupling to a fluid neighbour is `w_f`,
//! and the projection updates every face with `w_f > 0` next to fluid; faces with `w_f = 0` take
//! `u_s`. With every interior `w = 1` this is the unweighted system of `pressure/mod.rs`. The
//! hydrostatic pressure stays the exact discrete solution for any weights, and a moving solid's
//! displaced volume enters through `(1 − w_f) u_s,f`.
//!
//! # Particles
//! After advection every particle is checked against each obstacle along its path *in that
//! obstacle's frame* (start position in the start pose's frame, end position in the end pose's),
//! so a fast particle cannot cross a thin wall and a fast wall cannot jump over a particle: the
//! path is sampled every ½Δx and, at the first sample within [`PUSH_MARGIN`] of the surface, the
//! particle stops at the last free point (refined by bisection). Then any particle still within
//! the margin of the union (a corner, two obstacles touching, a wall closing in) is pushed out along
//! ∇φ_s a few times, and clamped to the domain. What still lies inside a solid or outside the
//! domain is counted: `particles_in_solid`, which must stay 0.

use glam::Vec3;
use rayon::prelude::*;
use surge_core::obstacle::{SolidState, face_open_fraction};
use surge_core::{CellType, Grid, ObstacleSet, Scene};

use crate::bin::CellBins;
use crate::field::FaceArrays;
use crate::pressure::PoissonSystem;

pub use surge_core::obstacle::{LIQUID_FILL_PASSES, MIN_OPEN, PUSH_MARGIN};

/// The mean of the solids' node distances `node_phi` (m) at the eight corners of cell `[i, j, k]`,
/// summed in corner order (x fastest): the cell centre's distance as the liquid fill and the
/// ghost-fluid level set's reach test read it (the GPU's `centre_phi` in `solid_grid.wgsl` and
/// `reaches_solid` in `ghost_phi.wgsl` sum in the same order).
pub fn cell_centre_phi(grid: &Grid, node_phi: &[f32], [i, j, k]: [usize; 3]) -> f32 {
    let [nx, ny, _] = grid.dims;
    let (mx, my) = (nx + 1, ny + 1);
    let mut sum = 0.0;
    for n in 0..8 {
        let (a, b, d) = (i + (n & 1), j + ((n >> 1) & 1), k + (n >> 2));
        sum += node_phi[a + mx * (b + my * d)];
    }
    sum * 0.125
}

/// Push-out iterations against the union of obstacles.
const PUSH_ITERATIONS: usize = 8;
/// Bisection steps refining where a particle's path meets a solid.
const BISECTIONS: usize = 8;

/// The obstacles of a scene on the grid: node distances and face fractions of the current substep.
#[derive(Clone, Debug)]
pub struct SolidField {
    /// The obstacles, ready to evaluate.
    pub set: ObstacleSet,
    /// φ_s at the nodes `(nx+1)·(ny+1)·(nz+1)`, x fastest, metres.
    pub node_phi: Vec<f32>,
    /// Open fraction of every face, per component (0 on the domain walls).
    pub open: FaceArrays,
    /// Normal solid velocity on every face that is not fully open (0 elsewhere), m/s.
    pub solid_velocity: FaceArrays,
    /// Time of the substep end the fields were computed for (`None`: never).
    computed_at: Option<(f64, f64)>,
    /// The side of a cell that lies above it, against gravity (axis, whether the + side;
    /// [`surge_core::obstacle::fill_up`]), or `None` without gravity: the liquid fill of
    /// [`SolidField::classify`] does not count air there as drying a cut cell.
    pub fill_up: Option<(usize, bool)>,
    /// Positions before advection (scratch of [`SolidField::constrain_particles`]).
    pub previous: Vec<Vec3>,
}

impl SolidField {
    /// The scene's obstacles on `grid`, or `None` when it has none (the passes then run their
    /// unweighted versions, bit-identical to a build without obstacles).
    pub fn new(scene: &Scene, grid: &Grid) -> Option<Self> {
        if scene.obstacles.is_empty() {
            return None;
        }
        let [nx, ny, nz] = grid.dims;
        Some(Self {
            set: ObstacleSet::new(&scene.obstacles, f64::from(grid.dx)),
            node_phi: vec![0.0; (nx + 1) * (ny + 1) * (nz + 1)],
            open: [0, 1, 2].map(|a| vec![0.0; grid.face_count(a)]),
            solid_velocity: [0, 1, 2].map(|a| vec![0.0; grid.face_count(a)]),
            computed_at: None,
            fill_up: surge_core::obstacle::fill_up(scene.physics.gravity.map(|g| g as f32)),
            previous: Vec::new(),
        })
    }

    /// Largest solid speed during `[t0, t1]`, m/s (enters the CFL step).
    pub fn max_speed(&self, t0: f64, t1: f64) -> f64 {
        self.set.max_speed(t0, t1)
    }

    /// Node distances, face fractions and face solid velocities for the substep `[t0, t1]` (the
    /// solid at `t1`). Obstacles at rest are computed once.
    pub fn update(&mut self, grid: &Grid, t0: f64, t1: f64) {
        if self.computed_at.is_some() && !self.set.any_moving() {
            return;
        }
        if self.computed_at == Some((t0, t1)) {
            return;
        }
        self.computed_at = Some((t0, t1));
        let st = self.set.state(t0, t1);
        let dx = grid.dx;
        let [nx, ny, _] = grid.dims;
        let (mx, my) = (nx + 1, ny + 1);
        self.node_phi
            .par_chunks_mut(mx * my)
            .enumerate()
            .for_each(|(k, slab)| {
                for j in 0..my {
                    for i in 0..mx {
                        let x = Vec3::new(i as f32, j as f32, k as f32) * dx;
                        slab[i + mx * j] = st.phi(x);
                    }
                }
            });
        let node = |i: usize, j: usize, k: usize| self.node_phi[i + mx * (j + my * k)];
        let moving = st.motion.iter().any(Option::is_some);
        for axis in 0..3 {
            let fd = grid.face_dims(axis);
            let open = &mut self.open[axis];
            let us = &mut self.solid_velocity[axis];
            open.par_chunks_mut(fd[0] * fd[1])
                .zip(us.par_chunks_mut(fd[0] * fd[1]))
                .enumerate()
                .for_each(|(k, (open, us))| {
                    for j in 0..fd[1] {
                        for i in 0..fd[0] {
                            let f = i + fd[0] * j;
                            let ijk = [i, j, k];
                            if ijk[axis] == 0 || ijk[axis] == grid.dims[axis] {
                                open[f] = 0.0;
                                us[f] = 0.0;
                                continue;
                            }
                            // The face's corners in cyclic order over the two other axes.
                            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
                            let corner = |da: usize, db: usize| {
                                let mut c = ijk;
                                c[a] += da;
                                c[b] += db;
                                node(c[0], c[1], c[2])
                            };
                            let phi = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                            let w = face_open_fraction(phi, dx);
                            open[f] = if w < MIN_OPEN { 0.0 } else { w };
                            us[f] = if moving && open[f] < 1.0 {
                                let mut x = Vec3::from(Grid::face_offset(axis));
                                x += Vec3::new(i as f32, j as f32, k as f32);
                                st.velocity(x * dx)[axis]
                            } else {
                                0.0
                            };
                        }
                    }
                });
        }
    }

    /// Whether every face of cell `(i, j, k)` is closed.
    #[inline]
    fn enclosed(&self, grid: &Grid, [i, j, k]: [usize; 3]) -> bool {
        let o = |a: usize, i, j, k| self.open[a][grid.face_index(a, i, j, k)];
        o(0, i, j, k) == 0.0
            && o(0, i + 1, j, k) == 0.0
            && o(1, i, j, k) == 0.0
            && o(1, i, j + 1, k) == 0.0
            && o(2, i, j, k) == 0.0
            && o(2, i, j, k + 1) == 0.0
    }

    /// Pass 4 with obstacles: SOLID where every face is closed, else FLUID with a particle, else
    /// AIR; then an empty cell whose centre lies inside a solid becomes FLUID when an open face
    /// joins it to FLUID and none joins it to AIR whose centre lies outside the solids, except
    /// the face above it ([`SolidField::fill_up`]) (repeated while that changes anything, at
    /// most [`LIQUID_FILL_PASSES`] times). Particles never enter the solid part of a cut cell,
    /// so such a cell can be empty though liquid surrounds it; as AIR it would put a free surface
    /// (p = 0) inside the liquid. A cut cell beside or above open air is above the liquid's
    /// surface, though: filled, the cut cells of a solid that pierces the surface climbed the
    /// solid one pass at a time, liquid above the waterline that the ghost-fluid surface gives
    /// p ≈ 0 (a still pool around a cylinder then moved at 8e-2 m/s).
    pub fn classify(&self, grid: &Grid, bins: &CellBins, cell_type: &mut [CellType]) {
        cell_type.par_iter_mut().enumerate().for_each(|(c, t)| {
            *t = if self.enclosed(grid, grid.cell_coords(c)) {
                CellType::Solid
            } else if bins.count(c) > 0 {
                CellType::Fluid
            } else {
                CellType::Air
            };
        });
        let centre_phi = |ijk| cell_centre_phi(grid, &self.node_phi, ijk);
        for _ in 0..LIQUID_FILL_PASSES {
            let before: Vec<CellType> = cell_type.to_vec();
            let changed = cell_type
                .par_iter_mut()
                .enumerate()
                .map(|(c, t)| {
                    if *t != CellType::Air {
                        return false;
                    }
                    let ijk = grid.cell_coords(c);
                    if centre_phi(ijk) >= 0.0 {
                        return false;
                    }
                    // The neighbour across the open face on side `plus` of axis `a`, if any.
                    let across = |a: usize, plus: bool| -> Option<(usize, [usize; 3])> {
                        let mut q = ijk;
                        let face = if plus {
                            q[a] += 1;
                            if q[a] == grid.dims[a] {
                                return None;
                            }
                            q
                        } else {
                            if q[a] == 0 {
                                return None;
                            }
                            q[a] -= 1;
                            ijk
                        };
                        let open = self.open[a][grid.face_index(a, face[0], face[1], face[2])];
                        (open > 0.0).then(|| (grid.cell_index(q[0], q[1], q[2]), q))
                    };
                    let sides = || (0..3).flat_map(|a| [(a, false), (a, true)]);
                    let wet = sides().any(|(a, plus)| {
                        across(a, plus).is_some_and(|(n, _)| before[n] == CellType::Fluid)
                    });
                    // Dry: an open face joins it to air out of the solids beside or below it
                    // (not above: that is a cut cell just under the liquid's surface).
                    let dry = sides().any(|side| {
                        Some(side) != self.fill_up
                            && across(side.0, side.1).is_some_and(|(n, q)| {
                                before[n] == CellType::Air && centre_phi(q) >= 0.0
                            })
                    });
                    let wet = wet && !dry;
                    if wet {
                        *t = CellType::Fluid;
                    }
                    wet
                })
                .reduce(|| false, |a, b| a || b);
            if !changed {
                break;
            }
        }
    }

    /// Pass 7 with obstacles: every closed face (the domain walls included) takes the solid's
    /// normal velocity.
    pub fn enforce_boundary(&self, velocity: &mut FaceArrays) {
        for (axis, vel) in velocity.iter_mut().enumerate() {
            vel.par_iter_mut()
                .zip(&self.open[axis])
                .zip(&self.solid_velocity[axis])
                .for_each(|((u, &w), &us)| {
                    if w == 0.0 {
                        *u = us;
                    }
                });
        }
    }

    /// `Δx·d_c`: the weighted net outflow of cell `(i, j, k)` (module docs), m/s.
    #[inline]
    fn outflow(&self, grid: &Grid, velocity: &FaceArrays, [i, j, k]: [usize; 3]) -> f64 {
        let flux = |a: usize, i, j, k| {
            let f = grid.face_index(a, i, j, k);
            let w = f64::from(self.open[a][f]);
            w * f64::from(velocity[a][f]) + (1.0 - w) * f64::from(self.solid_velocity[a][f])
        };
        (flux(0, i + 1, j, k) - flux(0, i, j, k))
            + (flux(1, i, j + 1, k) - flux(1, i, j, k))
            + (flux(2, i, j, k + 1) - flux(2, i, j, k))
    }

    /// Pass 8 with obstacles: the right-hand side `b = −(ρΔx/Δt)·Δx d_c` of the fluid cells (0
    /// elsewhere), as `divergence::pressure_rhs`. Returns the largest |d_c| before projection, 1/s.
    pub fn pressure_rhs(
        &self,
        grid: &Grid,
        velocity: &FaceArrays,
        cell_type: &[CellType],
        density: f64,
        dt: f64,
        rhs: &mut Vec<f64>,
    ) -> f64 {
        rhs.resize(grid.cell_count(), 0.0);
        let scale = -density * f64::from(grid.dx) / dt;
        rhs.par_iter_mut()
            .enumerate()
            .map(|(c, b)| {
                if cell_type[c] != CellType::Fluid {
                    *b = 0.0;
                    return 0.0;
                }
                let d = self.outflow(grid, velocity, grid.cell_coords(c));
                *b = scale * d;
                d.abs()
            })
            .reduce(|| 0.0, f64::max)
            / f64::from(grid.dx)
    }

    /// Largest |d_c| over fluid cells, 1/s (after projection: what the solve drove to 0).
    pub fn max_divergence(
        &self,
        grid: &Grid,
        velocity: &FaceArrays,
        cell_type: &[CellType],
    ) -> f64 {
        (0..grid.cell_count())
            .into_par_iter()
            .filter(|&c| cell_type[c] == CellType::Fluid)
            .map(|c| self.outflow(grid, velocity, grid.cell_coords(c)).abs())
            .reduce(|| 0.0, f64::max)
            / f64::from(grid.dx)
    }

    /// Pass 9's matrix with face weights (module docs), in `PoissonSystem`'s layout.
    pub fn rebuild_system(&self, grid: &Grid, cell_type: &[CellType], system: &mut PoissonSystem) {
        let n = grid.cell_count();
        system.dims = grid.dims;
        for v in [
            &mut system.diag,
            &mut system.plus_x,
            &mut system.plus_y,
            &mut system.plus_z,
        ] {
            v.clear();
            v.resize(n, 0.0);
        }
        let [nx, ny, nz] = grid.dims;
        let nxy = nx * ny;
        system
            .diag
            .par_chunks_mut(nxy)
            .zip(system.plus_x.par_chunks_mut(nxy))
            .zip(system.plus_y.par_chunks_mut(nxy))
            .zip(system.plus_z.par_chunks_mut(nxy))
            .enumerate()
            .for_each(|(k, (((diag, px), py), pz))| {
                for j in 0..ny {
                    for i in 0..nx {
                        let c = grid.cell_index(i, j, k);
                        let l = i + nx * j;
                        if cell_type[c] != CellType::Fluid {
                            continue;
                        }
                        let w = |a: usize, i, j, k| self.open[a][grid.face_index(a, i, j, k)];
                        // Faces −x, +x, −y, +y, −z, +z; a closed face (wall, solid) adds nothing.
                        let faces = [
                            w(0, i, j, k),
                            w(0, i + 1, j, k),
                            w(1, i, j, k),
                            w(1, i, j + 1, k),
                            w(2, i, j, k),
                            w(2, i, j, k + 1),
                        ];
                        diag[l] = faces.iter().sum();
                        let fluid = |c: usize| cell_type[c] == CellType::Fluid;
                        px[l] = if i + 1 < nx && fluid(c + 1) {
                            faces[1]
                        } else {
                            0.0
                        };
                        py[l] = if j + 1 < ny && fluid(c + nx) {
                            faces[3]
                        } else {
                            0.0
                        };
                        pz[l] = if k + 1 < nz && fluid(c + nxy) {
                            faces[5]
                        } else {
                            0.0
                        };
                    }
                }
            });
    }

    /// Pass 10 with obstacles: `u_f −= (Δt/ρ)(p_hi − p_lo)/Δx` on open faces next to fluid, `u_s` on
    /// closed faces (both known afterwards); open faces between non-fluid cells are unknown.
    #[allow(clippy::too_many_arguments)]
    pub fn project(
        &self,
        grid: &Grid,
        cell_type: &[CellType],
        pressure: &[f64],
        dt: f64,
        density: f64,
        velocity: &mut FaceArrays,
        valid: &mut [Vec<u8>; 3],
    ) {
        self.project_ghost(
            grid,
            cell_type,
            pressure,
            &crate::ghost::Interface::default(),
            dt,
            density,
            velocity,
            valid,
        );
    }

    /// [`Self::project`] with the free surface's condition `interface` (`crate::ghost`): an open
    /// face between a fluid and an air cell takes the ghost pressure's difference
    /// ([`crate::ghost::Interface::difference`]: over θ, with the surface tension's jump).
    #[allow(clippy::too_many_arguments)]
    pub fn project_ghost(
        &self,
        grid: &Grid,
        cell_type: &[CellType],
        pressure: &[f64],
        interface: &crate::ghost::Interface<'_>,
        dt: f64,
        density: f64,
        velocity: &mut FaceArrays,
        valid: &mut [Vec<u8>; 3],
    ) {
        let scale = dt / (density * f64::from(grid.dx));
        for axis in 0..3 {
            let fd = grid.face_dims(axis);
            let slab = fd[0] * fd[1];
            velocity[axis]
                .par_chunks_mut(slab)
                .zip(valid[axis].par_chunks_mut(slab))
                .enumerate()
                .for_each(|(k, (vel, ok))| {
                    for j in 0..fd[1] {
                        for i in 0..fd[0] {
                            let l = i + fd[0] * j;
                            let f = grid.face_index(axis, i, j, k);
                            let w = self.open[axis][f];
                            if w == 0.0 {
                                vel[l] = self.solid_velocity[axis][f];
                                ok[l] = 1;
                                continue;
                            }
                            // An open face is interior (the walls are closed).
                            let mut lo = [i, j, k];
                            lo[axis] -= 1;
                            let (a, b) = (
                                grid.cell_index(lo[0], lo[1], lo[2]),
                                grid.cell_index(i, j, k),
                            );
                            if cell_type[a] == CellType::Fluid || cell_type[b] == CellType::Fluid {
                                let dp = interface.difference(
                                    (cell_type[a], cell_type[b]),
                                    a,
                                    b,
                                    pressure,
                                );
                                vel[l] = (f64::from(vel[l]) - scale * dp) as f32;
                                ok[l] = 1;
                            } else {
                                ok[l] = 0;
                            }
                        }
                    }
                });
        }
    }

    /// Pass 1's constraint (module docs): `self.previous` holds the positions before advection,
    /// `positions` those after it (both world metres). Returns how many particles end inside a
    /// solid or outside the domain.
    pub fn constrain_particles(
        &self,
        grid: &Grid,
        t0: f64,
        t1: f64,
        positions: &mut [Vec3],
    ) -> u64 {
        let st = self.set.state(t0, t1);
        let previous = &self.previous;
        positions
            .par_iter_mut()
            .enumerate()
            .map(|(p, x)| {
                let x0 = previous.get(p).copied().unwrap_or(*x);
                constrain(&st, grid, x0, x);
                u64::from(violates(&st, grid, *x))
            })
            .sum()
    }

    /// Particles inside a solid (φ_s < 0 at `t1`) or outside the domain.
    pub fn count_in_solid(&self, grid: &Grid, t0: f64, t1: f64, positions: &[Vec3]) -> u64 {
        let st = self.set.state(t0, t1);
        positions
            .par_iter()
            .map(|&x| u64::from(violates(&st, grid, x)))
            .sum()
    }

    /// Whether seeding may put a particle at `x` at time 0 (clear of every solid by the margin):
    /// [`surge_core::seed::seed_clear`], which seeding on both backends calls.
    pub fn seed_clear(set: &ObstacleSet, dx: f32, x: Vec3) -> bool {
        surge_core::seed::seed_clear(set, dx, x)
    }
}

/// Whether `x` lies inside a solid or outside the domain.
#[inline]
fn violates(st: &SolidState<'_>, grid: &Grid, x: Vec3) -> bool {
    let ext = Vec3::from(grid.extent());
    st.phi(x) < 0.0 || x.cmplt(Vec3::ZERO).any() || x.cmpgt(ext).any()
}

/// Stops the path `x0 → x` at each obstacle it enters, then pushes `x` out of the union and into
/// the domain (module docs).
fn constrain(st: &SolidState<'_>, grid: &Grid, x0: Vec3, x: &mut Vec3) {
    let dx = grid.dx;
    let margin = PUSH_MARGIN * dx;
    for o in 0..st.shapes.len() {
        let shape = &st.shapes[o];
        let l0 = st.poses0[o].to_local(x0);
        let l1 = st.poses1[o].to_local(*x);
        let phi0 = shape.eval(l0);
        let len = (l1 - l0).length();
        // Already in contact (the push-out below handles it), or the whole path is clear: φ
        // changes by at most its Lipschitz constant (1 for an exact distance, a little more for a
        // trilinear mesh field) times the distance, hence the factor 2.
        if phi0 < margin || phi0 > 2.0 * len + margin {
            continue;
        }
        let steps = ((len / (0.5 * dx)).ceil() as usize).max(1);
        let at = |s: f32| l0 + (l1 - l0) * s;
        let Some(hit) = (1..=steps).find(|&s| shape.eval(at(s as f32 / steps as f32)) < margin)
        else {
            continue;
        };
        let (mut free, mut blocked) = ((hit - 1) as f32 / steps as f32, hit as f32 / steps as f32);
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (free + blocked);
            if shape.eval(at(mid)) < margin {
                blocked = mid;
            } else {
                free = mid;
            }
        }
        *x = st.poses1[o].to_world(at(free));
    }
    let ext = Vec3::from(grid.extent());
    let wall = surge_core::grid::WALL_MARGIN * dx;
    let (lo, hi) = (Vec3::splat(wall), ext - Vec3::splat(wall));
    *x = x.clamp(lo, hi);
    for _ in 0..PUSH_ITERATIONS {
        let phi = st.phi(*x);
        if phi >= margin {
            break;
        }
        let n = st.gradient(*x, 0.25 * dx);
        // A little past the margin, so the next test passes despite rounding.
        *x = (*x + n * (margin - phi + 0.1 * margin)).clamp(lo, hi);
    }
}
