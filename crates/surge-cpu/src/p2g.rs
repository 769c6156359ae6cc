//! Pass 3: particle velocities to MAC faces (P2G), docs/NUMERICS.md, "Kernels and transfers".
//!
//! `u_f = Σ_p w_pf (u_p + c_p·(x_f − x_p)) / Σ_p w_pf`, with `c_p = 0` unless APIC. Faces no particle
//! reaches get velocity 0 and weight 0 (unknown until extrapolation).
//!
//! Deterministic parallel scatter: particles are taken cell layer by cell layer (z) in bin order. The
//! kernel of a particle in layer k writes face layers k−1 ..= k+1 (linear) or k−1 ..= k+2 (quadratic),
//! so layers k ≡ phase (mod 3 or 4) write disjoint face layers and run in parallel, phase after phase.
//! Every face therefore receives its terms in one fixed order (phase, then cell, then bin order),
//! whatever the thread count. With the linear kernel and no APIC term a cell's particles are first
//! summed per face of the cell's block, in bin order, and the block is added once (the same order
//! of cells; each cell's terms pre-summed); the GPU twin gathers term by term. Both are the same sums
//! up to f32 rounding (the GPU test holds them within 1e-5).

use glam::{Vec3, Vec4};
use rayon::prelude::*;
use surge_core::{Grid, Kernel};

use crate::bin::CellBins;
use crate::field::FaceArrays;

/// Particle inputs of P2G.
#[derive(Clone, Copy)]
pub struct P2gParticles<'a> {
    /// Positions, world metres.
    pub positions: &'a [Vec3],
    /// Velocities, m/s.
    pub velocities: &'a [Vec3],
    /// APIC affine vectors per component (`[0]` for u …), 1/s; `None` for PIC/FLIP.
    pub affine: Option<&'a [Vec<Vec3>; 3]>,
}

/// Face layers `first ..` of one array that a task may write.
struct Window<'a> {
    first: usize,
    layers: Vec<&'a mut [f32]>,
}

/// Splits `array` (layers of `slab` faces) into the windows of the cell layers `k ≡ phase`.
fn windows(
    array: &mut [f32],
    slab: usize,
    phase: usize,
    colors: usize,
    nz: usize,
) -> Vec<Window<'_>> {
    let mut layers: Vec<Option<&mut [f32]>> = array.chunks_mut(slab).map(Some).collect();
    let count = layers.len();
    (phase..nz)
        .step_by(colors)
        .map(|k| {
            let first = k.saturating_sub(1);
            let last = (k + colors - 1).min(count);
            Window {
                first,
                layers: (first..last).filter_map(|l| layers[l].take()).collect(),
            }
        })
        .collect()
}

/// Writes face velocities and weight sums of every component.
pub fn particles_to_grid(
    grid: &Grid,
    kernel: Kernel,
    particles: P2gParticles<'_>,
    bins: &CellBins,
    velocity: &mut FaceArrays,
    weight_sum: &mut FaceArrays,
) {
    let colors = match kernel {
        Kernel::Linear => 3,
        Kernel::Quadratic => 4,
    };
    let nz = grid.dims[2];
    for a in 0..3 {
        velocity[a].fill(0.0);
        weight_sum[a].fill(0.0);
    }
    let fd = [0, 1, 2].map(|a| grid.face_dims(a));
    for phase in 0..colors {
        let [vu, vv, vw] = velocity;
        let [wu, wv, ww] = weight_sum;
        let vel = [vu, vv, vw]
            .into_iter()
            .enumerate()
            .map(|(a, v)| windows(v, fd[a][0] * fd[a][1], phase, colors, nz));
        let wts = [wu, wv, ww]
            .into_iter()
            .enumerate()
            .map(|(a, v)| windows(v, fd[a][0] * fd[a][1], phase, colors, nz));
        let mut tasks: Vec<(usize, Vec<(Window<'_>, Window<'_>)>)> = (phase..nz)
            .step_by(colors)
            .map(|k| (k, Vec::with_capacity(3)))
            .collect();
        for (vw, ww) in vel.zip(wts) {
            for ((_, task), pair) in tasks.iter_mut().zip(vw.into_iter().zip(ww)) {
                task.push(pair);
            }
        }
        let apic = particles.affine.is_some();
        tasks
            .par_iter_mut()
            .for_each(|(k, comps)| match (kernel, apic) {
                (Kernel::Linear, false) => {
                    scatter_layer_blocks(grid, &fd, particles, bins, *k, comps)
                }
                (Kernel::Linear, true) => {
                    scatter_layer::<2, true>(grid, &fd, particles, bins, *k, comps)
                }
                (Kernel::Quadratic, false) => {
                    scatter_layer::<3, false>(grid, &fd, particles, bins, *k, comps)
                }
                (Kernel::Quadratic, true) => {
                    scatter_layer::<3, true>(grid, &fd, particles, bins, *k, comps)
                }
            });
    }
    for a in 0..3 {
        velocity[a]
            .par_iter_mut()
            .zip(weight_sum[a].par_iter())
            .for_each(|(u, &w)| {
                *u = if w > 0.0 { *u / w } else { 0.0 };
            });
    }
}

