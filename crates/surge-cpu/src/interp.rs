//! Sampling a MAC face array at a point with a transfer kernel: shared by G2P and advection.

use glam::Vec3;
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

/// The eight nodes and weights of trilinear interpolation of component `axis` at world position `x`:
/// the linear-kernel stencil with the lattice coordinate clamped into the lattice, which gives the
/// same constant extension at the walls as [`clamp_node`] (the fast path of advection and G2P).
#[derive(Clone, Copy, Debug)]
pub struct Trilinear {
    /// Flat face indices.
    pub index: [usize; 8],
    /// Weights, summing to one.
    pub weight: [f32; 8],
}

impl Trilinear {
    /// Stencil of component `axis` at `x` (world metres).
    #[inline]
    pub fn new(grid: &Grid, axis: usize, x: Vec3) -> Self {
        let fd = grid.face_dims(axis);
        let o = Grid::face_offset(axis);
        let inv = 1.0 / grid.dx;
        let mut base = [0usize; 3];
        let mut step = [0usize; 3];
        let mut t = [0.0f32; 3];
        let stride = [1, fd[0], fd[0] * fd[1]];
        for d in 0..3 {
            let n = fd[d];
            let q = (x[d] * inv - o[d]).clamp(0.0, (n - 1) as f32);
            let i0 = (q as usize).min(n.saturating_sub(2));
            base[d] = i0;
            t[d] = q - i0 as f32;
            step[d] = if n > 1 { stride[d] } else { 0 };
        }
        let b = base[0] + fd[0] * (base[1] + fd[1] * base[2]);
        let mut index = [0; 8];
        let mut weight = [0.0; 8];
        for c in 0..8 {
            let (a, bb, cc) = (c & 1, (c >> 1) & 1, c >> 2);
            index[c] = b + a * step[0] + bb * step[1] + cc * step[2];
            let wx = if a == 1 { t[0] } else { 1.0 - t[0] };
            let wy = if bb == 1 { t[1] } else { 1.0 - t[1] };
            let wz = if cc == 1 { t[2] } else { 1.0 - t[2] };
            weight[c] = wx * wy * wz;
        }
        Self { index, weight }
    }

    /// Interpolated value of `values`.
    #[inline]
    pub fn sample(&self, values: &[f32]) -> f32 {
        let mut s = 0.0;
        for c in 0..8 {
            s += self.weight[c] * values[self.index[c]];
        }
        s
    }
}

/// Velocity of the three face arrays at world position `x`, trilinear (used by advection).
#[inline]
pub fn sample_velocity(grid: &Grid, velocity: &[Vec<f32>; 3], x: Vec3) -> Vec3 {
    Vec3::new(
        Trilinear::new(grid, 0, x).sample(&velocity[0]),
        Trilinear::new(grid, 1, x).sample(&velocity[1]),
        Trilinear::new(grid, 2, x).sample(&velocity[2]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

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
