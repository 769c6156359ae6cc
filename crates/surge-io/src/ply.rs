//! PLY point files (docs/ARCHITECTURE.md, "Command line, scene and output"): one `vertex` element
//! with float properties `x y z vx vy vz`, positions in world metres and velocities in m/s.
//!
//! The writer emits binary little-endian with exactly those six properties. The reader takes that
//! and any `ascii` or `binary_little_endian` PLY whose `vertex` element has float `x y z` (and
//! optionally `vx vy vz`), skipping other properties and elements. It treats the file as untrusted:
//! every count in the header is checked against the bytes that follow before anything is allocated
//! for it, and truncated or garbled input is an error, never a panic.

use std::path::Path;

use glam::Vec3;

use crate::{IoError, write_atomic};

/// Bytes one particle takes in the files this crate writes: six little-endian `f32`.
pub const PLY_BYTES_PER_PARTICLE: usize = 24;

/// Points read from a PLY file.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PlyPoints {
    /// Vertex positions (`x y z`), as stored: world metres for Surge's files.
    pub positions: Vec<Vec3>,
    /// Vertex velocities (`vx vy vz`) where the file has them: m/s for Surge's files.
    pub velocities: Option<Vec<Vec3>>,
    /// The header's `comment` lines, without the keyword.
    pub comments: Vec<String>,
}