/// Per component, its two half-cell dimensions (the other two axes), in dimension order.
const HALF_DIMS: [(usize, usize); 3] = [(1, 2), (0, 2), (0, 1)];

/// `q.floor()` for |q| < 2³¹ without the libm call that baseline x86-64 (no SSE4.1) makes for it.
#[inline(always)]
fn floor(q: f32) -> f32 {
    let t = q as i32 as f32;
    if t > q { t - 1.0 } else { t }
}

/// 1-D kernel taps of a point at lattice coordinate `q` (cells): the first node and the `W` weights
/// (`W` = 2 linear, 3 quadratic B-spline), the same values as [`crate::kernel::Stencil`] up to
/// rounding.
#[inline(always)]
fn taps<const W: usize>(q: f32) -> (i32, [f32; W]) {
    let mut w = [0.0; W];
    if W == 2 {
        let b = floor(q);
        let t = q - b;
        w[0] = 1.0 - t;
        w[1] = t;
        (b as i32, w)
    } else {
        let b = floor(q - 0.5);
        let s = q - b; // in [0.5, 1.5)
        let (a0, a2) = (1.5 - s, s - 0.5);
        let a1 = s - 1.0;
        w[0] = 0.5 * a0 * a0;
        w[1] = 0.75 - a1 * a1;
        w[2] = 0.5 * a2 * a2;
        (b as i32, w)
    }
}

/// Scatters the particles of cell layer `k` (bin order, cell by cell) into the face windows of
/// `comps` (one (velocity, weight) pair per component): the inner loop of [`particles_to_grid`].
/// A particle's taps are computed once per dimension and alignment (face nodes at integer lattice
/// coordinates along the component's own axis, at half-integers along the other two); taps falling
/// outside the lattice are dropped, with a check-free path for particles whose taps all lie inside.
/// `APIC` says whether `particles.affine` is given. The APIC term `c·(x_f − x_p)` is split per dimension (`(t_x + t_y) + t_z`, the order of
/// `Vec3::dot`) so that each factor is computed once per tap rather than once per face.
fn scatter_layer<const W: usize, const APIC: bool>(
    grid: &Grid,
    fd: &[[usize; 3]; 3],
    particles: P2gParticles<'_>,
    bins: &CellBins,
    k: usize,
    comps: &mut [(Window<'_>, Window<'_>)],
) {
    let [nx, ny, _] = grid.dims;
    for j in 0..ny {
        for i in 0..nx {
            scatter_cell::<W, APIC>(
                grid,
                fd,
                particles,
                bins.cell(grid.cell_index(i, j, k)),
                comps,
            );
        }
    }
}

