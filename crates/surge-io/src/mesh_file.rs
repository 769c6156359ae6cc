//! Surface mesh files: Wavefront OBJ (`v`, `vn`, `f a//a b//b c//c`) and binary little-endian PLY
//! (vertex `x y z nx ny nz` floats, face `list uchar int vertex_indices`), written atomically. The
//! readers accept what the writers write (and ASCII whitespace variations of it): they are for
//! `surge render`, not general-purpose importers.

use std::fmt::Write as _;
use std::path::Path;

use glam::Vec3;

use crate::surface::Mesh;
use crate::{IoError, write_atomic};

/// A mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum MeshFormat {
    /// Wavefront OBJ, text.
    #[default]
    Obj,
    /// PLY, binary little-endian.
    Ply,
}

impl MeshFormat {
    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Obj => "obj",
            Self::Ply => "ply",
        }
    }

    /// The format of `path` from its extension.
    pub fn from_path(path: &Path) -> Option<Self> {
        match path.extension()?.to_str()? {
            "obj" => Some(Self::Obj),
            "ply" => Some(Self::Ply),
            _ => None,
        }
    }
}

/// File name of frame `frame`'s mesh: `mesh_000042.obj`.
pub fn mesh_name(frame: u32, format: MeshFormat) -> String {
    format!("mesh_{frame:06}.{}", format.extension())
}

/// The last line of an OBJ that Surge writes: `# end: N vertices, M triangles`, so that a file cut
/// short (OBJ has no counts of its own) is refused by [`decode_obj`].
const OBJ_END: &str = "# end: ";

/// Encodes `mesh` as OBJ; each line of `comment` becomes a `#` line, and a last comment line
/// gives the counts ([`decode_obj`] checks them).
pub fn encode_obj(mesh: &Mesh, comment: &str) -> Vec<u8> {
    let mut s = String::with_capacity(64 * mesh.positions.len() + 32 * mesh.triangles.len());
    for line in comment.lines() {
        let _ = writeln!(s, "# {line}");
    }
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    for n in &mesh.normals {
        let _ = writeln!(s, "vn {} {} {}", n.x, n.y, n.z);
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        let _ = writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}");
    }
    let _ = writeln!(
        s,
        "{OBJ_END}{} vertices, {} triangles",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    s.into_bytes()
}