/// The complete PLY file for `positions` and `velocities`: header and binary little-endian body.
///
/// Each line of `comment` becomes one `comment` line of the header (empty lines are dropped).
/// The two slices must have the same length.
pub fn encode_ply(positions: &[Vec3], velocities: &[Vec3], comment: &str) -> Vec<u8> {
    debug_assert_eq!(positions.len(), velocities.len());
    let n = positions.len().min(velocities.len());
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    for line in comment.lines().map(str::trim_end).filter(|l| !l.is_empty()) {
        header.push_str("comment ");
        header.push_str(line);
        header.push('\n');
    }
    header.push_str(&format!("element vertex {n}\n"));
    for p in ["x", "y", "z", "vx", "vy", "vz"] {
        header.push_str("property float ");
        header.push_str(p);
        header.push('\n');
    }
    header.push_str("end_header\n");

    let mut out = Vec::with_capacity(header.len() + n * PLY_BYTES_PER_PARTICLE);
    out.extend_from_slice(header.as_bytes());
    for (p, v) in positions.iter().zip(velocities) {
        for x in p.to_array().into_iter().chain(v.to_array()) {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    out
}

/// Writes a PLY point file atomically (see [`write_atomic`]): the whole file is built in memory,
/// then written under a temporary name and renamed over `path`.
pub fn write_ply(
    path: &Path,
    positions: &[Vec3],
    velocities: &[Vec3],
    comment: &str,
) -> Result<(), IoError> {
    if positions.len() != velocities.len() {
        return Err(IoError::LengthMismatch {
            path: path.to_owned(),
            positions: positions.len(),
            velocities: velocities.len(),
        });
    }
    write_atomic(path, &encode_ply(positions, velocities, comment))
}

/// Reads a PLY point file (see the module documentation for what is accepted).
pub fn read_ply(path: &Path) -> Result<PlyPoints, IoError> {
    let bytes = std::fs::read(path).map_err(|source| IoError::Read {
        path: path.to_owned(),
        source,
    })?;
    decode_ply(&bytes).map_err(|message| IoError::Ply {
        path: path.to_owned(),
        message,
    })
}

/// Parses PLY bytes; the error says what is wrong and where.
pub fn decode_ply(bytes: &[u8]) -> Result<PlyPoints, String> {
    let header = Header::parse(bytes)?;
    let body = &bytes[header.body_start..];
    let vertex_index = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or("the header declares no `vertex` element")?;
    let vertex = &header.elements[vertex_index];
    let wanted = Wanted::find(vertex)?;
    let (positions, velocities) = match header.format {
        Format::BinaryLittleEndian => {
            let mut r = BinaryReader { body, pos: 0 };
            for e in &header.elements[..vertex_index] {
                r.skip_element(e)?;
            }
            r.read_vertices(vertex, &wanted)?
        }
        Format::Ascii => {
            let mut r = AsciiReader {
                tokens: body
                    .split(u8::is_ascii_whitespace)
                    .filter(|t| !t.is_empty()),
                body_len: body.len(),
                read: 0,
            };
            for e in &header.elements[..vertex_index] {
                r.skip_element(e)?;
            }
            r.read_vertices(vertex, &wanted)?
        }
    };
    Ok(PlyPoints {
        positions,
        velocities,
        comments: header.comments,
    })
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Format {
    Ascii,
    BinaryLittleEndian,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: u64,
    properties: Vec<Property>,
}

impl Element {
    /// Fewest body bytes (binary) one item can take: lists may be empty but keep their count.
    fn min_item_bytes(&self) -> usize {
        self.properties
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => s.size(),
                Kind::List { count, .. } => count.size(),
            })
            .sum()
    }
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    comments: Vec<String>,
    body_start: usize,
}

impl Header {
    fn parse(bytes: &[u8]) -> Result<Self, String> {
        let mut pos = 0;
        let mut line_no = 0;
        let mut format = None;
        let mut elements: Vec<Element> = Vec::new();
        let mut comments = Vec::new();
        loop {
            let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
                return Err(if line_no == 0 && !bytes.starts_with(b"ply") {
                    "the file does not start with `ply`".into()
                } else {
                    "the header ends without an `end_header` line (truncated?)".into()
                });
            };
            let raw = &bytes[pos..pos + nl];
            pos += nl + 1;
            line_no += 1;
            let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
            let line = std::str::from_utf8(raw)
                .map_err(|_| format!("header line {line_no} is not text"))?;
            let bad = |what: &str| format!("header line {line_no} `{line}`: {what}");
            if line_no == 1 {
                if line != "ply" {
                    return Err("the file does not start with `ply`".into());
                }
                continue;
            }
            let mut words = line.split_ascii_whitespace();
            match words.next() {
                Some("end_header") => break,
                Some("comment") => {
                    let text = line
                        .trim_start_matches(|c: char| c.is_ascii_whitespace())
                        .strip_prefix("comment")
                        .unwrap_or_default();
                    comments.push(text.trim().to_owned());
                }
                Some("obj_info") | None => {}
                Some("format") => {
                    let f = match words.next() {
                        Some("ascii") => Format::Ascii,
                        Some("binary_little_endian") => Format::BinaryLittleEndian,
                        Some("binary_big_endian") => {
                            return Err(bad("binary_big_endian is not supported"));
                        }
                        _ => return Err(bad("unknown format")),
                    };
                    if !words.next().is_some_and(|v| v.starts_with('1')) {
                        return Err(bad("expected version 1.0"));
                    }
                    format = Some(f);
                }
                Some("element") => {
                    let (Some(name), Some(count), None) =
                        (words.next(), words.next(), words.next())
                    else {
                        return Err(bad("expected `element NAME COUNT`"));
                    };
                    let count = count
                        .parse::<u64>()
                        .map_err(|_| bad("the count is not a non-negative integer"))?;
                    elements.push(Element {
                        name: name.to_owned(),
                        count,
                        properties: Vec::new(),
                    });
                }
                Some("property") => {
                    let element = elements
                        .last_mut()
                        .ok_or_else(|| bad("property before any element"))?;
                    let ty = |w: Option<&str>| {
                        w.and_then(Scalar::parse)
                            .ok_or_else(|| bad("unknown property type"))
                    };
                    let (kind, name) = match words.next() {
                        Some("list") => {
                            let count = ty(words.next())?;
                            if count.is_float() {
                                return Err(bad("a list count must be an integer type"));
                            }
                            (
                                Kind::List {
                                    count,
                                    item: ty(words.next())?,
                                },
                                words.next(),
                            )
                        }
                        w => (Kind::Scalar(ty(w)?), words.next()),
                    };
                    let (Some(name), None) = (name, words.next()) else {
                        return Err(bad("expected `property TYPE NAME`"));
                    };
                    if element.properties.iter().any(|p| p.name == name) {
                        return Err(bad("duplicate property"));
                    }
                    element.properties.push(Property {
                        name: name.to_owned(),
                        kind,
                    });
                }
                Some(_) => return Err(bad("unknown header keyword")),
            }
        }
        let format = format.ok_or("the header has no `format` line")?;
        Ok(Self {
            format,
            elements,
            comments,
            body_start: pos,
        })
    }
}