/// [`scatter_layer`]'s body for the particles `cell` of one cell, particle by particle.
fn scatter_cell<const W: usize, const APIC: bool>(
    grid: &Grid,
    fd: &[[usize; 3]; 3],
    particles: P2gParticles<'_>,
    cell: &[u32],
    comps: &mut [(Window<'_>, Window<'_>)],
) {
    let inv = 1.0 / grid.dx;
    let dx = grid.dx;
    for &p in cell {
        let p = p as usize;
        let xp = particles.positions[p];
        let g = [xp.x * inv, xp.y * inv, xp.z * inv];
        // [alignment][dimension]: 0 = node-aligned (own axis), 1 = half-cell offset.
        let t = [g.map(taps::<W>), g.map(|q| taps::<W>(q - 0.5))];
        for (axis, (vel, wts)) in comps.iter_mut().enumerate() {
            let d = fd[axis];
            let stencil = [0, 1, 2].map(|dim| t[usize::from(axis != dim)][dim]);
            let base = stencil.map(|s| s.0);
            let up = particles.velocities[p][axis];
            // Per dimension and tap: c_d·(x_f,d − x_p,d) (zero without APIC).
            let mut lin = [[0.0f32; W]; 3];
            if let (true, Some(c)) = (APIC, particles.affine.map(|c| c[axis][p])) {
                let o = Grid::face_offset(axis);
                for dim in 0..3 {
                    for (m, l) in lin[dim].iter_mut().enumerate() {
                        let xf = (base[dim] + m as i32) as f32 + o[dim];
                        *l = c[dim] * (xf * dx - xp[dim]);
                    }
                }
            }
            let inside = (0..3).all(|dim| base[dim] >= 0 && base[dim] as usize + W <= d[dim]);
            let [(bx, wx), (by, wy), (bz, wz)] = stencil;
            for (mz, &wzm) in wz.iter().enumerate() {
                let nk = bz + mz as i32;
                if !inside && (nk < 0 || nk as usize >= d[2]) {
                    continue;
                }
                let layer_v: &mut [f32] = vel.layers[nk as usize - vel.first];
                let layer_w: &mut [f32] = wts.layers[nk as usize - wts.first];
                for (my, &wym) in wy.iter().enumerate() {
                    let nj = by + my as i32;
                    if !inside && (nj < 0 || nj as usize >= d[1]) {
                        continue;
                    }
                    let wyz = wym * wzm;
                    let row = d[0] * nj as usize;
                    for (mx, &wxm) in wx.iter().enumerate() {
                        let ni = bx + mx as i32;
                        if !inside && (ni < 0 || ni as usize >= d[0]) {
                            continue;
                        }
                        let w = wxm * wyz;
                        if w <= 0.0 {
                            continue;
                        }
                        let value = if APIC {
                            up + ((lin[0][mx] + lin[1][my]) + lin[2][mz])
                        } else {
                            up
                        };
                        let f = ni as usize + row;
                        layer_v[f] += w * value;
                        layer_w[f] += w;
                    }
                }
            }
        }
    }
}

