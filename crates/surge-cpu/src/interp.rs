//! Sampling a MAC face array at a point with a transfer kernel: shared by G2P and advection.

use glam::{Vec3, Vec4};
use surge_core::{Grid, Kernel};

use crate::kernel::Stencil;

/// Stencils of component `axis` at world position `x`: per axis, the nodes of the component's
/// lattice (staggered by [`Grid::face_offset`]) and their weights.
#[inline]
pub fn stencils(grid: &Grid, kernel: Kernel, axis: usize, x: Vec3) -> [Stencil; 3] {
    let o = Grid::face_offset(axis);
    let inv = 1.0 / grid.dx;
    let q = [x.x * inv - o[0], x.y * inv - o[1], x.z * inv - o[2]];
    [0, 1, 2].map(|d| Stencil::new(kernel, q[d]))
}

/// Node index clamped into `0..n`: samples beyond the outermost face row take its value
/// (constant extension), so weights still sum to one at the walls.
#[inline]
pub fn clamp_node(node: i32, n: usize) -> usize {
    node.clamp(0, n as i32 - 1) as usize
}

/// Calls `f(face_index, weight, weight_gradient_in_cells)` for every node of component `axis` that
/// the kernel at `x` touches, node indices clamped into the lattice.
#[inline]
pub fn for_each_node(
    grid: &Grid,
    kernel: Kernel,
    axis: usize,
    x: Vec3,
    mut f: impl FnMut(usize, f32, Vec3, [i32; 3]),
) {
    let st = stencils(grid, kernel, axis, x);
    let fd = grid.face_dims(axis);
    for c in 0..st[2].len {
        let nk = st[2].base + c as i32;
        let k = clamp_node(nk, fd[2]);
        for b in 0..st[1].len {
            let nj = st[1].base + b as i32;
            let j = clamp_node(nj, fd[1]);
            let wjk = st[1].w[b] * st[2].w[c];
            for a in 0..st[0].len {
                let ni = st[0].base + a as i32;
                let i = clamp_node(ni, fd[0]);
                let w = st[0].w[a] * wjk;
                let grad = Vec3::new(
                    st[0].dw[a] * wjk,
                    st[0].w[a] * st[1].dw[b] * st[2].w[c],
                    st[0].w[a] * st[1].w[b] * st[2].dw[c],
                );
                f(i + fd[0] * (j + fd[1] * k), w, grad, [ni, nj, nk]);
            }
        }
    }
}

/// Value of face array `values` (component `axis`) at world position `x`.
#[inline]
pub fn sample(grid: &Grid, kernel: Kernel, axis: usize, values: &[f32], x: Vec3) -> f32 {
    let mut sum = 0.0;
    for_each_node(grid, kernel, axis, x, |f, w, _, _| sum += w * values[f]);
    sum
}

/// Trilinear interpolation of component `axis` at world position `x`: the linear-kernel stencil
/// with the lattice coordinate clamped into the lattice, which gives the same constant extension at
/// the walls as [`clamp_node`] (the fast path of advection and G2P). It holds the first node, the
/// flat-index step to the next node along each dimension and the fractions; [`Self::sample`] forms
/// the eight weights `w_x·w_y·w_z` (in that order of multiplication) and sums the terms node by
/// node, x fastest (the products four at a time).
#[derive(Clone, Copy, Debug)]
pub struct Trilinear {
    /// Flat index of the first node.
    base: usize,
    /// Flat-index step to the next node along x, y and z (0 on a one-node lattice).
    step: [usize; 3],
    /// Fraction towards the next node along x, y and z, in [0, 1].
    t: [f32; 3],
}

/// One dimension of a trilinear stencil: first node, fraction towards the next, and the flat-index
/// step to that next node (0 on a one-node lattice).
#[derive(Clone, Copy, Debug)]
struct Tap {
    base: usize,
    t: f32,
    step: usize,
}

impl Tap {
    /// Tap at lattice coordinate `x·inv − o` on a lattice of `n` nodes and index stride `stride`,
    /// the coordinate clamped into the lattice (constant extension at the walls).
    #[inline(always)]
    fn new(x: f32, inv: f32, o: f32, n: usize, stride: usize) -> Self {
        let q = (x * inv - o).clamp(0.0, (n - 1) as f32);
        // q ≥ 0, so the i32 cast truncates like the floor (and is cheaper than a cast to usize).
        let base = (q as i32 as usize).min(n.saturating_sub(2));
        Self {
            base,
            t: q - base as f32,
            step: if n > 1 { stride } else { 0 },
        }
    }
}

