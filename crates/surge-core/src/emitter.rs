//! Emitters and sinks: regions of the domain that add liquid at a set velocity (`[[emitter]]`) or
//! remove it (`[[sink]]`), and the particle capacity `solver.max_particles` that bounds them.
//!
//! # The emission rate
//! An emitter is a window onto an infinite block of liquid that moves at the emitter's velocity
//! **v**: the block carries a jittered lattice of `particles_per_cell` points per cell volume Δx³
//! (the seeding pattern), and every lattice point that *enters* the region during the emitter's
//! active window `(start, stop]` becomes a particle, at its position and with velocity **v**.
//! The volume of liquid entering a convex region per second is its cross-section normal to
//! **v** times the speed,
//!
//! > Q = A⊥·|**v**|, m³/s,
//!
//! with A⊥ the area of the region's shadow on the plane normal to **v**: for a box of edges
//! (Lx, Ly, Lz), A⊥·|**v**| = Ly·Lz·|vx| + Lx·Lz·|vy| + Lx·Ly·|vz|; for a sphere of radius r,
//! A⊥ = πr². Over an active time T the emitter adds Q·T·ppc/Δx³ particles, up to the lattice
//! rounding at the edges of the swept volume. Points already inside the region when the emitter
//! starts are not emitted (no initial burst), so the count depends on time only, never on the flow.

use crate::Scene;
use crate::scene::{Problem, finite, finite3};

/// A region of the domain, world metres.
#[derive(Clone, Debug, PartialEq)]
pub enum Region {
    /// The axis-aligned box `[min, max)`.
    Box {
        /// Lower corner.
        min: [f64; 3],
        /// Upper corner.
        max: [f64; 3],
    },
    /// The ball `|x − center| < radius`.
    Sphere {
        /// Centre.
        center: [f64; 3],
        /// Radius, metres.
        radius: f64,
    },
}

impl Region {
    /// Whether `x` (world metres) lies inside: `min ≤ x < max` for a box, `|x − c| < r` for a sphere.
    pub fn contains(&self, x: [f64; 3]) -> bool {
        match self {
            Region::Box { min, max } => (0..3).all(|a| x[a] >= min[a] && x[a] < max[a]),
            Region::Sphere { center, radius } => dist2(x, *center) < radius * radius,
        }
    }

    /// The bounding box `(min, max)`.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        match self {
            Region::Box { min, max } => (*min, *max),
            Region::Sphere { center, radius } => {
                (center.map(|c| c - radius), center.map(|c| c + radius))
            }
        }
    }

    /// Volume, m³.
    pub fn volume(&self) -> f64 {
        match self {
            Region::Box { min, max } => (0..3).map(|a| (max[a] - min[a]).max(0.0)).product(),
            Region::Sphere { radius, .. } => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
        }
    }

    /// Volume swept per second by the region's shadow when liquid crosses it at `velocity` (m/s):
    /// the cross-section normal to the velocity times the speed, m³/s (see the module docs).
    pub fn flux(&self, velocity: [f64; 3]) -> f64 {
        match self {
            Region::Box { min, max } => {
                let l: [f64; 3] = std::array::from_fn(|a| (max[a] - min[a]).max(0.0));
                l[1] * l[2] * velocity[0].abs()
                    + l[0] * l[2] * velocity[1].abs()
                    + l[0] * l[1] * velocity[2].abs()
            }
            Region::Sphere { radius, .. } => {
                std::f64::consts::PI * radius * radius * dot(velocity, velocity).sqrt()
            }
        }
    }

    /// The region grown by `d` metres on every side (a box by `d` per face; a sphere by `d` in
    /// radius).
    pub fn grown(&self, d: f64) -> Region {
        match self {
            Region::Box { min, max } => Region::Box {
                min: min.map(|m| m - d),
                max: max.map(|m| m + d),
            },
            Region::Sphere { center, radius } => Region::Sphere {
                center: *center,
                radius: radius + d,
            },
        }
    }

    /// When the point `q + velocity·τ` enters the region: the smallest τ (seconds, any sign) of the
    /// interval during which it is inside, or `None` when the line misses the region. A convex
    /// region is entered at most once along a line.
    pub fn entry_time(&self, q: [f64; 3], velocity: [f64; 3]) -> Option<f64> {
        match self {
            Region::Box { min, max } => {
                let (mut t_in, mut t_out) = (f64::NEG_INFINITY, f64::INFINITY);
                for a in 0..3 {
                    if velocity[a] == 0.0 {
                        if !(q[a] >= min[a] && q[a] < max[a]) {
                            return None;
                        }
                        continue;
                    }
                    let t0 = (min[a] - q[a]) / velocity[a];
                    let t1 = (max[a] - q[a]) / velocity[a];
                    t_in = t_in.max(t0.min(t1));
                    t_out = t_out.min(t0.max(t1));
                }
                (t_in < t_out).then_some(t_in)
            }
            Region::Sphere { center, radius } => {
                let d = std::array::from_fn(|a| q[a] - center[a]);
                let vv = dot(velocity, velocity);
                if vv == 0.0 {
                    return None;
                }
                let dv = dot(d, velocity);
                let disc = dv * dv - vv * (dot(d, d) - radius * radius);
                (disc > 0.0).then(|| (-dv - disc.sqrt()) / vv)
            }
        }
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    dot(d, d)
}