/// Indices of the vertex properties the reader keeps.
struct Wanted {
    /// Property index of each of `x y z vx vy vz`; the velocities only where all three exist.
    slots: [Option<usize>; 6],
}

impl Wanted {
    fn find(vertex: &Element) -> Result<Self, String> {
        let mut slots = [None; 6];
        for (slot, name) in slots.iter_mut().zip(["x", "y", "z", "vx", "vy", "vz"]) {
            let Some(i) = vertex.properties.iter().position(|p| p.name == name) else {
                continue;
            };
            match vertex.properties[i].kind {
                Kind::Scalar(s) if s.is_float() => *slot = Some(i),
                _ => return Err(format!("vertex property `{name}` is not a float")),
            }
        }
        if slots[..3].iter().any(Option::is_none) {
            return Err("the vertex element lacks float properties x, y and z".into());
        }
        match slots[3..].iter().filter(|s| s.is_some()).count() {
            0 | 3 => {}
            _ => return Err("the vertex element has some but not all of vx, vy, vz".into()),
        }
        Ok(Self { slots })
    }

    fn has_velocity(&self) -> bool {
        self.slots[3].is_some()
    }

    /// Which output component property `i` feeds, if any.
    fn slot_of(&self, i: usize) -> Option<usize> {
        self.slots.iter().position(|&s| s == Some(i))
    }
}

/// Refuses a count whose items cannot fit in what is left of the file: the guard that keeps a
/// garbled header from turning into a huge allocation.
fn check_fits(e: &Element, min_item: usize, available: usize, unit: &str) -> Result<usize, String> {
    let need = usize::try_from(e.count)
        .ok()
        .and_then(|n| n.checked_mul(min_item).map(|b| (n, b)));
    match need {
        Some((n, need)) if need <= available => Ok(n),
        _ => Err(format!(
            "the header declares {} `{}` items ({} {unit} each at least) but only {available} {unit} follow (truncated?)",
            e.count, e.name, min_item
        )),
    }
}

struct BinaryReader<'a> {
    body: &'a [u8],
    pos: usize,
}

