//! The `[[emitter]]` and `[[sink]]` tables of a scene file and their conversion into
//! [`Emitter`] and [`Sink`], with the keys each `shape` takes checked here (the scene model cannot
//! hold a box's key on a sphere).

use std::collections::HashMap;
use std::ops::Range;

use serde::Deserialize;

use super::{S, take};
use crate::emitter::{Emitter, Region, Sink};
use crate::scene::Problem;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEmitter {
    shape: Option<S<RawShape>>,
    min: Option<S<[f64; 3]>>,
    max: Option<S<[f64; 3]>>,
    center: Option<S<[f64; 3]>>,
    radius: Option<S<f64>>,
    velocity: S<[f64; 3]>,
    start: Option<S<f64>>,
    stop: Option<S<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSink {
    shape: Option<S<RawShape>>,
    min: Option<S<[f64; 3]>>,
    max: Option<S<[f64; 3]>>,
    center: Option<S<[f64; 3]>>,
    radius: Option<S<f64>>,
    start: Option<S<f64>>,
    stop: Option<S<f64>>,
}

/// The region keys of either table (serde's `flatten` would lose the spans).
struct RawRegion {
    shape: Option<S<RawShape>>,
    min: Option<S<[f64; 3]>>,
    max: Option<S<[f64; 3]>>,
    center: Option<S<[f64; 3]>>,
    radius: Option<S<f64>>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum RawShape {
    Box,
    Sphere,
}

type Spans = HashMap<String, Range<usize>>;

/// Converts the tables, recording the span of every key and pushing a problem for each key that
/// the table's shape lacks or does not take.
pub(super) fn convert(
    emitters: Vec<S<RawEmitter>>,
    sinks: Vec<S<RawSink>>,
    spans: &mut Spans,
    problems: &mut Vec<Problem>,
) -> (Vec<Emitter>, Vec<Sink>) {
    let emitter = emitters
        .into_iter()
        .enumerate()
        .map(|(n, e)| {
            let t = format!("emitter[{n}]");
            let e = take(spans, &t, e);
            Emitter {
                region: region(
                    &t,
                    RawRegion {
                        shape: e.shape,
                        min: e.min,
                        max: e.max,
                        center: e.center,
                        radius: e.radius,
                    },
                    spans,
                    problems,
                ),
                velocity: take(spans, &format!("{t}.velocity"), e.velocity),
                start: e
                    .start
                    .map_or(0.0, |v| take(spans, &format!("{t}.start"), v)),
                stop: e.stop.map(|v| take(spans, &format!("{t}.stop"), v)),
            }
        })
        .collect();
    let sink = sinks
        .into_iter()
        .enumerate()
        .map(|(n, s)| {
            let t = format!("sink[{n}]");
            let s = take(spans, &t, s);
            Sink {
                region: region(
                    &t,
                    RawRegion {
                        shape: s.shape,
                        min: s.min,
                        max: s.max,
                        center: s.center,
                        radius: s.radius,
                    },
                    spans,
                    problems,
                ),
                start: s
                    .start
                    .map_or(0.0, |v| take(spans, &format!("{t}.start"), v)),
                stop: s.stop.map(|v| take(spans, &format!("{t}.stop"), v)),
            }
        })
        .collect();
    (emitter, sink)
}

fn region(table: &str, r: RawRegion, spans: &mut Spans, problems: &mut Vec<Problem>) -> Region {
    let key = |k: &str| format!("{table}.{k}");
    let shape = r
        .shape
        .map_or(RawShape::Box, |s| take(spans, &key("shape"), s));
    let (name, needs, foreign) = match shape {
        RawShape::Box => ("box", ["min", "max"], ["center", "radius"]),
        RawShape::Sphere => ("sphere", ["center", "radius"], ["min", "max"]),
    };
    let present = |k: &str| match k {
        "min" => r.min.is_some(),
        "max" => r.max.is_some(),
        "center" => r.center.is_some(),
        _ => r.radius.is_some(),
    };
    for k in foreign {
        if present(k) {
            problems.push(Problem::new(
                key(k),
                format!(
                    "`{k}` belongs to shape = \"{}\", but this region is a {name} (shape = \"{name}\"{})",
                    if name == "box" { "sphere" } else { "box" },
                    if name == "box" { ", the default" } else { "" }
                ),
            ));
        }
    }
    for k in needs {
        if !present(k) {
            problems.push(Problem::new(
                key(k),
                format!("missing: a {name} needs `{}` and `{}`", needs[0], needs[1]),
            ));
        }
    }
    let mut v3 = |k: &str, v: Option<S<[f64; 3]>>| v.map_or([0.0; 3], |v| take(spans, &key(k), v));
    let (min, max, center) = (v3("min", r.min), v3("max", r.max), v3("center", r.center));
    let radius = r.radius.map_or(0.0, |v| take(spans, &key("radius"), v));
    match shape {
        RawShape::Box => Region::Box { min, max },
        RawShape::Sphere => Region::Sphere { center, radius },
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::emitter::Region;
    use crate::scene_file::{SceneError, SceneFileError, parse_scene};

    const DOMAIN: &str = "[domain]\nsize = [1.0, 0.5, 0.25]\ncell_size = 0.125\n";

    fn errors(text: &str) -> Vec<SceneError> {
        match parse_scene(text, Path::new("t.toml"), None) {
            Err(SceneFileError::Invalid { problems, .. }) => problems,
            other => panic!("expected problems, got {other:?}"),
        }
    }

    #[test]
    fn emitters_and_sinks_parse() {
        let text = format!(
            "{DOMAIN}[solver]\nmax_particles = 5000\n[[emitter]]\nmin = [0.0, 0.25, 0.0]\nmax = [0.25, 0.5, 0.25]\nvelocity = [1.0, 0.0, 0.0]\nstop = 2.0\n\
             [[emitter]]\nshape = \"sphere\"\ncenter = [0.5, 0.25, 0.125]\nradius = 0.1\nvelocity = [0.0, -1.0, 0.0]\nstart = 0.5\n\
             [[sink]]\nshape = \"box\"\nmin = [0.75, 0.0, 0.0]\nmax = [1.0, 0.125, 0.25]\n"
        );
        let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
        assert!(s.fluid.is_empty());
        assert_eq!(s.solver.max_particles, Some(5000));
        assert_eq!(s.max_particles(), 5000);
        assert_eq!(s.emitter.len(), 2);
        assert_eq!((s.emitter[0].start, s.emitter[0].stop), (0.0, Some(2.0)));
        assert_eq!(
            s.emitter[1].region,
            Region::Sphere {
                center: [0.5, 0.25, 0.125],
                radius: 0.1
            }
        );
        assert_eq!((s.emitter[1].start, s.emitter[1].stop), (0.5, None));
        assert_eq!(s.sink.len(), 1);
        assert_eq!(s.sink[0].stop, None);
    }

    #[test]
    fn default_capacity_covers_the_emitters() {
        let text = format!(
            "{DOMAIN}[time]\nfps = 10\nframes = 20\n[[emitter]]\nmin = [0.0, 0.25, 0.0]\nmax = [0.25, 0.5, 0.25]\nvelocity = [1.0, 0.0, 0.0]\n"
        );
        let s = parse_scene(&text, Path::new("t.toml"), None).expect("valid");
        // Q = 0.25² m² × 1 m/s for 2 s at 8 / 0.125³ m⁻³ = 512 particles, plus the margin.
        assert!(s.max_particles() > 512, "{}", s.max_particles());
    }

    #[test]
    fn emitter_outside_the_domain_names_key_and_line() {
        let text = format!(
            "{DOMAIN}[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.5, 0.25, 0.25]\n[[emitter]]\nmin = [0.0, 0.25, 0.0]\nmax = [0.25, 0.75, 0.25]\nvelocity = [1.0, 0.0, 0.0]\n"
        );
        let e = errors(&text);
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!(e[0].key, "emitter[0].max");
        assert_eq!(e[0].line, Some(9));
        assert!(e[0].message.contains("outside the domain"), "{e:?}");
    }

    #[test]
    fn shape_keys_are_checked() {
        let text = format!(
            "{DOMAIN}[[emitter]]\nmin = [0.0, 0.25, 0.0]\nradius = 0.1\nvelocity = [1.0, 0.0, 0.0]\n"
        );
        let keys: Vec<_> = errors(&text).into_iter().map(|e| (e.key, e.line)).collect();
        assert_eq!(
            keys,
            [
                ("emitter[0].max".to_owned(), Some(4)), // the table: the key is missing
                ("emitter[0].radius".to_owned(), Some(6)),
            ]
        );
        let text = format!(
            "{DOMAIN}[[sink]]\nshape = \"sphere\"\ncenter = [0.9, 0.25, 0.1]\nradius = 0.2\n[[emitter]]\nshape = \"sphere\"\ncenter = [0.5, 0.25, 0.125]\nradius = 0.1\nvelocity = [0.0, 0.0, 0.0]\nstart = 1.0\nstop = 0.5\n"
        );
        let keys: Vec<_> = errors(&text).into_iter().map(|e| e.key).collect();
        assert_eq!(
            keys,
            ["sink[0].radius", "emitter[0].velocity", "emitter[0].stop"]
        );
    }

    #[test]
    fn unknown_emitter_keys_are_errors() {
        let text = format!(
            "{DOMAIN}[[emitter]]\nmin = [0.0, 0.25, 0.0]\nmax = [0.25, 0.5, 0.25]\nspeed = 1.0\nvelocity = [1.0, 0.0, 0.0]\n"
        );
        let e = errors(&text);
        assert_eq!(e[0].line, Some(7), "{e:?}");
        assert!(e[0].message.contains("speed"), "{e:?}");
    }
}
