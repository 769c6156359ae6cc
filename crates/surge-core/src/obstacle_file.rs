//! The `[[obstacle]]` tables of a scene file (and their `[[obstacle.keyframe]]` lists): spanned raw
//! structs, their conversion into [`Obstacle`]s, and the loading of mesh OBJ files relative to the
//! scene file. Problems found here (a key that does not fit the shape, a missing or invalid OBJ)
//! are keyed like [`Scene::validate`](crate::Scene::validate)'s (`obstacle[0].file`).

use std::collections::HashMap;
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

use serde::Deserialize;
use toml::Spanned;

use crate::obstacle::{Axis, Keyframe, MeshShape, Obstacle, ObstacleShape};
use crate::scene::Problem;
use crate::scene_file::take;

type S<T> = Spanned<T>;

/// One `[[obstacle]]` table as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawObstacle {
    shape: S<RawShape>,
    center: Option<S<[f64; 3]>>,
    rotation: Option<S<[f64; 3]>>,
    size: Option<S<[f64; 3]>>,
    radius: Option<S<f64>>,
    height: Option<S<f64>>,
    axis: Option<S<RawAxis>>,
    file: Option<S<String>>,
    scale: Option<S<f64>>,
    #[serde(default)]
    keyframe: Vec<S<RawKeyframe>>,
}

