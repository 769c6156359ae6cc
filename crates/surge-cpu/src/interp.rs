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

/// Velocity of the three face arrays at world position `x`, trilinear (used by advection).
#[inline]
pub fn sample_velocity(grid: &Grid, velocity: &[Vec<f32>; 3], x: Vec3) -> Vec3 {
    Vec3::new(
        sample(grid, Kernel::Linear, 0, &velocity[0], x),
        sample(grid, Kernel::Linear, 1, &velocity[1], x),
        sample(grid, Kernel::Linear, 2, &velocity[2], x),
    )
}