impl BinaryReader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.body.len());
        let end = end.ok_or_else(|| {
            format!(
                "unexpected end of data at body byte {} (truncated?)",
                self.pos
            )
        })?;
        let s = &self.body[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn scalar(&mut self, s: Scalar) -> Result<f64, String> {
        let b = self.take(s.size())?;
        // `take` returned exactly `s.size()` bytes, so the conversions below cannot fail; the
        // fallbacks only keep this free of panics.
        let a2 = |b: &[u8]| <[u8; 2]>::try_from(b).unwrap_or_default();
        let a4 = |b: &[u8]| <[u8; 4]>::try_from(b).unwrap_or_default();
        let a8 = |b: &[u8]| <[u8; 8]>::try_from(b).unwrap_or_default();
        Ok(match s {
            Scalar::I8 => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes(a2(b))),
            Scalar::U16 => f64::from(u16::from_le_bytes(a2(b))),
            Scalar::I32 => f64::from(i32::from_le_bytes(a4(b))),
            Scalar::U32 => f64::from(u32::from_le_bytes(a4(b))),
            Scalar::F32 => f64::from(f32::from_le_bytes(a4(b))),
            Scalar::F64 => f64::from_le_bytes(a8(b)),
        })
    }

    fn skip_property(&mut self, kind: Kind) -> Result<(), String> {
        match kind {
            Kind::Scalar(s) => {
                self.take(s.size())?;
            }
            Kind::List { count, item } => {
                let n = self.scalar(count)?;
                if n < 0.0 {
                    return Err(format!(
                        "negative list length {n} before body byte {}",
                        self.pos
                    ));
                }
                // `n` came from an integer of at most 32 bits; `take` bounds-checks the product.
                let bytes = (n as usize).saturating_mul(item.size());
                self.take(bytes)?;
            }
        }
        Ok(())
    }

    fn skip_element(&mut self, e: &Element) -> Result<(), String> {
        let min = e.min_item_bytes();
        if min == 0 {
            return Ok(());
        }
        let n = check_fits(e, min, self.body.len() - self.pos, "bytes")?;
        if e.properties
            .iter()
            .all(|p| matches!(p.kind, Kind::Scalar(_)))
        {
            self.take(n * min)?;
            return Ok(());
        }
        for _ in 0..n {
            for p in &e.properties {
                self.skip_property(p.kind)?;
            }
        }
        Ok(())
    }

    fn read_vertices(&mut self, e: &Element, w: &Wanted) -> Result<Points, String> {
        let n = check_fits(e, e.min_item_bytes(), self.body.len() - self.pos, "bytes")?;
        let mut out = PointsBuilder::new(n, w.has_velocity());
        let slots: Vec<Option<usize>> = (0..e.properties.len()).map(|i| w.slot_of(i)).collect();
        for _ in 0..n {
            let mut v = [0.0f32; 6];
            for (p, slot) in e.properties.iter().zip(&slots) {
                match (p.kind, slot) {
                    (Kind::Scalar(s), Some(k)) => v[*k] = self.scalar(s)? as f32,
                    (kind, _) => self.skip_property(kind)?,
                }
            }
            out.push(v);
        }
        Ok(out.finish())
    }
}

struct AsciiReader<'a, I: Iterator<Item = &'a [u8]>> {
    tokens: I,
    body_len: usize,
    read: usize,
}

impl<'a, I: Iterator<Item = &'a [u8]>> AsciiReader<'a, I> {
    fn token(&mut self) -> Result<&'a str, String> {
        let t = self
            .tokens
            .next()
            .ok_or_else(|| format!("the data ends after {} values (truncated?)", self.read))?;
        self.read += 1;
        std::str::from_utf8(t).map_err(|_| format!("value {} is not text", self.read))
    }

    fn number(&mut self) -> Result<f64, String> {
        let t = self.token()?;
        t.parse::<f64>()
            .map_err(|_| format!("value {} `{t}` is not a number", self.read))
    }

    fn skip_property(&mut self, kind: Kind) -> Result<(), String> {
        match kind {
            Kind::Scalar(_) => {
                self.token()?;
            }
            Kind::List { .. } => {
                let t = self.token()?;
                let n: u64 = t
                    .parse()
                    .map_err(|_| format!("value {} `{t}` is not a list length", self.read))?;
                // Each item needs a token: the loop ends at the end of the data at the latest.
                for _ in 0..n {
                    self.token()?;
                }
            }
        }
        Ok(())
    }

    /// Every value takes at least one character and one separator.
    fn available(&self) -> usize {
        self.body_len.div_ceil(2)
    }

    fn skip_element(&mut self, e: &Element) -> Result<(), String> {
        if e.properties.is_empty() {
            return Ok(());
        }
        let n = check_fits(e, e.properties.len(), self.available(), "values")?;
        for _ in 0..n {
            for p in &e.properties {
                self.skip_property(p.kind)?;
            }
        }
        Ok(())
    }

    fn read_vertices(&mut self, e: &Element, w: &Wanted) -> Result<Points, String> {
        let n = check_fits(e, e.properties.len(), self.available(), "values")?;
        let mut out = PointsBuilder::new(n, w.has_velocity());
        let slots: Vec<Option<usize>> = (0..e.properties.len()).map(|i| w.slot_of(i)).collect();
        for _ in 0..n {
            let mut v = [0.0f32; 6];
            for (p, slot) in e.properties.iter().zip(&slots) {
                match slot {
                    Some(k) => v[*k] = self.number()? as f32,
                    None => self.skip_property(p.kind)?,
                }
            }
            out.push(v);
        }
        Ok(out.finish())
    }
}

