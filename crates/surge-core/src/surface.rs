//! The types of the surface reconstruction that both its implementations share: the parameters
//! of the smoothed particle level set (Zhu & Bridson 2005), the level set on its node grid, and the
//! triangle mesh, with the checks the tests rely on. The CPU reconstruction is
//! `surge_io::surface`, its GPU twin `surge_gpu::surface`; both produce these types.

use std::collections::HashMap;

use glam::{DVec3, Vec3};

/// Parameters of the particle level set. Lengths in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceParams {
    /// Particle radius r: the surface lies about r outside the particles.
    pub radius: f32,
    /// Kernel radius R of the weighted mean position (≥ `radius`).
    pub kernel_radius: f32,
    /// Node spacing h of the sample grid.
    pub spacing: f32,
    /// Passes of the filter (w, 1 − 2w, w) over the sampled level set along each axis (see
    /// [`SMOOTHING_PASSES`]); 0 keeps the raw Zhu–Bridson field.
    pub smoothing: u32,
    /// The filter's neighbour weight w (0 < w ≤ 1/4; 1/4 is the binomial (1, 2, 1)/4).
    pub smoothing_weight: f32,
}

/// Particle radius as a multiple of the particle spacing Δx / ppc^(1/3), with the default
/// [`KERNEL_PER_RADIUS`] and [`SMOOTHING_PASSES`]. The weighted mean x̄ lies inside the outermost
/// particle layer, so r must exceed half a spacing; the filter moves the zero level inward (the
/// field is flat at −r inside the liquid and rises with slope 1 outside it), and the wide kernel
/// rounds edges and corners, both of which a larger radius makes up for. Calibrated on a
/// weightless seeded cube of 10 cells, 8 particles a cell, at 1 cm cells (`surface` tests): it
/// meshes −1.6 %, +1.6 %, +2.1 % off its volume at 1, 2, 3 samples per cell; the price is a flat
/// top 1.4 mm (0.27 spacings) above the particles' extent, where the narrow kernel of before
/// (r = 0.9, R = 2r, two passes) put it 0.45 mm above.
pub const RADIUS_PER_SPACING: f32 = 1.35;

/// Smallest θ of the ghost-fluid free surface (`surge_cpu::ghost::THETA_MIN`, where the reason
/// is), shared by both backends.
pub const GHOST_THETA_MIN: f32 = 0.01;

/// Particle radius of the ghost-fluid surface's level set in particle spacings
/// (`surge_cpu::ghost`): the mesher's [`RADIUS_PER_SPACING`] of before, kept apart from it so that
/// calibrating the mesh does not change the simulation.
pub const GHOST_RADIUS_PER_SPACING: f32 = 0.9;

/// Kernel radius of the ghost-fluid surface's level set in cells (`surge_cpu::ghost::KERNEL_CELLS`).
pub const GHOST_KERNEL_CELLS: f32 = 1.5;

/// Level part |n − (n·ĝ)ĝ| of a solid's unit normal n (ĝ gravity's direction) at and above which
/// the ghost-fluid level set mirrors particles across the vertical plane through their nearest
/// solid point (`surge_cpu::ghost::cell_phi_with_solids`); below it the mirror plane tilts
/// towards the solid's tangent plane in proportion, reaching it where the solid is level. 0.5:
/// solids steeper than 30° from level get the vertical plane.
pub const GHOST_LEVEL_PART: f32 = 0.5;

/// Most cells the ghost-fluid level set is carried across beside an obstacle
/// (`surge_cpu::ghost::extend_beside_solids`): a cell within reach of a solid takes the level set
/// of the nearest cell out of its reach within this many cells along a level face direction.
/// Reach is R + Δx = 2.5 cells from the solid's surface, so beside a solid's side a few steps
/// leave it; over a level top just under the surface (a shelf) the cells must walk to the top's
/// end, so a shelf up to 2·(12 − 2.5) = 19 cells across has its level set carried in everywhere
/// (measured: 6 steps left a shelf 18 cells long moving at 1.9e-2 m/s, 12 leave it at rest). A
/// walk reads 14 values a step, and only cells within a solid's reach walk.
pub const GHOST_EXTEND_STEPS: u32 = 12;