/// The part of the substep `(t0, t1]` (seconds) during which a `(start, stop]` window is open, or
/// `None` when they do not overlap.
pub fn active_window(start: f64, stop: Option<f64>, t0: f64, t1: f64) -> Option<(f64, f64)> {
    let a = t0.max(start);
    let b = stop.map_or(t1, |s| t1.min(s));
    (a < b).then_some((a, b))
}

/// A source of liquid: the lattice points of a block of liquid moving at `velocity` that enter
/// `region` during `(start, stop]` become particles (module docs). Inside the region, while the
/// emitter is active, liquid particles also take the emitter's velocity at the end of every
/// substep (a nozzle), so the jet leaves it at the set speed.
#[derive(Clone, Debug, PartialEq)]
pub struct Emitter {
    /// Where the liquid enters.
    pub region: Region,
    /// Velocity of the emitted liquid, m/s; finite and non-zero.
    pub velocity: [f64; 3],
    /// Time the emitter opens, seconds (≥ 0).
    pub start: f64,
    /// Time it closes, seconds; `None`: never.
    pub stop: Option<f64>,
}

impl Emitter {
    /// Volume rate Q = A⊥·|v| while active, m³/s.
    pub fn volume_rate(&self) -> f64 {
        self.region.flux(self.velocity)
    }

    /// Seconds the emitter is active within `[0, end]`.
    pub fn active_time(&self, end: f64) -> f64 {
        (self.stop.map_or(end, |s| s.min(end)) - self.start).max(0.0)
    }

    /// An upper bound of the particles the emitter adds by time `end` (seconds) with cells of `dx`
    /// metres and `ppc` particles per cell. Every emitted lattice point lies in a lattice cell of
    /// side h (a sub-cell, h = Δx/m, when ppc = m³; else a cell, h = Δx, holding ppc points) that
    /// meets the set swept by the region along the velocity during the active time T, so each lies
    /// within h per axis of that set, that is in the set swept by the region grown by h per face
    /// (a box) or by √3·h in radius (a sphere): at most `ppc/Δx³ · (V(R') + Q(R')·T)` points, R'
    /// the grown region, plus `ppc` for rounding.
    pub fn capacity_bound(&self, dx: f64, ppc: u32, end: f64) -> f64 {
        let m = f64::from(ppc).cbrt().round().max(1.0);
        let h = if m * m * m == f64::from(ppc) {
            dx / m
        } else {
            dx
        };
        let grown = match self.region {
            Region::Box { .. } => self.region.grown(h),
            Region::Sphere { .. } => self.region.grown(3f64.sqrt() * h),
        };
        let n = f64::from(ppc) / (dx * dx * dx);
        n * (grown.volume() + grown.flux(self.velocity) * self.active_time(end)) + f64::from(ppc)
    }
}