/// The linear kernel without APIC, cell by cell: the particles of a cell all reach the same
/// 2×3×3 block of faces of each component (node-aligned taps start at the cell along the
/// component's own axis, half-cell taps at the cell or the one before it), so their terms are summed
/// per block face in registers, particle by particle in bin order, and each block is then added
/// to the faces once. A face's sums are thus Σ over cells (in [`particles_to_grid`]'s order) of
/// the cell's sum over its particles in bin order, the order the GPU gather uses. A cell with a
/// particle whose taps fall outside the block (a position not inside its bin's cell) takes
/// [`scatter_layer`]'s per-particle path.
// The block indices address both the sums and the face lattice.
#[allow(clippy::needless_range_loop)]
fn scatter_layer_blocks(
    grid: &Grid,
    fd: &[[usize; 3]; 3],
    particles: P2gParticles<'_>,
    bins: &CellBins,
    k: usize,
    comps: &mut [(Window<'_>, Window<'_>)],
) {
    let [nx, ny, _] = grid.dims;
    let inv = 1.0 / grid.dx;
    for j in 0..ny {
        for i in 0..nx {
            let cell = bins.cell(grid.cell_index(i, j, k));
            if cell.is_empty() {
                continue;
            }
            let origin = [i as i32, j as i32, k as i32];
            let corner = [i as f32, j as f32, k as f32];
            // Per particle and dimension, the weights on the block's three nodes: node-aligned
            // (origin .. origin + 2) and half-cell (origin − 1 .. origin + 1).
            let mut inside = true;
            // Per component and octant (which half of the cell the particle is in along the
            // component's two half-cell dimensions), the 2×2×2 sums as four Vec4s: values of the
            // lower and upper node layer (x fastest, then y or the first half dimension), then the
            // weights of both layers.
            let mut acc = [[[Vec4::ZERO; 4]; 4]; 3];
            let mut used = [0u8; 3];
            for &p in cell {
                let p = p as usize;
                let xp = particles.positions[p];
                let g = [xp.x * inv, xp.y * inv, xp.z * inv];
                // Per dimension, the two non-zero weights of each alignment and where they start
                // in the block's three nodes: node-aligned at 0 (origin, origin + 1), half-cell at
                // 0 or 1 (the lattice node before the cell's centre, or the one at it). These are
                // `taps::<2>` of `g` and `g − 0.5` for a particle inside the cell (the floors are
                // the cell's corner, or the corner and the one before), without the floors.
                let mut node = [[0.0f32; 2]; 3];
                let mut half = [[0.0f32; 2]; 3];
                let mut half_at = [0usize; 3];
                for d in 0..3 {
                    let c = corner[d];
                    inside &= g[d] >= c && g[d] < c + 1.0;
                    let t = g[d] - c;
                    node[d] = [1.0 - t, t];
                    let q = g[d] - 0.5;
                    let upper = q >= c;
                    let th = q - if upper { c } else { c - 1.0 };
                    half[d] = [1.0 - th, th];
                    half_at[d] = usize::from(upper);
                }
                if !inside {
                    break;
                }
                let v = particles.velocities[p];
                for axis in 0..3 {
                    let pick = |d: usize| if d == axis { node[d] } else { half[d] };
                    let (wx, wy, wz) = (pick(0), pick(1), pick(2));
                    // The octant: one bit per half-cell dimension, in dimension order.
                    let (d1, d2) = HALF_DIMS[axis];
                    let oct = (half_at[d1] | (half_at[d2] << 1)) & 3;
                    used[axis] |= 1 << oct;
                    let xy = Vec4::new(wx[0], wx[1], wx[0], wx[1])
                        * Vec4::new(wy[0], wy[0], wy[1], wy[1]);
                    let (lo, hi) = (xy * wz[0], xy * wz[1]);
                    let va = v[axis];
                    let a = &mut acc[axis][oct];
                    a[0] += lo * va;
                    a[1] += hi * va;
                    a[2] += lo;
                    a[3] += hi;
                }
            }
            if !inside {
                scatter_cell::<2, false>(grid, fd, particles, cell, comps);
                continue;
            }
            // The octants' 2×2×2 sums into each component's 3×3×3 block (values, then weights).
            let mut sums = [[[[0.0f32; 3]; 3]; 3]; 6];
            for axis in 0..3 {
                let (d1, d2) = HALF_DIMS[axis];
                for (oct, a) in acc[axis].iter().enumerate() {
                    if used[axis] & (1 << oct) == 0 {
                        continue;
                    }
                    let mut o = [0usize; 3];
                    o[d1] = oct & 1;
                    o[d2] = oct >> 1;
                    for (layer, (val, wt)) in [(a[0], a[2]), (a[1], a[3])].into_iter().enumerate() {
                        let (val, wt) = (val.to_array(), wt.to_array());
                        for m in 0..4 {
                            let (mx, my) = (o[0] + (m & 1), o[1] + (m >> 1));
                            let mz = o[2] + layer;
                            sums[axis][mz][my][mx] += val[m];
                            sums[3 + axis][mz][my][mx] += wt[m];
                        }
                    }
                }
            }
            for (axis, (vel, wts)) in comps.iter_mut().enumerate() {
                let d = fd[axis];
                let o = [0, 1, 2].map(|dim| origin[dim] - i32::from(dim != axis));
                // Along the component's own axis the block has two nodes (the third weight is 0).
                let n = [0, 1, 2].map(|dim| if dim == axis { 2 } else { 3 });
                for mz in 0..n[2] {
                    let nk = o[2] + mz as i32;
                    if nk < 0 || nk as usize >= d[2] {
                        continue;
                    }
                    let layer_v: &mut [f32] = vel.layers[nk as usize - vel.first];
                    let layer_w: &mut [f32] = wts.layers[nk as usize - wts.first];
                    for my in 0..n[1] {
                        let nj = o[1] + my as i32;
                        if nj < 0 || nj as usize >= d[1] {
                            continue;
                        }
                        for mx in 0..n[0] {
                            let ni = o[0] + mx as i32;
                            let w = sums[3 + axis][mz][my][mx];
                            if ni < 0 || ni as usize >= d[0] || w <= 0.0 {
                                continue;
                            }
                            let f = ni as usize + d[0] * nj as usize;
                            layer_v[f] += sums[axis][mz][my][mx];
                            layer_w[f] += w;
                        }
                    }
                }
            }
        }
    }
}