type Points = (Vec<Vec3>, Option<Vec<Vec3>>);

struct PointsBuilder {
    positions: Vec<Vec3>,
    velocities: Option<Vec<Vec3>>,
}

impl PointsBuilder {
    /// `n` has been checked against the file length by [`check_fits`].
    fn new(n: usize, velocity: bool) -> Self {
        Self {
            positions: Vec::with_capacity(n),
            velocities: velocity.then(|| Vec::with_capacity(n)),
        }
    }

    fn push(&mut self, v: [f32; 6]) {
        self.positions.push(Vec3::new(v[0], v[1], v[2]));
        if let Some(vel) = &mut self.velocities {
            vel.push(Vec3::new(v[3], v[4], v[5]));
        }
    }

    fn finish(self) -> Points {
        (self.positions, self.velocities)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_dir::TestDir;

    fn sample(n: usize) -> (Vec<Vec3>, Vec<Vec3>) {
        let p = (0..n)
            .map(|i| Vec3::new(i as f32 * 0.5, -1.25, 1e-7 * i as f32))
            .collect();
        let v = (0..n)
            .map(|i| Vec3::new(0.0, -(i as f32), f32::MAX))
            .collect();
        (p, v)
    }

    #[test]
    fn round_trip_through_a_file() {
        let dir = TestDir::new("ply-round-trip");
        for n in [0, 1, 1000] {
            let (p, v) = sample(n);
            let path = dir.path().join(format!("f{n}.ply"));
            write_ply(&path, &p, &v, "surge test\nsecond line").expect("write");
            let bytes = std::fs::read(&path).expect("read");
            assert!(bytes.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
            let header_len = bytes.len() - n * PLY_BYTES_PER_PARTICLE;
            assert!(bytes[..header_len].ends_with(
                b"property float x\nproperty float y\nproperty float z\n\
                  property float vx\nproperty float vy\nproperty float vz\nend_header\n"
            ));
            let r = read_ply(&path).expect("read back");
            assert_eq!(r.positions, p);
            assert_eq!(r.velocities, Some(v));
            assert_eq!(r.comments, ["surge test", "second line"]);
        }
    }

    #[test]
    fn mismatched_lengths_are_refused() {
        let dir = TestDir::new("ply-mismatch");
        let path = dir.path().join("m.ply");
        let e = write_ply(&path, &[Vec3::ZERO], &[], "").expect_err("mismatch");
        assert!(matches!(e, IoError::LengthMismatch { .. }), "{e}");
        assert!(!path.exists());
    }

    #[test]
    fn every_truncation_is_an_error() {
        let (p, v) = sample(3);
        let bytes = encode_ply(&p, &v, "c");
        for len in 0..bytes.len() {
            assert!(decode_ply(&bytes[..len]).is_err(), "prefix of {len} bytes");
        }
        assert!(decode_ply(&bytes).is_ok());
    }

    #[test]
    fn truncated_file_error_names_the_path() {
        let dir = TestDir::new("ply-truncated");
        let path = dir.path().join("cut.ply");
        let (p, v) = sample(10);
        let bytes = encode_ply(&p, &v, "");
        std::fs::write(&path, &bytes[..bytes.len() - 5]).expect("write");
        let e = read_ply(&path).expect_err("truncated");
        let msg = e.to_string();
        assert!(
            msg.contains("cut.ply") && msg.contains("truncated"),
            "{msg}"
        );
    }

    #[test]
    fn huge_header_count_is_an_error_not_an_allocation() {
        for count in [u64::MAX, 1 << 40, 11] {
            let (p, v) = sample(10);
            let mut bytes = encode_ply(&p, &v, "");
            let at = bytes
                .windows(17)
                .position(|w| w == b"element vertex 10")
                .expect("count line");
            let patched = format!("element vertex {count}");
            bytes.splice(at..at + 17, patched.bytes());
            let e = decode_ply(&bytes).expect_err("count beyond the data");
            assert!(e.contains("only"), "{e}");
        }
    }

    #[test]
    fn corrupted_bytes_never_panic() {
        let (p, v) = sample(4);
        let good = encode_ply(&p, &v, "c");
        let ascii = b"ply\nformat ascii 1.0\nelement e 2\nproperty list uchar int l\n\
                      element vertex 2\nproperty float x\nproperty float y\nproperty float z\n\
                      end_header\n1 5 0\n1 2 3\n4 5 6\n"
            .to_vec();
        for original in [good, ascii] {
            for i in 0..original.len() {
                for b in [0u8, b'\n', b' ', b'9', b'-', 0xff, original[i] ^ 1] {
                    let mut bytes = original.clone();
                    bytes[i] = b;
                    // Any outcome but a panic is fine; a successful read must be consistent.
                    if let Ok(r) = decode_ply(&bytes)
                        && let Some(v) = &r.velocities
                    {
                        assert_eq!(v.len(), r.positions.len());
                    }
                }
            }
        }
    }

    #[test]
    fn ascii_and_extra_properties_are_read() {
        let text = "ply\nformat ascii 1.0\ncomment made by hand\nelement face 1\n\
                    property list uchar int vertex_indices\nelement vertex 2\nproperty float x\n\
                    property uchar red\nproperty float y\nproperty float z\nend_header\n\
                    3 0 1 2\n1.5 255 2 3\n-1 0 nan 4e2\n";
        let r = decode_ply(text.as_bytes()).expect("ascii");
        assert_eq!(r.positions.len(), 2);
        assert_eq!(r.positions[0], Vec3::new(1.5, 2.0, 3.0));
        assert!(r.positions[1].y.is_nan());
        assert_eq!(r.velocities, None);
        assert_eq!(r.comments, ["made by hand"]);
    }

    #[test]
    fn binary_with_a_list_element_before_the_vertices() {
        let mut bytes = b"ply\r\nformat binary_little_endian 1.0\r\nelement edge 1\r\n\
            property list uchar uint ids\r\nelement vertex 1\r\nproperty double x\r\n\
            property double y\r\nproperty double z\r\nend_header\r\n"
            .to_vec();
        bytes.push(2);
        bytes.extend_from_slice(&7u32.to_le_bytes());
        bytes.extend_from_slice(&8u32.to_le_bytes());
        for x in [1.0f64, 2.0, 3.0] {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        let r = decode_ply(&bytes).expect("binary with list");
        assert_eq!(r.positions, [Vec3::new(1.0, 2.0, 3.0)]);
        // A list length running past the end of the file is an error.
        let at = bytes.len() - 24 - 9;
        bytes[at] = 255;
        assert!(decode_ply(&bytes).is_err());
    }

    #[test]
    fn garbled_headers_are_errors() {
        let cases: &[&[u8]] = &[
            b"",
            b"plx\n",
            b"ply\nformat binary_big_endian 1.0\nend_header\n",
            b"ply\nformat ascii 1.0\nelement vertex -1\nend_header\n",
            b"ply\nformat ascii 1.0\nproperty float x\nend_header\n",
            b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nend_header\n",
            b"ply\nformat ascii 1.0\nelement vertex 0\nproperty int x\nproperty int y\nproperty int z\nend_header\n",
            b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nproperty float vx\nend_header\n",
            b"ply\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 zz\n",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2\n",
            b"ply\nformat ascii 1.0\nbogus\nend_header\n",
            b"ply\nformat ascii 1.0\nelement vertex 0\nproperty list float int x\nend_header\n",
            b"ply\nformat ascii 1.0\n\xff\nend_header\n",
        ];
        for c in cases {
            assert!(
                decode_ply(c).is_err(),
                "accepted {:?}",
                String::from_utf8_lossy(c)
            );
        }
    }
}