/// A drain: particles inside `region` at the end of a substep that overlaps `(start, stop]` are
/// removed.
#[derive(Clone, Debug, PartialEq)]
pub struct Sink {
    /// Where liquid is removed.
    pub region: Region,
    /// Time the sink opens, seconds (≥ 0).
    pub start: f64,
    /// Time it closes, seconds; `None`: never.
    pub stop: Option<f64>,
}

impl Scene {
    /// The particle capacity: `solver.max_particles` when declared, else the seeding bound
    /// ([`Scene::estimated_particles`]) plus what the emitters can add over the scene's
    /// `time.frames` ([`Emitter::capacity_bound`]), so that a scene without the key never fills up.
    pub fn max_particles(&self) -> u64 {
        match self.solver.max_particles {
            Some(m) => m,
            None => self
                .estimated_particles()
                .saturating_add(self.emission_bound()),
        }
    }

    /// An upper bound of the particles all emitters add over the scene's `time.frames`
    /// ([`Emitter::capacity_bound`]); 0 without emitters.
    pub fn emission_bound(&self) -> u64 {
        let end = f64::from(self.time.frames) / self.time.fps;
        let dx = self.domain.cell_size;
        let ppc = self.solver.particles_per_cell;
        let emitted: f64 = self
            .emitter
            .iter()
            .map(|e| e.capacity_bound(dx, ppc, end))
            .sum::<f64>()
            .ceil();
        if emitted.is_finite() {
            emitted.min(u64::MAX as f64) as u64
        } else {
            u64::MAX
        }
    }
}

/// Checks `[[emitter]]`, `[[sink]]` and `solver.max_particles` (called by [`Scene::validate`]);
/// `size_ok` says whether the domain size is valid, so regions can be checked against it.
pub(crate) fn validate(scene: &Scene, size_ok: bool, p: &mut Vec<Problem>) {
    for (n, e) in scene.emitter.iter().enumerate() {
        let key = |k: &str| format!("emitter[{n}].{k}");
        region(scene, size_ok, &e.region, &key, p);
        if finite3(p, &key("velocity"), e.velocity) && e.velocity.iter().all(|&v| v == 0.0) {
            p.push(Problem::new(
                key("velocity"),
                "must not be zero: the emission rate is the region's cross-section times the speed",
            ));
        }
        window(e.start, e.stop, &key, p);
    }
    for (n, s) in scene.sink.iter().enumerate() {
        let key = |k: &str| format!("sink[{n}].{k}");
        region(scene, size_ok, &s.region, &key, p);
        window(s.start, s.stop, &key, p);
    }
    if let Some(m) = scene.solver.max_particles
        && !(1..=crate::scene::MAX_PARTICLES).contains(&m)
    {
        p.push(Problem::new(
            "solver.max_particles",
            format!("must lie in 1..={}, got {m}", crate::scene::MAX_PARTICLES),
        ));
    }
}

fn window(start: f64, stop: Option<f64>, key: &dyn Fn(&str) -> String, p: &mut Vec<Problem>) {
    if finite(p, &key("start"), start) && start < 0.0 {
        p.push(Problem::new(
            key("start"),
            format!("must not be negative, got {start}"),
        ));
    }
    if let Some(stop) = stop
        && finite(p, &key("stop"), stop)
        && start.is_finite()
        && stop <= start
    {
        p.push(Problem::new(
            key("stop"),
            format!("must be later than start = {start}, got {stop}"),
        ));
    }
}

