//! A triangle mesh turned into a signed distance field on a local node lattice (mesh
//! obstacles), sampled trilinearly in the obstacle's local frame, so a moving mesh never needs the
//! field recomputed.
//!
//! Each node holds the exact distance to the nearest triangle (closest point on a triangle, Ericson,
//! *Real-Time Collision Detection*, 2005, §5.1.5), negative where the generalized winding number
//! (Jacobson, Kavan & Sorkine-Hornung 2013: the sum of the triangles' solid angles, Van Oosterom &
//! Strackee 1983, over 4π) exceeds ½ in magnitude. The winding number is robust to either face
//! orientation, small holes and self-overlaps, unlike a single ray's parity. Building costs
//! `nodes × triangles` (one thread): a few dozen triangles on a 30³ lattice take milliseconds;
//! meshes of many thousands of triangles on fine grids take seconds.

use glam::{DVec3, Vec3};

/// Nodes of padding around the mesh's bounding box, so the field holds the outside distance to a
/// few cells from the surface.
const PAD: usize = 3;

/// Signed distance samples of a mesh, local frame (scaled mesh coordinates), metres.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshSdf {
    /// Local position of node (0, 0, 0).
    pub origin: Vec3,
    /// Node spacing, metres.
    pub h: f32,
    /// Nodes along each axis (at least 2).
    pub dims: [usize; 3],
    /// φ at the nodes, x fastest, metres.
    pub values: Vec<f32>,
    /// Largest distance of a vertex from the local origin, metres.
    pub bounding_radius: f32,
}

impl MeshSdf {
    /// Samples the mesh `triangles` (file coordinates, times `scale`) every `h` metres.
    pub fn build(triangles: &[[[f64; 3]; 3]], scale: f64, h: f64) -> Self {
        let tris: Vec<[DVec3; 3]> = triangles
            .iter()
            .map(|t| t.map(|v| DVec3::from(v) * scale))
            .collect();
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        let mut radius = 0.0f64;
        for v in tris.iter().flatten() {
            lo = lo.min(*v);
            hi = hi.max(*v);
            radius = radius.max(v.length());
        }
        if tris.is_empty() {
            (lo, hi) = (DVec3::ZERO, DVec3::ZERO);
        }
        let pad = PAD as f64 * h;
        let origin = lo - DVec3::splat(pad);
        let dims =
            [0, 1, 2].map(|a| (((hi[a] - lo[a] + 2.0 * pad) / h).ceil() as usize + 1).max(2));
        let mut values = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let p = origin + DVec3::new(i as f64, j as f64, k as f64) * h;
                    values.push(signed_distance(&tris, p) as f32);
                }
            }
        }
        Self {
            origin: origin.as_vec3(),
            h: h as f32,
            dims,
            values,
            bounding_radius: radius as f32,
        }
    }

    /// φ at local point `l`: trilinear inside the lattice; outside it, φ at the nearest lattice
    /// point plus the distance to it (an upper bound of the true distance that grows like it).
    pub fn eval(&self, l: Vec3) -> f32 {
        let [nx, ny, nz] = self.dims;
        let g = (l - self.origin) / self.h;
        let top = Vec3::new((nx - 1) as f32, (ny - 1) as f32, (nz - 1) as f32);
        let gc = g.clamp(Vec3::ZERO, top);
        let extra = (g - gc).length() * self.h;
        let base = gc.floor().min(top - Vec3::ONE);
        let f = gc - base;
        let (i, j, k) = (base.x as usize, base.y as usize, base.z as usize);
        let at = |di: usize, dj: usize, dk: usize| {
            self.values[(i + di) + nx * ((j + dj) + ny * (k + dk))]
        };
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let x00 = lerp(at(0, 0, 0), at(1, 0, 0), f.x);
        let x10 = lerp(at(0, 1, 0), at(1, 1, 0), f.x);
        let x01 = lerp(at(0, 0, 1), at(1, 0, 1), f.x);
        let x11 = lerp(at(0, 1, 1), at(1, 1, 1), f.x);
        lerp(lerp(x00, x10, f.y), lerp(x01, x11, f.y), f.z) + extra
    }
}