impl Trilinear {
    /// Stencil of component `axis` at `x` (world metres).
    #[inline]
    pub fn new(grid: &Grid, axis: usize, x: Vec3) -> Self {
        let fd = grid.face_dims(axis);
        let o = Grid::face_offset(axis);
        let inv = 1.0 / grid.dx;
        let stride = [1, fd[0], fd[0] * fd[1]];
        Self::from_taps(
            fd,
            [0, 1, 2].map(|d| Tap::new(x[d], inv, o[d], fd[d], stride[d])),
        )
    }

    /// The stencils of all three components at `x`: each dimension's taps are computed once per
    /// alignment (the component's own axis uses the node-aligned one, the other two the half-cell
    /// one) and shared, the same values as three calls of [`Self::new`]. A loop over particles
    /// should build its [`Lattices`] once and call [`Lattices::all`].
    #[inline(always)]
    pub fn all(grid: &Grid, x: Vec3) -> [Self; 3] {
        Lattices::new(grid).all(x)
    }

    #[inline(always)]
    fn from_taps(fd: [usize; 3], taps: [Tap; 3]) -> Self {
        Self {
            base: taps[0].base + fd[0] * (taps[1].base + fd[1] * taps[2].base),
            step: taps.map(|tap| tap.step),
            t: taps.map(|tap| tap.t),
        }
    }

    /// The eight weights, x fastest (they sum to one), as the lower and upper z layer.
    #[inline(always)]
    fn weights(&self) -> [Vec4; 2] {
        let [tx, ty, tz] = self.t;
        let (ux, uy, uz) = (1.0 - tx, 1.0 - ty, 1.0 - tz);
        let xy = Vec4::new(ux, tx, ux, tx) * Vec4::new(uy, uy, ty, ty);
        [xy * uz, xy * tz]
    }

    /// The eight nodes' values of `values`, x fastest, as the lower and upper z layer.
    #[inline(always)]
    fn corners(&self, values: &[f32]) -> [Vec4; 2] {
        let [sx, sy, sz] = self.step;
        let b = self.base;
        let (y, z) = (b + sy, b + sz);
        let yz = z + sy;
        [
            Vec4::new(values[b], values[b + sx], values[y], values[y + sx]),
            Vec4::new(values[z], values[z + sx], values[yz], values[yz + sx]),
        ]
    }

    /// Interpolated value of `values`.
    #[inline(always)]
    pub fn sample(&self, values: &[f32]) -> f32 {
        dot8(self.weights(), self.corners(values))
    }

    /// Interpolated values of two arrays on the same lattice (G2P's new and saved fields), the
    /// weights formed once: the same values as two calls of [`Self::sample`].
    #[inline(always)]
    pub fn sample_pair(&self, a: &[f32], b: &[f32]) -> (f32, f32) {
        let w = self.weights();
        (dot8(w, self.corners(a)), dot8(w, self.corners(b)))
    }
}

/// `Σ w[c]·v[c]` over the eight nodes from +0.0, node by node (x fastest): the products four at a
/// time, the sum in the order of the GPU twin's, so the two stay within a few ulps.
#[inline(always)]
fn dot8(w: [Vec4; 2], v: [Vec4; 2]) -> f32 {
    let (lo, hi) = ((w[0] * v[0]).to_array(), (w[1] * v[1]).to_array());
    // Written out: a loop over the chained arrays compiles to a real loop through the stack.
    let s = 0.0 + lo[0] + lo[1] + lo[2] + lo[3];
    s + hi[0] + hi[1] + hi[2] + hi[3]
}

/// One dimension of one lattice alignment: what [`Tap::new`] needs besides the coordinate.
#[derive(Clone, Copy, Debug)]
struct Line {
    /// Offset of the lattice's node 0, cells (0 node-aligned, ½ half-cell).
    o: f32,
    /// The largest lattice coordinate, `n − 1` (n nodes).
    hi: f32,
    /// The largest first node, `n − 2` (0 on a one-node lattice).
    max_base: usize,
    /// Whether there is a next node (n > 1).
    steps: bool,
}