/// The ghost-fluid level set's radius r and kernel radius R (m) for cells of `dx` m seeded with
/// `particles_per_cell` particles: r = [`GHOST_RADIUS_PER_SPACING`] particle spacings,
/// R = [`GHOST_KERNEL_CELLS`] cells (`surge_cpu::ghost`).
pub fn ghost_radii(dx: f32, particles_per_cell: u32) -> (f32, f32) {
    let spacing = dx / (particles_per_cell.max(1) as f32).cbrt();
    (GHOST_RADIUS_PER_SPACING * spacing, GHOST_KERNEL_CELLS * dx)
}

/// Kernel radius h of surface tension's indicator, cells (`surge_cpu::tension::KERNEL_CELLS`,
/// where the reason is), shared by both backends.
pub const TENSION_KERNEL_CELLS: f32 = 2.0;

/// Largest |κ| of surface tension, per cell size (`surge_cpu::tension::MAX_CURVATURE_CELLS`).
pub const TENSION_MAX_CURVATURE_CELLS: f32 = 1.0;

/// Passes of surface tension's smoothing of the jump over the band
/// (`surge_cpu::tension::SMOOTHING_PASSES`).
pub const TENSION_SMOOTHING_PASSES: u32 = 2;

/// Kernel radius as a multiple of the particle radius (Zhu & Bridson use 2–4): R = 4.4 particle
/// spacings with [`RADIUS_PER_SPACING`]. A wider kernel averages the jittered particles of a flat
/// surface over more of them: on a still tank's top (`surface` tests) the largest vertex-normal
/// angle to the vertical is 3.8° (R = 2r, r = 0.9 spacings: 9.9°; more filter passes with that
/// kernel made it worse, 12.6° at four, as the cap of [`KEEP_PER_RADIUS`] brings the raw field's
/// bumps back). The cost is the particles a node gathers, (4.4 / 1.8)³ ≈ 15 times as many: the
/// dam break's frame meshed in about 1.3 s instead of 0.17 s on two busy cores, 0.72 s with the
/// finer bins of [`BINS_PER_KERNEL`].
pub const KERNEL_PER_RADIUS: f32 = 3.25;

/// What the level-set filter may take from a thin feature, as a multiple of the particle radius:
/// the filtered φ is capped at the raw φ + this · r ([`SurfaceParams::keep`]), so that a droplet or
/// a thin jet, which the filter alone would erase (its φ is a cone only r deep), keeps a core of
/// radius (1 − this) · r, while a flat surface, whose bumps stay well within the cap, is as smooth
/// as the filter makes it.
pub const KEEP_PER_RADIUS: f32 = 0.5;

/// Passes of the separable binomial filter (1, 2, 1)/4 over the level set sampled at 2 nodes per
/// cell, along x, y and z in turn: a filter of variance 3Δx²/8 per axis (other resolutions get
/// the same width from [`smoothing_for`]). The raw Zhu–Bridson field carries the jitter of the
/// seeded particles: on a still tank's flat top its mesh has faces 71° off the vertical (vertex
/// normals up to 90°, r = 0.9 spacings, R = 2r). With the kernel of [`KERNEL_PER_RADIUS`] and the
/// radius of [`RADIUS_PER_SPACING`], three passes bring the vertex normals within 3.8° (two passes
/// gave 4.4° with R = 4.4 and r = 1.3 spacings, the radius that keeps the cube's volume there),
/// and keep a seeded cube at its volume (see the `surface` tests; the table is in
/// docs/NUMERICS.md, "Surface reconstruction").
pub const SMOOTHING_PASSES: u32 = 3;

/// (passes, neighbour weight w) of the filter at `resolution` samples per cell, with the width in
/// metres of [`SMOOTHING_PASSES`] binomial passes at 2 samples per cell: a pass of (w, 1 − 2w, w)
/// has variance 2w nodes², so P passes of w = V/(2P) make V = P_default · res²/8 nodes² (h = Δx /
/// res), with as few passes as keep w ≤ 1/4: (1, 3/16) at 1, (3, 1/4) at 2, (7, 27/112) at 3,
/// (12, 1/4) at 4. No passes when [`SMOOTHING_PASSES`] is 0.
pub fn smoothing_for(resolution: u32) -> (u32, f32) {
    let variance = SMOOTHING_PASSES as f32 * (resolution * resolution) as f32 / 8.0;
    let passes = (2.0 * variance).ceil() as u32;
    if passes == 0 {
        return (0, 0.25);
    }
    (passes, variance / (2.0 * passes as f32))
}