fn region(
    scene: &Scene,
    size_ok: bool,
    r: &Region,
    key: &dyn Fn(&str) -> String,
    p: &mut Vec<Problem>,
) {
    let size = scene.domain.size;
    let slack = 1e-9 * size.iter().cloned().fold(0.0, f64::max);
    let outside = |lo: [f64; 3], hi: [f64; 3]| {
        size_ok && (0..3).any(|a| lo[a] < -slack || hi[a] > size[a] + slack)
    };
    match r {
        Region::Box { min, max } => {
            if !(finite3(p, &key("min"), *min) & finite3(p, &key("max"), *max)) {
                return;
            }
            if (0..3).any(|a| max[a] <= min[a]) {
                p.push(Problem::new(
                    key("max"),
                    format!("box is empty: max {max:?} must exceed min {min:?} on every axis"),
                ));
                return;
            }
            if outside(*min, *min) {
                p.push(Problem::new(
                    key("min"),
                    format!("{min:?} lies outside the domain [0, {size:?}]"),
                ));
            }
            if outside(*max, *max) {
                p.push(Problem::new(
                    key("max"),
                    format!("{max:?} lies outside the domain [0, {size:?}]"),
                ));
            }
        }
        Region::Sphere { center, radius } => {
            let ok = finite3(p, &key("center"), *center) & finite(p, &key("radius"), *radius);
            if !ok {
                return;
            }
            if *radius <= 0.0 {
                p.push(Problem::new(
                    key("radius"),
                    format!("must be positive, got {radius}"),
                ));
                return;
            }
            if outside(*center, *center) {
                p.push(Problem::new(
                    key("center"),
                    format!("{center:?} lies outside the domain [0, {size:?}]"),
                ));
            } else {
                let (lo, hi) = r.bounds();
                if outside(lo, hi) {
                    p.push(Problem::new(
                        key("radius"),
                        format!(
                            "the sphere of radius {radius} around {center:?} reaches outside the domain [0, {size:?}]"
                        ),
                    ));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_flux_is_the_shadow_area_times_the_speed() {
        let b = Region::Box {
            min: [0.0; 3],
            max: [0.1, 0.2, 0.3],
        };
        // Along x the shadow is 0.2 × 0.3.
        assert!((b.flux([2.0, 0.0, 0.0]) - 0.06 * 2.0).abs() < 1e-15);
        assert!((b.flux([0.0, -1.0, 1.0]) - (0.03 + 0.02)).abs() < 1e-15);
        let s = Region::Sphere {
            center: [0.5; 3],
            radius: 0.1,
        };
        assert!((s.flux([0.0, 3.0, 4.0]) - std::f64::consts::PI * 0.01 * 5.0).abs() < 1e-12);
    }

    #[test]
    fn entry_times() {
        let b = Region::Box {
            min: [1.0, 0.0, 0.0],
            max: [2.0, 1.0, 1.0],
        };
        assert_eq!(b.entry_time([0.0, 0.5, 0.5], [0.5, 0.0, 0.0]), Some(2.0));
        assert_eq!(b.entry_time([0.0, 1.5, 0.5], [0.5, 0.0, 0.0]), None);
        assert_eq!(b.entry_time([3.0, 0.5, 0.5], [-1.0, 0.0, 0.0]), Some(1.0));
        let s = Region::Sphere {
            center: [0.0; 3],
            radius: 1.0,
        };
        assert_eq!(s.entry_time([-3.0, 0.0, 0.0], [2.0, 0.0, 0.0]), Some(1.0));
        assert_eq!(s.entry_time([-3.0, 1.5, 0.0], [2.0, 0.0, 0.0]), None);
    }

    #[test]
    fn windows() {
        assert_eq!(active_window(0.5, Some(1.0), 0.0, 0.25), None);
        assert_eq!(active_window(0.5, Some(1.0), 0.4, 0.6), Some((0.5, 0.6)));
        assert_eq!(active_window(0.5, Some(1.0), 0.9, 1.1), Some((0.9, 1.0)));
        assert_eq!(active_window(0.5, None, 2.0, 2.1), Some((2.0, 2.1)));
        assert_eq!(active_window(0.0, None, 0.0, 0.1), Some((0.0, 0.1)));
    }
}