impl Line {
    fn new(o: f32, n: usize) -> Self {
        Self {
            o,
            hi: (n - 1) as f32,
            max_base: n.saturating_sub(2),
            steps: n > 1,
        }
    }

    /// [`Tap::new`] on this line: the same arithmetic, with the lattice's constants prepared.
    #[inline(always)]
    fn tap(&self, x: f32, inv: f32, stride: usize) -> Tap {
        // `f32::clamp` without its check that the bounds are ordered (they are, by construction);
        // NaN passes through as it does there.
        let mut q = x * inv - self.o;
        if q < 0.0 {
            q = 0.0;
        }
        if q > self.hi {
            q = self.hi;
        }
        let base = (q as i32 as usize).min(self.max_base);
        Tap {
            base,
            t: q - base as f32,
            step: if self.steps { stride } else { 0 },
        }
    }
}

/// The trilinear lattices of a grid's three face arrays, prepared once per pass so that the
/// per-particle [`Self::all`] is left with the arithmetic that depends on the position.
#[derive(Clone, Copy, Debug)]
pub struct Lattices {
    inv: f32,
    /// Node-aligned (`n + 1` nodes) and half-cell (`n` nodes) lines of x, y and z.
    node: [Line; 3],
    half: [Line; 3],
    /// Face-array dimensions of u, v and w.
    fd: [[usize; 3]; 3],
}

impl Lattices {
    /// The lattices of `grid`.
    pub fn new(grid: &Grid) -> Self {
        let n = grid.dims;
        Self {
            inv: 1.0 / grid.dx,
            node: [0, 1, 2].map(|d| Line::new(0.0, n[d] + 1)),
            half: [0, 1, 2].map(|d| Line::new(0.5, n[d])),
            fd: [0, 1, 2].map(|a| grid.face_dims(a)),
        }
    }

    /// [`Trilinear::all`] at `x` (world metres).
    #[inline(always)]
    pub fn all(&self, x: Vec3) -> [Trilinear; 3] {
        let inv = self.inv;
        let [fu, fv, fw] = self.fd;
        // Strides depend on the component's lattice: (nx + 1, ny, nz) for u and so on.
        let node_x = self.node[0].tap(x.x, inv, 1);
        let node_y = self.node[1].tap(x.y, inv, fv[0]);
        let node_z = self.node[2].tap(x.z, inv, fw[0] * fw[1]);
        let half_x = self.half[0].tap(x.x, inv, 1);
        let half_y = |row: usize| self.half[1].tap(x.y, inv, row);
        let half_z = |slab: usize| self.half[2].tap(x.z, inv, slab);
        let u = Trilinear::from_taps(fu, [node_x, half_y(fu[0]), half_z(fu[0] * fu[1])]);
        let v = Trilinear::from_taps(fv, [half_x, node_y, half_z(fv[0] * fv[1])]);
        let w = Trilinear::from_taps(fw, [half_x, half_y(fw[0]), node_z]);
        [u, v, w]
    }

    /// Velocity of the three face arrays at `x`, trilinear.
    #[inline(always)]
    pub fn velocity(&self, velocity: &[Vec<f32>; 3], x: Vec3) -> Vec3 {
        let [u, v, w] = self.all(x);
        Vec3::new(
            u.sample(&velocity[0]),
            v.sample(&velocity[1]),
            w.sample(&velocity[2]),
        )
    }
}

/// Trilinear stencils of one component at four positions at once, lane `l` for position `l`: the
/// arithmetic of [`Trilinear`] lane by lane in SIMD registers (the same operations in the same
/// order, so each lane gives exactly the value [`Trilinear::sample`] gives). Only the loads are
/// per lane. Advection and G2P run their particles four at a time through it.
#[derive(Clone, Copy, Debug)]
pub struct Trilinear4 {
    /// Flat index of each lane's first node.
    base: [usize; 4],
    /// Flat-index step to the next node along x, y and z (the lattice's, the same for every lane).
    step: [usize; 3],
    /// Per dimension, each lane's fraction towards the next node.
    t: [Vec4; 3],
}