/// One `[[obstacle.keyframe]]` table as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKeyframe {
    time: S<f64>,
    position: Option<S<[f64; 3]>>,
    rotation: Option<S<[f64; 3]>>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum RawShape {
    Box,
    Sphere,
    Cylinder,
    Mesh,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum RawAxis {
    X,
    Y,
    Z,
}

/// Converts the raw tables, recording spans; OBJ paths resolve against `base` (the scene file's
/// directory). Returns the obstacles and the problems found on the way (their obstacles hold
/// placeholders that validate, so each problem is reported once).
pub(crate) fn convert(
    raw: Vec<S<RawObstacle>>,
    spans: &mut HashMap<String, Range<usize>>,
    base: &Path,
) -> (Vec<Obstacle>, Vec<Problem>) {
    let mut problems = Vec::new();
    let obstacles = raw
        .into_iter()
        .enumerate()
        .map(|(n, o)| {
            let at = |k: &str| format!("obstacle[{n}].{k}");
            let o = take(spans, &format!("obstacle[{n}]"), o);
            let shape = take(spans, &at("shape"), o.shape);
            let name = match shape {
                RawShape::Box => "box",
                RawShape::Sphere => "sphere",
                RawShape::Cylinder => "cylinder",
                RawShape::Mesh => "mesh",
            };
            // Keys that belong to other shapes are errors, not silently ignored.
            let allowed: &[&str] = match shape {
                RawShape::Box => &["size"],
                RawShape::Sphere => &["radius"],
                RawShape::Cylinder => &["radius", "height", "axis"],
                RawShape::Mesh => &["file", "scale"],
            };
            let present = [
                ("size", o.size.as_ref().map(|v| v.span())),
                ("radius", o.radius.as_ref().map(|v| v.span())),
                ("height", o.height.as_ref().map(|v| v.span())),
                ("axis", o.axis.as_ref().map(|v| v.span())),
                ("file", o.file.as_ref().map(|v| v.span())),
                ("scale", o.scale.as_ref().map(|v| v.span())),
            ];
            for (key, span) in present {
                if let Some(span) = span
                    && !allowed.contains(&key)
                {
                    spans.insert(at(key), span);
                    problems.push(Problem::new(
                        at(key),
                        format!(
                            "`{key}` does not apply to a {name} obstacle (its keys: shape, center, rotation, {}, keyframe)",
                            allowed.join(", ")
                        ),
                    ));
                }
            }
            let needs: Vec<(&str, bool)> = match shape {
                RawShape::Box => vec![("size", o.size.is_some())],
                RawShape::Sphere => vec![("radius", o.radius.is_some())],
                RawShape::Cylinder => vec![
                    ("radius", o.radius.is_some()),
                    ("height", o.height.is_some()),
                ],
                RawShape::Mesh => vec![("file", o.file.is_some())],
            };
            for (key, have) in needs {
                if !have {
                    problems.push(Problem::new(
                        format!("obstacle[{n}]"),
                        format!("a {name} obstacle needs `{key}`"),
                    ));
                }
            }
            let geometry = match shape {
                RawShape::Box => {
                    ObstacleShape::Box {
                        size: o.size.map_or([1.0; 3], |v| take(spans, &at("size"), v)),
                    }
                }
                RawShape::Sphere => {
                    ObstacleShape::Sphere {
                        radius: o.radius.map_or(1.0, |v| take(spans, &at("radius"), v)),
                    }
                }
                RawShape::Cylinder => {
                    ObstacleShape::Cylinder {
                        radius: o.radius.map_or(1.0, |v| take(spans, &at("radius"), v)),
                        height: o.height.map_or(1.0, |v| take(spans, &at("height"), v)),
                        axis: o.axis.map_or(Axis::Y, |v| match take(spans, &at("axis"), v) {
                            RawAxis::X => Axis::X,
                            RawAxis::Y => Axis::Y,
                            RawAxis::Z => Axis::Z,
                        }),
                    }
                }
                RawShape::Mesh => {
                    let scale = o.scale.map_or(1.0, |v| take(spans, &at("scale"), v));
                    let file = o.file.map(|v| take(spans, &at("file"), v));
                    let path = base.join(file.as_deref().unwrap_or(""));
                    let triangles = match &file {
                        Some(_) => match load_obj(&path) {
                            Ok(t) => t,
                            Err(message) => {
                                problems.push(Problem::new(at("file"), message));
                                placeholder_triangle()
                            }
                        },
                        None => placeholder_triangle(),
                    };
                    ObstacleShape::Mesh(MeshShape {
                        file: path,
                        scale,
                        triangles: Arc::new(triangles),
                    })
                }
            };
            let center = o.center.map_or([0.0; 3], |v| take(spans, &at("center"), v));
            let rotation = o.rotation.map_or([0.0; 3], |v| take(spans, &at("rotation"), v));
            let keyframes = o
                .keyframe
                .into_iter()
                .enumerate()
                .map(|(m, k)| {
                    let kk = |s: &str| format!("obstacle[{n}].keyframe[{m}].{s}");
                    let k = take(spans, &format!("obstacle[{n}].keyframe[{m}]"), k);
                    Keyframe {
                        time: take(spans, &kk("time"), k.time),
                        position: k.position.map_or(center, |v| take(spans, &kk("position"), v)),
                        rotation: k
                            .rotation
                            .map_or(rotation, |v| take(spans, &kk("rotation"), v)),
                    }
                })
                .collect();
            Obstacle {
                shape: geometry,
                center,
                rotation,
                keyframes,
            }
        })
        .collect();
    (obstacles, problems)
}

/// Stands in for a mesh whose file could not be used, so that only the file's problem is reported.
fn placeholder_triangle() -> Vec<[[f64; 3]; 3]> {
    vec![[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]]
}

/// Reads and parses an OBJ file, or says why not (naming the file and, for a parse error, its line).
fn load_obj(path: &Path) -> Result<Vec<[[f64; 3]; 3]>, String> {
    // Hostile input: a device (`/dev/zero`) or a huge file must not be read without bound.
    const MAX_OBJ_BYTES: u64 = 1 << 30;
    let meta = std::fs::metadata(path)
        .map_err(|e| format!("cannot read OBJ file {}: {e}", path.display()))?;
    if !meta.is_file() || meta.len() > MAX_OBJ_BYTES {
        return Err(format!(
            "OBJ file {} is not a regular file of at most 1 GiB",
            path.display()
        ));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read OBJ file {}: {e}", path.display()))?;
    let triangles = crate::obj::parse_obj(&text).map_err(|e| {
        format!(
            "{}:{}: not a valid OBJ file: {}",
            path.display(),
            e.line,
            e.message
        )
    })?;
    // A file cut short still parses when it ends at a line break: its surface is then open.
    if let Some(open) = crate::obj::open_edges(&triangles) {
        return Err(format!(
            "{}: the mesh is not closed ({open} edges border an odd number of faces; a truncated \
             file?): a mesh obstacle needs a closed triangle mesh",
            path.display()
        ));
    }
    Ok(triangles)
}

/// Problems of the obstacles, keyed `obstacle[n].key` (called by `Scene::validate`).
pub(crate) fn validate(obstacles: &[Obstacle], p: &mut Vec<Problem>) {
    for (n, o) in obstacles.iter().enumerate() {
        let at = |k: &str| format!("obstacle[{n}].{k}");
        let finite3 = |p: &mut Vec<Problem>, key: String, x: [f64; 3]| {
            let ok = x.iter().all(|v| v.is_finite());
            if !ok {
                p.push(Problem::new(
                    key,
                    format!("must hold finite numbers, got {x:?}"),
                ));
            }
            ok
        };
        let positive = |p: &mut Vec<Problem>, key: String, x: f64| {
            if !(x.is_finite() && x > 0.0) {
                p.push(Problem::new(
                    key,
                    format!("must be a positive number, got {x}"),
                ));
            }
        };
        finite3(p, at("center"), o.center);
        finite3(p, at("rotation"), o.rotation);
        match &o.shape {
            ObstacleShape::Box { size } => {
                if finite3(p, at("size"), *size) && size.iter().any(|&s| s <= 0.0) {
                    p.push(Problem::new(
                        at("size"),
                        format!("must be positive on every axis, got {size:?}"),
                    ));
                }
            }
            ObstacleShape::Sphere { radius } => positive(p, at("radius"), *radius),
            ObstacleShape::Cylinder { radius, height, .. } => {
                positive(p, at("radius"), *radius);
                positive(p, at("height"), *height);
            }
            ObstacleShape::Mesh(m) => {
                positive(p, at("scale"), m.scale);
                if m.triangles.is_empty() {
                    p.push(Problem::new(at("file"), "the mesh has no triangles"));
                }
            }
        }
        let mut prev: Option<f64> = None;
        for (m, k) in o.keyframes.iter().enumerate() {
            let kk = |s: &str| format!("obstacle[{n}].keyframe[{m}].{s}");
            if !k.time.is_finite() {
                p.push(Problem::new(
                    kk("time"),
                    format!("must be a finite number, got {}", k.time),
                ));
            } else if let Some(t) = prev
                && k.time <= t
            {
                p.push(Problem::new(
                    kk("time"),
                    format!(
                        "keyframes must be in strictly increasing time order: {} does not follow {t}",
                        k.time
                    ),
                ));
            }
            if k.time.is_finite() {
                prev = Some(k.time);
            }
            finite3(p, kk("position"), k.position);
            finite3(p, kk("rotation"), k.rotation);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::obstacle::ObstacleShape;
    use crate::scene_file::{SceneError, SceneFileError, parse_scene};

    const BASE: &str = "[domain]\nsize = [1.0, 0.5, 0.25]\ncell_size = 0.125\n[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.5, 0.25, 0.25]\n";

    fn errors(text: &str, path: &Path) -> Vec<SceneError> {
        match parse_scene(text, path, None) {
            Err(SceneFileError::Invalid { problems, .. }) => problems,
            other => panic!("expected problems, got {other:?}"),
        }
    }

    #[test]
    fn obstacles_and_keyframes_parse() {
        let text = format!(
            "{BASE}[[obstacle]]\nshape = \"cylinder\"\ncenter = [0.5, 0.1, 0.1]\nradius = 0.05\nheight = 0.2\naxis = \"z\"\n\
             [[obstacle.keyframe]]\ntime = 0.0\n[[obstacle.keyframe]]\ntime = 1.0\nposition = [0.7, 0.1, 0.1]\nrotation = [0.0, 0.0, 45.0]\n\
             [[obstacle]]\nshape = \"mesh\"\nfile = \"../../tests/data/cube.obj\"\nscale = 0.1\ncenter = [0.2, 0.2, 0.1]\n"
        );
        // Tests run in the crate's directory; the OBJ path is relative to the scene's (here `.`).
        let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
        assert_eq!(s.obstacles.len(), 2);
        let o = &s.obstacles[0];
        assert_eq!(o.keyframes.len(), 2);
        // A keyframe without `position` holds the obstacle's `center`.
        assert_eq!(o.keyframes[0].position, [0.5, 0.1, 0.1]);
        assert_eq!(o.keyframes[1].rotation, [0.0, 0.0, 45.0]);
        match &s.obstacles[1].shape {
            ObstacleShape::Mesh(m) => assert_eq!(m.triangles.len(), 12),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn obstacle_problems_carry_key_and_line() {
        let kf = format!(
            "{BASE}[[obstacle]]\nshape = \"box\"\nsize = [0.1, 0.1, 0.1]\n\
             [[obstacle.keyframe]]\ntime = 0.5\n[[obstacle.keyframe]]\ntime = 0.25\n"
        );
        let e = errors(&kf, Path::new("t.toml"));
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!(e[0].key, "obstacle[0].keyframe[1].time");
        assert_eq!(e[0].line, Some(13));

        let wrong = format!(
            "{BASE}[[obstacle]]\nshape = \"sphere\"\nradius = 0.1\nsize = [1.0, 1.0, 1.0]\n"
        );
        let e = errors(&wrong, Path::new("t.toml"));
        assert_eq!(e[0].key, "obstacle[0].size", "{e:?}");
        assert_eq!(e[0].line, Some(10));

        let missing = format!("{BASE}[[obstacle]]\nshape = \"mesh\"\nfile = \"no/such.obj\"\n");
        let e = errors(&missing, Path::new("t.toml"));
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!(e[0].key, "obstacle[0].file");
        assert_eq!(e[0].line, Some(9));
        assert!(e[0].message.contains("no/such.obj"), "{e:?}");

        let neg = format!("{BASE}[[obstacle]]\nshape = \"sphere\"\nradius = -0.1\n");
        assert_eq!(
            errors(&neg, Path::new("t.toml"))[0].key,
            "obstacle[0].radius"
        );
        let none = format!("{BASE}[[obstacle]]\nshape = \"box\"\n");
        let e = errors(&none, Path::new("t.toml"));
        assert_eq!(
            (e[0].key.as_str(), e[0].line),
            ("obstacle[0]", Some(7)),
            "{e:?}"
        );
    }
}