/// Encodes `mesh` as binary little-endian PLY; each line of `comment` becomes a `comment` line.
pub fn encode_mesh_ply(mesh: &Mesh, comment: &str) -> Vec<u8> {
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    for line in comment.lines().map(str::trim_end).filter(|l| !l.is_empty()) {
        let _ = writeln!(header, "comment {line}");
    }
    let _ = write!(
        header,
        "element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    let mut out = header.into_bytes();
    out.reserve(24 * mesh.positions.len() + 13 * mesh.triangles.len());
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        for v in [p.x, p.y, p.z, n.x, n.y, n.z] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    for t in &mesh.triangles {
        out.push(3);
        for &i in t {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}

/// Writes `mesh` to `path` atomically in `format`.
pub fn write_mesh(
    path: &Path,
    mesh: &Mesh,
    format: MeshFormat,
    comment: &str,
) -> Result<(), IoError> {
    let bytes = match format {
        MeshFormat::Obj => encode_obj(mesh, comment),
        MeshFormat::Ply => encode_mesh_ply(mesh, comment),
    };
    write_atomic(path, &bytes)
}

/// Reads a mesh written by [`write_mesh`] (format from the extension).
pub fn read_mesh(path: &Path) -> Result<Mesh, IoError> {
    let bytes = std::fs::read(path).map_err(|source| IoError::Read {
        path: path.to_owned(),
        source,
    })?;
    let decoded = match MeshFormat::from_path(path) {
        Some(MeshFormat::Obj) => decode_obj(&bytes),
        Some(MeshFormat::Ply) => decode_mesh_ply(&bytes),
        None => Err("the extension is neither .obj nor .ply".to_owned()),
    };
    decoded.map_err(|message| IoError::Mesh {
        path: path.to_owned(),
        message,
    })
}

/// Decodes an OBJ of triangles with `v`, optional `vn` (one per vertex) and `f` lines. A face
/// index is `v`, `v/vt`, `v//vn` or `v/vt/vn` (only `v` is used; a token cut short, `3//` or
/// `3/`, is refused). A file that Surge wrote (first line `# surge …`) must end with the
/// `# end: N vertices, M triangles` line of [`encode_obj`], and its counts must match: a
/// truncated file is refused, not read as a smaller mesh.
pub fn decode_obj(bytes: &[u8]) -> Result<Mesh, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("not UTF-8 text: {e}"))?;
    let mut mesh = Mesh::default();
    let mut end: Option<(usize, usize)> = None;
    let from_surge = text.starts_with("# surge ");
    for (n, line) in text.lines().enumerate() {
        if end.is_some() && !line.trim().is_empty() {
            return Err(format!(
                "line {}: text after the `{}` line",
                n + 1,
                OBJ_END.trim_end()
            ));
        }
        if let Some(counts) = line.strip_prefix(OBJ_END) {
            let w: Vec<&str> = counts.split_whitespace().collect();
            let parsed = match w[..] {
                [v, "vertices,", t, "triangles"] => v.parse().ok().zip(t.parse().ok()),
                _ => None,
            };
            end = Some(parsed.ok_or_else(|| {
                format!(
                    "line {}: malformed `{}` line (truncated?)",
                    n + 1,
                    line.trim_end()
                )
            })?);
            continue;
        }
        let line_no = n + 1;
        let mut words = line.split_whitespace();
        let floats = |words: std::str::SplitWhitespace<'_>| -> Result<Vec3, String> {
            let v: Vec<f32> = words
                .map(str::parse)
                .collect::<Result<_, _>>()
                .map_err(|e| format!("line {line_no}: bad number: {e}"))?;
            match v[..] {
                [x, y, z] => Ok(Vec3::new(x, y, z)),
                _ => Err(format!(
                    "line {line_no}: expected 3 numbers, found {}",
                    v.len()
                )),
            }
        };
        match words.next() {
            Some("v") => mesh.positions.push(floats(words)?),
            Some("vn") => mesh.normals.push(floats(words)?),
            Some("f") => {
                let idx: Vec<u32> = words
                    .map(|w| {
                        let parts: Vec<&str> = w.split('/').collect();
                        // `v`, `v/vt`, `v//vn`, `v/vt/vn`: the last part is never empty.
                        let whole = parts.len() <= 3 && parts.last().is_some_and(|p| !p.is_empty());
                        parts
                            .first()
                            .filter(|_| whole)
                            .and_then(|i| i.parse::<u32>().ok())
                            .filter(|&i| i >= 1)
                            .map(|i| i - 1)
                    })
                    .collect::<Option<_>>()
                    .ok_or_else(|| format!("line {line_no}: bad face index"))?;
                match idx[..] {
                    [a, b, c] => mesh.triangles.push([a, b, c]),
                    _ => return Err(format!("line {line_no}: not a triangle")),
                }
            }
            Some(w) if w.starts_with('#') => {}
            None => {}
            Some(w) => return Err(format!("line {line_no}: unknown statement `{w}`")),
        }
    }
    match end {
        Some((v, t)) if (v, t) != (mesh.positions.len(), mesh.triangles.len()) => {
            return Err(format!(
                "the `{}` line declares {v} vertices and {t} triangles, the file has {} and {} \
                 (truncated?)",
                OBJ_END.trim_end(),
                mesh.positions.len(),
                mesh.triangles.len()
            ));
        }
        None if from_surge => {
            return Err(format!(
                "written by surge but without its last line `{}N vertices, M triangles` \
                 (truncated?)",
                OBJ_END
            ));
        }
        _ => {}
    }
    finish(mesh)
}

