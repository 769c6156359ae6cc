//! A small Wavefront OBJ reader for mesh obstacles: vertices (`v`) and polygon faces (`f`),
//! triangulated as fans; texture and normal indices (`f 1/2/3`), negative (relative) indices and
//! the usual grouping and material statements are accepted and ignored. Anything else is an
//! error naming its line, so a file that is not an OBJ is refused rather than read as empty.

/// Why an OBJ text was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("line {line}: {message}")]
pub struct ObjError {
    /// 1-based line of the problem (the last line for problems of the whole file).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// Statements of the OBJ format that carry nothing a solid needs.
const IGNORED: [&str; 12] = [
    "vt", "vn", "vp", "o", "g", "s", "usemtl", "mtllib", "l", "p", "cstype", "curv",
];

/// The triangles of an OBJ text, file coordinates.
pub fn parse_obj(text: &str) -> Result<Vec<[[f64; 3]; 3]>, ObjError> {
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut triangles = Vec::new();
    let mut last_line = 0;
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        last_line = line;
        let err = |message: String| ObjError { line, message };
        let body = raw.split('#').next().unwrap_or("").trim();
        let mut words = body.split_whitespace();
        let Some(tag) = words.next() else { continue };
        match tag {
            "v" => {
                let coords: Vec<&str> = words.collect();
                if !(3..=4).contains(&coords.len()) {
                    return Err(err(format!(
                        "a vertex needs 3 coordinates, got {}",
                        coords.len()
                    )));
                }
                let mut v = [0.0; 3];
                for (a, w) in coords.iter().take(3).enumerate() {
                    v[a] = w
                        .parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| {
                            err(format!("vertex coordinate `{w}` is not a finite number"))
                        })?;
                }
                vertices.push(v);
            }
            "f" => {
                let mut idx = Vec::new();
                for w in words {
                    let first = w.split('/').next().unwrap_or("");
                    let i: i64 = first
                        .parse()
                        .map_err(|_| err(format!("face index `{w}` is not an integer")))?;
                    let count = vertices.len() as i64;
                    let resolved = if i > 0 { i - 1 } else { count + i };
                    if i == 0 || resolved < 0 || resolved >= count {
                        return Err(err(format!(
                            "face index {i} refers to no vertex (there are {count} so far)"
                        )));
                    }
                    idx.push(resolved as usize);
                }
                if idx.len() < 3 {
                    return Err(err(format!(
                        "a face needs at least 3 vertices, got {}",
                        idx.len()
                    )));
                }
                for m in 1..idx.len() - 1 {
                    triangles.push([vertices[idx[0]], vertices[idx[m]], vertices[idx[m + 1]]]);
                }
            }
            t if IGNORED.contains(&t) => {}
            t => {
                return Err(err(format!(
                    "unknown statement `{t}` (not an OBJ file? expected v, f, vn, vt, o, g, s, usemtl, mtllib)"
                )));
            }
        }
    }
    if triangles.is_empty() {
        return Err(ObjError {
            line: last_line.max(1),
            message: "no faces: a mesh obstacle needs a closed triangle mesh".to_owned(),
        });
    }
    Ok(triangles)
}

/// Edges (vertex pairs, by position) that an odd number of triangles share, `None` when there
/// are none: every edge of a closed surface borders an even number of faces (two, on a
/// manifold), and a file cut short loses faces and leaves edges with one.
pub fn open_edges(triangles: &[[[f64; 3]; 3]]) -> Option<usize> {
    use std::collections::HashMap;
    let key = |v: [f64; 3]| v.map(f64::to_bits);
    let mut count: HashMap<([u64; 3], [u64; 3]), u32> = HashMap::new();
    for t in triangles {
        for e in 0..3 {
            let (a, b) = (key(t[e]), key(t[(e + 1) % 3]));
            if a == b {
                continue; // a degenerate edge bounds nothing
            }
            *count
                .entry(if a < b { (a, b) } else { (b, a) })
                .or_insert(0) += 1;
        }
    }
    let open = count.values().filter(|&&n| n % 2 == 1).count();
    (open > 0).then_some(open)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_fan_and_indices_resolve() {
        let t = parse_obj(
            "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 -1//1\n",
        )
        .expect("valid");
        assert_eq!(t.len(), 2);
        assert_eq!(t[1], [[0.0; 3], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse_obj("v 0 0 0\nv 1 0 0\nf 1 2 7\n").expect_err("bad index");
        assert_eq!(e.line, 3);
        let e = parse_obj("v 0 0 0\nv 1 x 0\n").expect_err("bad number");
        assert_eq!(e.line, 2);
        let e = parse_obj("{\"not\": \"obj\"}\n").expect_err("not obj");
        assert_eq!(e.line, 1);
        let e = parse_obj("v 0 0 0\n\n").expect_err("no faces");
        assert!(e.message.contains("no faces"), "{e}");
    }

    #[test]
    fn open_edges_find_a_missing_face() {
        let tetrahedron =
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n";
        let t = parse_obj(tetrahedron).expect("valid");
        assert_eq!(open_edges(&t), None);
        // Cut short: the last face is gone and its three edges border one face each.
        assert_eq!(open_edges(&t[..3]), Some(3));
    }
}