/// Particle bins per kernel radius: both reconstructions sort the particles into cubic bins of at
/// least R / this ([`SurfaceParams::bin_size`]), and a node gathers the bins its R-ball touches.
/// With bins of R that is a box of about (3R)³ around the node, 6.4 times the ball's volume; with
/// bins of R/2 about (2.5R)³, 3.7 times, so the wide kernel of [`KERNEL_PER_RADIUS`] tests fewer
/// particles it then rejects.
pub const BINS_PER_KERNEL: f32 = 2.0;

impl SurfaceParams {
    /// The least edge of the particle bins, metres (R / [`BINS_PER_KERNEL`]).
    pub fn bin_size(&self) -> f32 {
        self.kernel_radius / BINS_PER_KERNEL
    }

    /// The most the filter may raise φ above the raw field, metres ([`KEEP_PER_RADIUS`] · r).
    pub fn keep(&self) -> f32 {
        KEEP_PER_RADIUS * self.radius
    }

    /// The default parameters for a simulation grid of cell size `cell_size` (m) seeded with
    /// `particles_per_cell` particles, sampled at `resolution` nodes per cell (≥ 1):
    /// r = [`RADIUS_PER_SPACING`] · Δx / ppc^(1/3), R = [`KERNEL_PER_RADIUS`] · r, h = Δx / resolution,
    /// and the filter of [`smoothing_for`].
    pub fn for_grid(cell_size: f32, particles_per_cell: u32, resolution: u32) -> Self {
        let spacing_p = cell_size / (particles_per_cell.max(1) as f32).cbrt();
        let radius = RADIUS_PER_SPACING * spacing_p;
        let (smoothing, smoothing_weight) = smoothing_for(resolution.max(1));
        Self {
            radius,
            kernel_radius: KERNEL_PER_RADIUS * radius,
            spacing: cell_size / resolution.max(1) as f32,
            smoothing,
            smoothing_weight,
        }
    }
}

/// A scalar field on a node grid: node (i, j, k) at `origin + h·(i, j, k)`, x fastest.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelSet {
    /// Position of node (0, 0, 0), metres.
    pub origin: Vec3,
    /// Node spacing h, metres.
    pub spacing: f32,
    /// Nodes along each axis.
    pub dims: [usize; 3],
    /// φ at each node (metres; < 0 inside the liquid), index `i + nx·(j + ny·k)`.
    pub phi: Vec<f32>,
}

impl LevelSet {
    /// Samples `f` at every node, serially (for analytic fields in tests and the GPU twin's
    /// comparisons; the CPU reconstruction samples its z-layers in parallel,
    /// `surge_io::surface::particle_level_set`, with the same value at every node).
    pub fn from_fn(origin: Vec3, spacing: f32, dims: [usize; 3], f: impl Fn(Vec3) -> f32) -> Self {
        let [nx, ny, nz] = dims;
        let mut phi = Vec::with_capacity(nx * ny * nz);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    phi.push(f(origin + spacing * Vec3::new(i as f32, j as f32, k as f32)));
                }
            }
        }
        Self {
            origin,
            spacing,
            dims,
            phi,
        }
    }

    /// Position of node (i, j, k), metres.
    pub fn node(&self, i: usize, j: usize, k: usize) -> Vec3 {
        self.origin + self.spacing * Vec3::new(i as f32, j as f32, k as f32)
    }

    /// Flat index of node (i, j, k).
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// The node grid used for a domain `[0, domain]` at spacing `h`: nodes at (i + ½)h − h for
    /// i = 0 ..= n + 1, n = round(L / h), so one node layer lies outside each wall.
    pub fn grid_for_domain(domain: Vec3, spacing: f32) -> (Vec3, [usize; 3]) {
        let n = |l: f32| ((l / spacing).round().max(1.0)) as usize + 2;
        (
            Vec3::splat(-0.5 * spacing),
            [n(domain.x), n(domain.y), n(domain.z)],
        )
    }
}

/// An indexed triangle mesh: positions (metres) with unit per-vertex normals (outward), triangles
/// wound counter-clockwise seen from outside.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, metres.
    pub positions: Vec<Vec3>,
    /// Unit outward normal of each vertex.
    pub normals: Vec<Vec3>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
}