/// [`Line::tap`] of four coordinates: each lane's first node and fraction.
#[inline(always)]
fn taps4(line: &Line, x: Vec4, inv: f32) -> ([usize; 4], Vec4) {
    // `if q < 0 { 0 }`, then `if q > hi { hi }`, lane by lane (NaN passes through both).
    let q = x * inv - Vec4::splat(line.o);
    let q = Vec4::select(q.cmplt(Vec4::ZERO), Vec4::ZERO, q);
    let hi = Vec4::splat(line.hi);
    let q = Vec4::select(q.cmpgt(hi), hi, q);
    let a = q.to_array();
    let base = a.map(|q| (q as i32 as usize).min(line.max_base));
    let t = q - Vec4::new(
        base[0] as f32,
        base[1] as f32,
        base[2] as f32,
        base[3] as f32,
    );
    (base, t)
}

impl Trilinear4 {
    #[inline(always)]
    fn from_taps(fd: [usize; 3], taps: [([usize; 4], Vec4); 3], step: [usize; 3]) -> Self {
        let [(bx, tx), (by, ty), (bz, tz)] = taps;
        Self {
            base: [0, 1, 2, 3].map(|l| bx[l] + fd[0] * (by[l] + fd[1] * bz[l])),
            step,
            t: [tx, ty, tz],
        }
    }

    /// Each lane's interpolated value of `values`: lane `l` is [`Trilinear::sample`] at position
    /// `l`, bit for bit.
    #[inline(always)]
    pub fn sample(&self, values: &[f32]) -> Vec4 {
        let w = self.weights();
        self.dot8(&w, values)
    }

    /// Each lane's interpolated values of two arrays on the same lattice, the weights formed once:
    /// [`Trilinear::sample_pair`] lane by lane.
    #[inline(always)]
    pub fn sample_pair(&self, a: &[f32], b: &[f32]) -> (Vec4, Vec4) {
        let w = self.weights();
        (self.dot8(&w, a), self.dot8(&w, b))
    }

    /// The eight corner weights of every lane, corner order x fastest: `(w_x·w_y)·w_z`, the
    /// order of [`Trilinear`]'s.
    #[inline(always)]
    fn weights(&self) -> [Vec4; 8] {
        let [tx, ty, tz] = self.t;
        let (ux, uy, uz) = (Vec4::ONE - tx, Vec4::ONE - ty, Vec4::ONE - tz);
        let xy = [ux * uy, tx * uy, ux * ty, tx * ty];
        [
            xy[0] * uz,
            xy[1] * uz,
            xy[2] * uz,
            xy[3] * uz,
            xy[0] * tz,
            xy[1] * tz,
            xy[2] * tz,
            xy[3] * tz,
        ]
    }

    /// `Σ w·v` over the eight corners from +0.0 in corner order, every lane at once.
    #[inline(always)]
    fn dot8(&self, w: &[Vec4; 8], values: &[f32]) -> Vec4 {
        let [sx, sy, sz] = self.step;
        let off = [0, sx, sy, sy + sx, sz, sz + sx, sz + sy, sz + sy + sx];
        let b = self.base;
        let mut s = Vec4::ZERO;
        for (c, &o) in off.iter().enumerate() {
            let v = Vec4::new(
                values[b[0] + o],
                values[b[1] + o],
                values[b[2] + o],
                values[b[3] + o],
            );
            s += w[c] * v;
        }
        s
    }
}

impl Lattices {
    /// [`Self::all`] at four positions: lane `l` of each stencil is position `l`'s.
    #[inline(always)]
    pub fn all4(&self, x: [Vec3; 4]) -> [Trilinear4; 3] {
        let inv = self.inv;
        let [fu, fv, fw] = self.fd;
        let lane = |d: usize| Vec4::new(x[0][d], x[1][d], x[2][d], x[3][d]);
        let (xs, ys, zs) = (lane(0), lane(1), lane(2));
        let node = [
            taps4(&self.node[0], xs, inv),
            taps4(&self.node[1], ys, inv),
            taps4(&self.node[2], zs, inv),
        ];
        let half = [
            taps4(&self.half[0], xs, inv),
            taps4(&self.half[1], ys, inv),
            taps4(&self.half[2], zs, inv),
        ];
        let step = |line: &Line, stride: usize| if line.steps { stride } else { 0 };
        let u = Trilinear4::from_taps(
            fu,
            [node[0], half[1], half[2]],
            [
                step(&self.node[0], 1),
                step(&self.half[1], fu[0]),
                step(&self.half[2], fu[0] * fu[1]),
            ],
        );
        let v = Trilinear4::from_taps(
            fv,
            [half[0], node[1], half[2]],
            [
                step(&self.half[0], 1),
                step(&self.node[1], fv[0]),
                step(&self.half[2], fv[0] * fv[1]),
            ],
        );
        let w = Trilinear4::from_taps(
            fw,
            [half[0], half[1], node[2]],
            [
                step(&self.half[0], 1),
                step(&self.half[1], fw[0]),
                step(&self.node[2], fw[0] * fw[1]),
            ],
        );
        [u, v, w]
    }

