//! The smoothed particle level set of Zhu & Bridson (2005) on a node grid (its types are
//! [`surge_core::surface`]'s).

use glam::Vec3;
use rayon::prelude::*;
use surge_core::surface::{LevelSet, SurfaceParams};

/// [`LevelSet::from_fn`] with the z-layers of nodes sampled in parallel: the same value at every
/// node, whatever the thread count.
pub(crate) fn sample_parallel(
    origin: Vec3,
    spacing: f32,
    dims: [usize; 3],
    f: impl Fn(Vec3) -> f32 + Sync,
) -> LevelSet {
    let [nx, ny, nz] = dims;
    let mut phi = vec![0.0; nx * ny * nz];
    if nx * ny > 0 {
        phi.par_chunks_mut(nx * ny)
            .enumerate()
            .for_each(|(k, layer)| {
                for j in 0..ny {
                    for i in 0..nx {
                        layer[i + nx * j] =
                            f(origin + spacing * Vec3::new(i as f32, j as f32, k as f32));
                    }
                }
            });
    }
    LevelSet {
        origin,
        spacing,
        dims,
        phi,
    }
}

/// Max-norm signed distance to the box `[0, domain]`: < 0 inside (exact distance to the nearest
/// wall there), > 0 outside.
pub(crate) fn box_distance(x: Vec3, domain: Vec3) -> f32 {
    let lo = -x;
    let hi = x - domain;
    lo.max(hi).max_element()
}

/// Particles sorted into cubic bins of at least [`SurfaceParams::bin_size`] (a stable counting
/// sort); a node's neighbours lie in the bins its kernel ball touches.
struct Bins {
    dims: [usize; 3],
    size: Vec3,
    offsets: Vec<u32>,
    sorted: Vec<Vec3>,
}

impl Bins {
    fn new(positions: &[Vec3], domain: Vec3, min_size: f32) -> Self {
        let n = |l: f32| ((l / min_size).floor().max(1.0)) as usize;
        let dims = [n(domain.x), n(domain.y), n(domain.z)];
        let size = domain / Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        let mut bins = Self {
            dims,
            size,
            offsets: vec![0; dims[0] * dims[1] * dims[2] + 1],
            sorted: Vec::with_capacity(positions.len()),
        };
        let keys: Vec<usize> = positions.iter().map(|&p| bins.bin_of(p)).collect();
        for &b in &keys {
            bins.offsets[b + 1] += 1;
        }
        for b in 0..bins.offsets.len() - 1 {
            bins.offsets[b + 1] += bins.offsets[b];
        }
        let mut next = bins.offsets.clone();
        let mut sorted = vec![Vec3::ZERO; positions.len()];
        for (&p, &b) in positions.iter().zip(&keys) {
            sorted[next[b] as usize] = p;
            next[b] += 1;
        }
        bins.sorted = sorted;
        bins
    }

    fn coord(&self, x: f32, axis: usize) -> usize {
        let c = (x / self.size[axis]).floor();
        (c.max(0.0) as usize).min(self.dims[axis] - 1)
    }

    fn bin_of(&self, p: Vec3) -> usize {
        let [i, j, k] = [0, 1, 2].map(|a| self.coord(p[a], a));
        i + self.dims[0] * (j + self.dims[1] * k)
    }
}

/// Zhu & Bridson's φ at `x` from the binned particles: |x − x̄| − r, or R where no particle lies
/// within R. Sums run over bins in z, y, x order and particles in bin order.
fn zhu_bridson(x: Vec3, bins: &Bins, params: &SurfaceParams) -> f32 {
    let r = params.kernel_radius;
    let inv_r2 = 1.0 / (r * r);
    let lo = [0, 1, 2].map(|a| bins.coord(x[a] - r, a));
    let hi = [0, 1, 2].map(|a| bins.coord(x[a] + r, a));
    let mut wsum = 0.0f32;
    let mut xsum = Vec3::ZERO;
    for k in lo[2]..=hi[2] {
        for j in lo[1]..=hi[1] {
            for i in lo[0]..=hi[0] {
                let b = i + bins.dims[0] * (j + bins.dims[1] * k);
                let range = bins.offsets[b] as usize..bins.offsets[b + 1] as usize;
                for &p in &bins.sorted[range] {
                    let d = p - x;
                    let s2 = d.length_squared() * inv_r2;
                    if s2 < 1.0 {
                        let t = 1.0 - s2;
                        let w = t * t * t;
                        wsum += w;
                        // Relative to x, so the sum keeps its precision far from the origin.
                        xsum += w * d;
                    }
                }
            }
        }
    }
    if wsum > 0.0 {
        (xsum / wsum).length() - params.radius
    } else {
        r
    }
}

/// Samples the particle level set of `positions` (metres) in the domain `[0, domain]` on the node
/// grid of [`LevelSet::grid_for_domain`], intersected with the domain box (see the module doc).
pub fn particle_level_set(positions: &[Vec3], domain: Vec3, params: &SurfaceParams) -> LevelSet {
    let bins = Bins::new(positions, domain, params.bin_size());
    let (origin, dims) = LevelSet::grid_for_domain(domain, params.spacing);
    let mut ls = sample_parallel(origin, params.spacing, dims, |x| {
        zhu_bridson(x, &bins, params)
    });
    // The raw field caps the filtered one (without the filter the cap changes nothing).
    let raw = (params.smoothing > 0).then(|| ls.phi.clone());
    let mut scratch = Vec::new();
    for _ in 0..params.smoothing {
        smooth_pass(&mut ls, params.smoothing_weight, &mut scratch);
    }
    let keep = params.keep();
    let (h, [nx, ny, _]) = (params.spacing, dims);
    if nx * ny > 0 {
        ls.phi
            .par_chunks_mut(nx * ny)
            .enumerate()
            .for_each(|(k, layer)| {
                for j in 0..ny {
                    for i in 0..nx {
                        let n = i + nx * j;
                        let mut phi = layer[n];
                        if let Some(raw) = &raw {
                            phi = phi.min(raw[n + nx * ny * k] + keep);
                        }
                        let x = origin + h * Vec3::new(i as f32, j as f32, k as f32);
                        layer[n] = phi.max(box_distance(x, domain));
                    }
                }
            });
    }
    ls
}

/// One pass of the separable filter (w, 1 − 2w, w) along x, then y, then z, edges replicated
/// (surface_smooth.wgsl's `filtered`, the same expression); `scratch` is reused between axes.
fn smooth_pass(ls: &mut LevelSet, w: f32, scratch: &mut Vec<f32>) {
    let [nx, ny, nz] = ls.dims;
    let strides = [1, nx, nx * ny];
    let lens = [nx, ny, nz];
    scratch.resize(ls.phi.len(), 0.0);
    for axis in 0..3 {
        let (st, len) = (strides[axis], lens[axis]);
        let src = &ls.phi;
        scratch.par_iter_mut().enumerate().for_each(|(n, out)| {
            let c = (n / st) % len;
            let lo = if c > 0 { src[n - st] } else { src[n] };
            let hi = if c + 1 < len { src[n + st] } else { src[n] };
            *out = w * (lo + hi) + (1.0 - 2.0 * w) * src[n];
        });
        std::mem::swap(&mut ls.phi, scratch);
    }
}