/// Exact signed distance from `p` to the mesh, f64: nearest-triangle distance, negative inside by
/// the generalized winding number.
pub fn signed_distance(tris: &[[DVec3; 3]], p: DVec3) -> f64 {
    let mut d2 = f64::INFINITY;
    let mut winding = 0.0;
    for t in tris {
        d2 = d2.min((closest_point_on_triangle(p, t) - p).length_squared());
        winding += solid_angle(p, t);
    }
    let d = d2.sqrt();
    if (winding / (4.0 * std::f64::consts::PI)).abs() > 0.5 {
        -d
    } else {
        d
    }
}

/// Signed solid angle of triangle `t` seen from `p` (Van Oosterom & Strackee 1983).
fn solid_angle(p: DVec3, t: &[DVec3; 3]) -> f64 {
    let (a, b, c) = (t[0] - p, t[1] - p, t[2] - p);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    2.0 * num.atan2(den)
}

/// The point of triangle `t` nearest to `p` (Ericson 2005, §5.1.5: by Voronoi region).
pub fn closest_point_on_triangle(p: DVec3, t: &[DVec3; 3]) -> DVec3 {
    let [a, b, c] = *t;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if denom.abs() < f64::MIN_POSITIVE {
        // A degenerate (zero-area) triangle: its vertex nearest to p.
        return [a, b, c]
            .into_iter()
            .min_by(|x, y| {
                (*x - p)
                    .length_squared()
                    .total_cmp(&(*y - p).length_squared())
            })
            .unwrap_or(a);
    }
    let (v, w) = (vb / denom, vc / denom);
    a + ab * v + ac * w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obj::parse_obj;

    /// The unit cube [−½, ½]³ of `tests/data/cube.obj`'s layout, 12 triangles.
    const CUBE: &str = "v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv 0.5 0.5 -0.5\nv -0.5 0.5 -0.5\n\
v -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv 0.5 0.5 0.5\nv -0.5 0.5 0.5\n\
f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 3 4 8 7\nf 2 3 7 6\nf 1 5 8 4\n";

    #[test]
    fn cube_mesh_field_matches_the_box_distance() {
        let tris = parse_obj(CUBE).expect("valid");
        assert_eq!(tris.len(), 12);
        let sdf = MeshSdf::build(&tris, 2.0, 0.1);
        let boxed = crate::obstacle::ShapeSdf::Box { half: Vec3::ONE };
        for p in [
            Vec3::ZERO,
            Vec3::new(0.5, 0.2, -0.3),
            Vec3::new(1.25, 0.0, 0.0),
            Vec3::new(0.95, 0.95, 0.0),
            Vec3::new(1.2, 1.1, -1.05),
            Vec3::new(3.0, 0.0, 0.0),
        ] {
            let (m, b) = (sdf.eval(p), boxed.eval(p));
            // Trilinear interpolation of a distance with kinks (edges, medial planes) errs by
            // a fraction of the spacing there; exact on the flat parts.
            assert!((m - b).abs() < 0.05, "at {p}: mesh {m}, box {b}");
            assert_eq!(m < 0.0, b < 0.0, "sign at {p}");
        }
        assert!((sdf.bounding_radius - 3f32.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn closest_point_regions() {
        let t = [DVec3::ZERO, DVec3::X, DVec3::Y];
        assert_eq!(
            closest_point_on_triangle(DVec3::new(-1.0, -1.0, 0.0), &t),
            DVec3::ZERO
        );
        assert_eq!(
            closest_point_on_triangle(DVec3::new(0.25, 0.25, 2.0), &t),
            DVec3::new(0.25, 0.25, 0.0)
        );
        let e = closest_point_on_triangle(DVec3::new(1.0, 1.0, 0.0), &t);
        assert!((e - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-12);
    }
}