/// Decodes a binary little-endian PLY mesh as [`encode_mesh_ply`] writes it.
pub fn decode_mesh_ply(bytes: &[u8]) -> Result<Mesh, String> {
    const END: &[u8] = b"end_header\n";
    let end = bytes
        .windows(END.len())
        .position(|w| w == END)
        .ok_or("no `end_header` line")?
        + END.len();
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| "header is not text")?;
    let mut vertices = None;
    let mut faces = None;
    let mut vertex_props = Vec::new();
    let mut element = "";
    for line in header.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w[..] {
            ["format", f, _] if f != "binary_little_endian" => {
                return Err(format!("format `{f}` is not binary_little_endian"));
            }
            ["element", name, count] => {
                let count: usize = count
                    .parse()
                    .map_err(|_| format!("bad count in `{line}`"))?;
                element = if name == "vertex" { "vertex" } else { "face" };
                match name {
                    "vertex" => vertices = Some(count),
                    "face" => faces = Some(count),
                    _ => return Err(format!("unexpected element `{name}`")),
                }
            }
            ["property", "float", name] if element == "vertex" => {
                vertex_props.push(name.to_owned())
            }
            ["property", "list", "uchar", "int", "vertex_indices"] if element == "face" => {}
            ["property", ..] => return Err(format!("unsupported property `{line}`")),
            _ => {}
        }
    }
    if vertex_props != ["x", "y", "z", "nx", "ny", "nz"] {
        return Err(format!(
            "vertex properties {vertex_props:?} are not x y z nx ny nz"
        ));
    }
    let (nv, nf) = (vertices.ok_or("no vertex element")?, faces.unwrap_or(0));
    let body = &bytes[end..];
    // Checked: hostile counts must not wrap round to the body's length (and then index past it).
    let expected = nv
        .checked_mul(24)
        .zip(nf.checked_mul(13))
        .and_then(|(v, f)| v.checked_add(f));
    if expected != Some(body.len()) {
        return Err(format!(
            "{} bytes of data, expected 24 × {nv} + 13 × {nf} for {nv} vertices and {nf} triangles",
            body.len(),
        ));
    }
    let f = |o: usize| f32::from_le_bytes([body[o], body[o + 1], body[o + 2], body[o + 3]]);
    let mut mesh = Mesh::default();
    for v in 0..nv {
        let o = 24 * v;
        mesh.positions.push(Vec3::new(f(o), f(o + 4), f(o + 8)));
        mesh.normals
            .push(Vec3::new(f(o + 12), f(o + 16), f(o + 20)));
    }
    for t in 0..nf {
        let o = 24 * nv + 13 * t;
        if body[o] != 3 {
            return Err(format!("face {t} has {} vertices, not 3", body[o]));
        }
        let i = |k: usize| {
            let b = o + 1 + 4 * k;
            i32::from_le_bytes([body[b], body[b + 1], body[b + 2], body[b + 3]])
        };
        let tri = [i(0), i(1), i(2)];
        if tri.iter().any(|&i| i < 0) {
            return Err(format!("face {t} has a negative index"));
        }
        mesh.triangles.push(tri.map(|i| i as u32));
    }
    finish(mesh)
}

fn finish(mesh: Mesh) -> Result<Mesh, String> {
    let n = mesh.positions.len();
    if !mesh.normals.is_empty() && mesh.normals.len() != n {
        return Err(format!("{} normals for {n} vertices", mesh.normals.len()));
    }
    if let Some(t) = mesh
        .triangles
        .iter()
        .find(|t| t.iter().any(|&i| i as usize >= n))
    {
        return Err(format!("triangle {t:?} indexes past the {n} vertices"));
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> Mesh {
        Mesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
            normals: vec![Vec3::NEG_ONE.normalize(), Vec3::X, Vec3::Y, Vec3::Z],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    #[test]
    fn obj_and_ply_decode_what_they_encode() {
        let m = tetrahedron();
        assert_eq!(decode_obj(&encode_obj(&m, "a\nb")).expect("obj"), m);
        assert_eq!(decode_mesh_ply(&encode_mesh_ply(&m, "a")).expect("ply"), m);
        assert!((m.volume() - 1.0 / 6.0).abs() < 1e-12);
        assert!(m.topology().is_closed_manifold());
        assert_eq!(m.topology().euler_characteristic(), 2);
    }

    #[test]
    fn truncated_files_are_refused() {
        let m = tetrahedron();
        let ply = encode_mesh_ply(&m, "");
        let e = decode_mesh_ply(&ply[..ply.len() - 1]).expect_err("short");
        assert!(e.contains("expected"), "{e}");
        let e = decode_obj(b"v 1 2\n").expect_err("two numbers");
        assert!(e.contains("line 1"), "{e}");
        let e = decode_obj(b"v 0 0 0\nf 1 2 3\n").expect_err("index past the end");
        assert!(e.contains("past"), "{e}");
        // Cut anywhere, an OBJ that Surge wrote is refused (it ends with its counts).
        let obj = encode_obj(&m, "surge test");
        assert!(decode_obj(&obj).is_ok());
        // (From the end of the first line on: it marks the file as Surge's.)
        let first = obj.iter().position(|&b| b == b'\n').expect("a first line");
        for cut in first..obj.len() {
            if cut + 1 == obj.len() {
                continue; // only the final newline is gone: nothing is lost
            }
            assert!(
                decode_obj(&obj[..cut]).is_err(),
                "cut at {cut} of {}",
                obj.len()
            );
        }
        let e = decode_obj(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//1 2//2 3//\n").expect_err("cut token");
        assert!(e.contains("bad face index"), "{e}");
    }

    #[test]
    fn a_count_that_wraps_round_is_refused() {
        // 24 × 2^61 wraps to 0 in 64-bit arithmetic: the empty body must not pass the size check.
        let header = b"ply\nformat binary_little_endian 1.0\nelement vertex 2305843009213693952\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nend_header\n";
        let e = decode_mesh_ply(header).expect_err("wrapping count");
        assert!(e.contains("0 bytes of data"), "{e}");
    }
}
