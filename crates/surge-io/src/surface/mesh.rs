//! The triangle mesh a surface reconstruction produces, with the checks the tests rely on.

use std::collections::HashMap;

use glam::{DVec3, Vec3};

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