/// Combinatorial facts about a mesh: whether it is a closed, consistently oriented 2-manifold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MeshTopology {
    /// Vertices referenced by at least one triangle.
    pub vertices: usize,
    /// Distinct undirected edges.
    pub edges: usize,
    /// Triangles.
    pub faces: usize,
    /// Undirected edges not shared by exactly two triangles (holes or non-manifold edges).
    pub bad_edges: usize,
    /// Directed edges used twice (two neighbours wound inconsistently).
    pub misoriented_edges: usize,
    /// Vertices whose triangles do not form one single fan (pinched vertices).
    pub pinched_vertices: usize,
    /// Triangles with a repeated vertex index.
    pub degenerate_faces: usize,
}

impl MeshTopology {
    /// Closed, manifold and consistently oriented.
    pub fn is_closed_manifold(&self) -> bool {
        self.bad_edges == 0
            && self.misoriented_edges == 0
            && self.pinched_vertices == 0
            && self.degenerate_faces == 0
    }

    /// V − E + F (2 per sphere-like component, 0 per torus).
    pub fn euler_characteristic(&self) -> i64 {
        self.vertices as i64 - self.edges as i64 + self.faces as i64
    }
}

impl Mesh {
    /// Enclosed volume by the divergence theorem, m³ (Σ v0 · (v1 × v2) / 6, in f64): positive for
    /// an outward-oriented closed mesh.
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize].as_dvec3());
                a.dot(b.cross(c))
            })
            .sum::<f64>()
            / 6.0
    }

    /// Surface area, m².
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize].as_dvec3());
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }

    /// Axis-aligned bounds (min, max) of the vertices, or `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))),
        )
    }

    /// Mean over triangles of the cosine between the geometric face normal and the mean of its
    /// vertex normals (1 when the vertex normals agree with the winding).
    pub fn normal_agreement(&self) -> f64 {
        let mut sum = 0.0;
        let mut n = 0usize;
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.positions[i as usize].as_dvec3());
            let Some(face) = (b - a).cross(c - a).try_normalize() else {
                continue;
            };
            let vn: DVec3 = t.iter().map(|&i| self.normals[i as usize].as_dvec3()).sum();
            if let Some(vn) = vn.try_normalize() {
                sum += face.dot(vn);
                n += 1;
            }
        }
        if n == 0 { 0.0 } else { sum / n as f64 }
    }

    /// Counts edges, faces and the defects that would make the mesh not a closed oriented manifold.
    pub fn topology(&self) -> MeshTopology {
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        let mut degenerate_faces = 0;
        let mut used = vec![false; self.positions.len()];
        for t in &self.triangles {
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                degenerate_faces += 1;
            }
            for e in 0..3 {
                used[t[e] as usize] = true;
                *directed.entry((t[e], t[(e + 1) % 3])).or_default() += 1;
            }
        }
        let misoriented_edges = directed.values().filter(|&&c| c > 1).count();
        let mut undirected: HashMap<(u32, u32), u32> = HashMap::new();
        for (&(a, b), &c) in &directed {
            *undirected.entry((a.min(b), a.max(b))).or_default() += c;
        }
        let bad_edges = undirected.values().filter(|&&c| c != 2).count();
        // A vertex is a single fan when following "next edge" around it visits all its triangles.
        let mut around: HashMap<u32, Vec<(u32, u32)>> = HashMap::new();
        for t in &self.triangles {
            for e in 0..3 {
                around
                    .entry(t[e])
                    .or_default()
                    .push((t[(e + 1) % 3], t[(e + 2) % 3]));
            }
        }
        let pinched_vertices = around
            .values()
            .filter(|fan| {
                let next: HashMap<u32, u32> = fan.iter().copied().collect();
                let Some(&(start, _)) = fan.first() else {
                    return false;
                };
                let mut v = start;
                let mut steps = 0;
                while let Some(&w) = next.get(&v) {
                    steps += 1;
                    v = w;
                    if v == start || steps > fan.len() {
                        break;
                    }
                }
                steps != fan.len() || v != start
            })
            .count();
        MeshTopology {
            vertices: used.iter().filter(|&&u| u).count(),
            edges: undirected.len(),
            faces: self.triangles.len(),
            bad_edges,
            misoriented_edges,
            pinched_vertices,
            degenerate_faces,
        }
    }
}
