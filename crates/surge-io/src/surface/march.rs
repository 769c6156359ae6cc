//! Marching tetrahedra on the Kuhn triangulation of the node grid (see the module doc of
//! [`crate::surface`]).

use glam::Vec3;
use rayon::prelude::*;

use super::{LevelSet, Mesh};

/// Edge directions of the Kuhn triangulation: node offsets d ∈ {0, 1}³ \ {0} as bits (x = 1,
/// y = 2, z = 4). An edge is keyed by its lower node and d; slot = 7·node + d − 1.
const DIRECTIONS: usize = 7;

/// The six tetrahedra of a cube around its main diagonal (corner bits as above), each positively
/// oriented (det(p1 − p0, p2 − p0, p3 − p0) > 0). Corners of each are ordered componentwise, so
/// the lower end of any edge is the corner with fewer bits.
const TETS: [[u8; 4]; 6] = {
    // Paths 0 → e_a → e_a + e_b → 7 for the six axis orders (a, b, c); the odd orders are made
    // positive by swapping their last two corners.
    let orders: [([u8; 3], bool); 6] = [
        ([0, 1, 2], true),
        ([1, 2, 0], true),
        ([2, 0, 1], true),
        ([0, 2, 1], false),
        ([2, 1, 0], false),
        ([1, 0, 2], false),
    ];
    let mut tets = [[0u8; 4]; 6];
    let mut t = 0;
    while t < 6 {
        let (o, even) = orders[t];
        let c1 = 1u8 << o[0];
        let c2 = c1 | (1u8 << o[1]);
        tets[t] = if even { [0, c1, c2, 7] } else { [0, c1, 7, c2] };
        t += 1;
    }
    tets
};

/// Triangulates the zero set of `ls` (inside: φ < 0). Where φ does not change sign across the
/// grid's outer nodes (the domain-box intersection guarantees it) the mesh is closed. Vertices come
/// in edge-slot order, triangles in cube order (z, y, x), then tetrahedron order.
pub fn march(ls: &LevelSet) -> Mesh {
    let [nx, ny, nz] = ls.dims;
    if nx < 2 || ny < 2 || nz < 2 {
        return Mesh::default();
    }
    let inside = |n: usize| ls.phi[n] < 0.0;
    let offset = |d: usize| (d & 1) + nx * (((d >> 1) & 1) + ny * ((d >> 2) & 1));

    // Crossing edges starting on each node layer: (slot, position, normal).
    let per_layer: Vec<Vec<(usize, Vec3, Vec3)>> = (0..nz)
        .into_par_iter()
        .map(|k| {
            let mut out = Vec::new();
            for j in 0..ny {
                for i in 0..nx {
                    let a = ls.index(i, j, k);
                    for d in 1..=DIRECTIONS {
                        let [di, dj, dk] = [d & 1, (d >> 1) & 1, (d >> 2) & 1];
                        if i + di >= nx || j + dj >= ny || k + dk >= nz {
                            continue;
                        }
                        let b = a + offset(d);
                        if inside(a) == inside(b) {
                            continue;
                        }
                        let (fa, fb) = (ls.phi[a], ls.phi[b]);
                        let t = (fa / (fa - fb)).clamp(0.0, 1.0);
                        let pa = ls.node(i, j, k);
                        let pb = ls.node(i + di, j + dj, k + dk);
                        let p = pa + t * (pb - pa);
                        let g = gradient(ls, i, j, k).lerp(gradient(ls, i + di, j + dj, k + dk), t);
                        // Outward is where φ grows; a flat φ falls back to the edge direction.
                        let toward_out = if inside(a) { pb - pa } else { pa - pb };
                        let n = g.try_normalize().filter(|n| n.dot(toward_out) > 0.0);
                        let n = n.unwrap_or_else(|| toward_out.normalize_or_zero());
                        out.push((DIRECTIONS * a + d - 1, p, n));
                    }
                }
            }
            out
        })
        .collect();

    let mut edge_vertex = vec![u32::MAX; DIRECTIONS * nx * ny * nz];
    let total: usize = per_layer.iter().map(Vec::len).sum();
    let mut positions = Vec::with_capacity(total);
    let mut normals = Vec::with_capacity(total);
    for (slot, p, n) in per_layer.into_iter().flatten() {
        edge_vertex[slot] = positions.len() as u32;
        positions.push(p);
        normals.push(n);
    }

    let per_slab: Vec<Vec<[u32; 3]>> = (0..nz - 1)
        .into_par_iter()
        .map(|k| {
            let mut tris = Vec::new();
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    let base = ls.index(i, j, k);
                    let node = |c: u8| base + offset(c as usize);
                    let mask: u8 = (0..8u8).fold(0, |m, c| m | (u8::from(inside(node(c))) << c));
                    if mask == 0 || mask == 0xff {
                        continue;
                    }
                    for tet in &TETS {
                        let edge = |p: usize, q: usize| {
                            let (lo, hi) = if tet[p].count_ones() < tet[q].count_ones() {
                                (tet[p], tet[q])
                            } else {
                                (tet[q], tet[p])
                            };
                            let slot = DIRECTIONS * node(lo) + (hi ^ lo) as usize - 1;
                            edge_vertex[slot]
                        };
                        tet_triangles(tet.map(|c| mask >> c & 1 == 1), edge, &mut tris);
                    }
                }
            }
            tris
        })
        .collect();
    let triangles = per_slab.into_iter().flatten().collect();
    Mesh {
        positions,
        normals,
        triangles,
    }
}

