//! Interpolation kernels of the transfers (docs/NUMERICS.md, "Kernels and transfers").
//!
//! Distances are in cells. A [`Stencil`] lists the lattice nodes a point touches along one axis and
//! their weights, so that P2G, G2P and advection share one definition of the kernel.

use surge_core::Kernel;

/// 1D kernel value N(s), s in cells.
#[inline]
pub fn weight(kernel: Kernel, s: f32) -> f32 {
    let a = s.abs();
    match kernel {
        Kernel::Linear => (1.0 - a).max(0.0),
        Kernel::Quadratic => {
            if a < 0.5 {
                0.75 - a * a
            } else if a < 1.5 {
                0.5 * (1.5 - a) * (1.5 - a)
            } else {
                0.0
            }
        }
    }
}

/// Derivative dN/ds of the 1D kernel, s in cells.
#[inline]
pub fn weight_derivative(kernel: Kernel, s: f32) -> f32 {
    let a = s.abs();
    let sign = if s < 0.0 { -1.0 } else { 1.0 };
    match kernel {
        Kernel::Linear => {
            if a < 1.0 {
                -sign
            } else {
                0.0
            }
        }
        Kernel::Quadratic => {
            if a < 0.5 {
                -2.0 * s
            } else if a < 1.5 {
                -sign * (1.5 - a)
            } else {
                0.0
            }
        }
    }
}

/// Half-width of the kernel's support, cells.
#[inline]
pub fn support(kernel: Kernel) -> f32 {
    match kernel {
        Kernel::Linear => 1.0,
        Kernel::Quadratic => 1.5,
    }
}

/// The nodes `base, base+1, …, base+len−1` a point at lattice coordinate `q` touches along one axis,
/// with weight `w[m] = N(q − (base + m))` and derivative `dw[m] = N'(q − (base + m))`.
#[derive(Clone, Copy, Debug)]
pub struct Stencil {
    /// First node.
    pub base: i32,
    /// Number of nodes (2 linear, 3 quadratic).
    pub len: usize,
    /// Weights.
    pub w: [f32; 3],
    /// Weight derivatives with respect to q (per cell).
    pub dw: [f32; 3],
}

impl Stencil {
    /// Stencil of `kernel` at lattice coordinate `q` (cells, relative to the lattice's node 0).
    #[inline]
    pub fn new(kernel: Kernel, q: f32) -> Self {
        let (base, len) = match kernel {
            Kernel::Linear => (q.floor() as i32, 2),
            Kernel::Quadratic => ((q - 0.5).floor() as i32, 3),
        };
        let mut w = [0.0; 3];
        let mut dw = [0.0; 3];
        for m in 0..len {
            let s = q - (base + m as i32) as f32;
            w[m] = weight(kernel, s);
            dw[m] = weight_derivative(kernel, s);
        }
        Self { base, len, w, dw }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_are_partitions_of_unity_and_reproduce_linear_functions() {
        for kernel in [Kernel::Linear, Kernel::Quadratic] {
            for n in 0..100 {
                let q = -2.99 + n as f32 * 0.0731;
                let st = Stencil::new(kernel, q);
                let sum: f32 = st.w[..st.len].iter().sum();
                let first: f32 = (0..st.len)
                    .map(|m| st.w[m] * (st.base + m as i32) as f32)
                    .sum();
                let dsum: f32 = st.dw[..st.len].iter().sum();
                assert!((sum - 1.0).abs() < 1e-5, "{kernel:?} q={q} sum={sum}");
                assert!((first - q).abs() < 1e-4, "{kernel:?} q={q} first={first}");
                assert!(dsum.abs() < 1e-5, "{kernel:?} q={q} dsum={dsum}");
            }
        }
    }

    #[test]
    fn derivative_matches_finite_difference() {
        for kernel in [Kernel::Linear, Kernel::Quadratic] {
            for s in [-1.3f32, -0.7, -0.2, 0.3, 0.8, 1.2] {
                let h = 1e-3;
                let fd = (weight(kernel, s + h) - weight(kernel, s - h)) / (2.0 * h);
                assert!(
                    (fd - weight_derivative(kernel, s)).abs() < 1e-2,
                    "{kernel:?} {s}"
                );
            }
        }
    }
}