    /// [`Self::velocity`] at four positions.
    #[inline(always)]
    pub fn velocity4(&self, velocity: &[Vec<f32>; 3], x: [Vec3; 4]) -> [Vec3; 4] {
        let [u, v, w] = self.all4(x);
        let (a, b, c) = (
            u.sample(&velocity[0]).to_array(),
            v.sample(&velocity[1]).to_array(),
            w.sample(&velocity[2]).to_array(),
        );
        [0, 1, 2, 3].map(|l| Vec3::new(a[l], b[l], c[l]))
    }
}

/// Velocity of the three face arrays at world position `x`, trilinear (used by advection).
#[inline]
pub fn sample_velocity(grid: &Grid, velocity: &[Vec<f32>; 3], x: Vec3) -> Vec3 {
    Lattices::new(grid).velocity(velocity, x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four-lane path gives every lane exactly the one-position path's bits, on a grid with
    /// a one-cell dimension (zero steps) and at positions beyond the walls (clamped taps).
    #[test]
    fn four_lanes_give_the_bits_of_one() {
        for dims in [[13, 7, 5], [6, 9, 1]] {
            let grid = Grid::new(dims, 0.1);
            let values: Vec<Vec<f32>> = (0..3)
                .map(|a| {
                    (0..grid.face_count(a))
                        .map(|f| (f as f32 * 0.37 + a as f32).sin())
                        .collect()
                })
                .collect();
            let values: [Vec<f32>; 3] = [values[0].clone(), values[1].clone(), values[2].clone()];
            let other = values
                .clone()
                .map(|v| v.iter().map(|x| x * 3.0 - 1.0).collect::<Vec<_>>());
            let lattices = Lattices::new(&grid);
            let ext = grid.extent();
            let x: Vec<Vec3> = (0..400)
                .map(|n| {
                    let f = |m: f32, e: f32| ((n as f32 * m).fract() * 1.2 - 0.1) * e;
                    Vec3::new(f(0.618, ext[0]), f(0.414, ext[1]), f(0.732, ext[2]))
                })
                .collect();
            for q in x.chunks_exact(4) {
                let q = [q[0], q[1], q[2], q[3]];
                let four = lattices.velocity4(&values, q);
                let st4 = lattices.all4(q);
                for l in 0..4 {
                    let one = lattices.velocity(&values, q[l]);
                    assert_eq!(
                        four[l].to_array().map(f32::to_bits),
                        one.to_array().map(f32::to_bits)
                    );
                    let st = lattices.all(q[l]);
                    for a in 0..3 {
                        let (p4, o4) = st4[a].sample_pair(&values[a], &other[a]);
                        let (p, o) = st[a].sample_pair(&values[a], &other[a]);
                        assert_eq!(p4[l].to_bits(), p.to_bits());
                        assert_eq!(o4[l].to_bits(), o.to_bits());
                    }
                }
            }
        }
    }

    #[test]
    fn trilinear_fast_path_matches_the_kernel_stencil() {
        let grid = Grid::new([13, 7, 1], 0.1);
        let values: Vec<Vec<f32>> = (0..3)
            .map(|a| {
                (0..grid.face_count(a))
                    .map(|f| (f as f32 * 0.37).sin())
                    .collect()
            })
            .collect();
        for n in 0..500 {
            let x = Vec3::new(
                (n as f32 * 0.618).fract() * 1.3,
                (n as f32 * 0.414).fract() * 0.7,
                (n as f32 * 0.732).fract() * 0.1,
            );
            for (a, values) in values.iter().enumerate() {
                let fast = Trilinear::new(&grid, a, x).sample(values);
                let slow = sample(&grid, Kernel::Linear, a, values, x);
                assert!(
                    (fast - slow).abs() < 1e-5,
                    "axis {a} at {x}: {fast} vs {slow}"
                );
            }
        }
    }
}