/// The triangles of one positively oriented tetrahedron whose corners are `inside` or not, wound
/// so their normals point from the inside corners to the outside ones.
fn tet_triangles(inside: [bool; 4], edge: impl Fn(usize, usize) -> u32, out: &mut Vec<[u32; 3]>) {
    let count = inside.iter().filter(|&&b| b).count();
    if count == 0 || count == 4 {
        return;
    }
    // Order the corners as an even permutation that starts with the lone corner (1 or 3 inside) or
    // with the two inside corners: it keeps the tetrahedron's positive orientation.
    let lone = count != 2;
    let first = |c: usize| {
        if count == 1 || count == 2 {
            inside[c]
        } else {
            !inside[c]
        }
    };
    let mut order: Vec<usize> = (0..4).filter(|&c| first(c)).collect();
    order.extend((0..4).filter(|&c| !first(c)));
    let inversions = (0..4)
        .flat_map(|a| (a + 1..4).map(move |b| (a, b)))
        .filter(|&(a, b)| order[a] > order[b])
        .count();
    if inversions % 2 == 1 {
        order.swap(2, 3);
    }
    let [a, b, c, d] = [order[0], order[1], order[2], order[3]];
    if lone {
        if count == 1 {
            out.push([edge(a, b), edge(a, c), edge(a, d)]);
        } else {
            out.push([edge(a, b), edge(a, d), edge(a, c)]);
        }
    } else {
        out.push([edge(a, c), edge(a, d), edge(b, d)]);
        out.push([edge(a, c), edge(b, d), edge(b, c)]);
    }
}

/// Central-difference ∇φ at node (i, j, k) (one-sided on the grid's faces), 1.
fn gradient(ls: &LevelSet, i: usize, j: usize, k: usize) -> Vec3 {
    let c = [i, j, k];
    let g: [f32; 3] = std::array::from_fn(|a| {
        let n = ls.dims[a];
        let lo = c[a].saturating_sub(1);
        let hi = (c[a] + 1).min(n - 1);
        if hi == lo {
            return 0.0;
        }
        let mut cl = c;
        let mut ch = c;
        cl[a] = lo;
        ch[a] = hi;
        let f = |p: [usize; 3]| ls.phi[ls.index(p[0], p[1], p[2])];
        (f(ch) - f(cl)) / ((hi - lo) as f32 * ls.spacing)
    });
    Vec3::from_array(g)
}
