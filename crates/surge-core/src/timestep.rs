//! The CFL time step, shared by both backends so that they take the same substeps
//! (docs/NUMERICS.md, "Time step"): the substep plan of a frame, its cap, and the runaway bound
//! a particle's speed is checked against after G2P.

use crate::Scene;

/// Most substeps one frame may take. A CFL step that would need more means runaway speeds (or an
/// absurd gravity): the run stops as unstable rather than grinding on.
pub const MAX_SUBSTEPS_PER_FRAME: u32 = 10_000;

/// Cells a particle may cross in one substep before its speed counts as runaway: the time step
/// is planned so that the fastest particle crosses at most `cfl` cells ([`frame_substeps`]); a
/// particle that G2P leaves `RUNAWAY_CELLS` times faster than that plan allows has blown up
/// (pressure, gravity and viscosity cannot accelerate liquid that much within one substep; gravity
/// alone adds g·Δt, less than the √(5Δx|g|) term of the plan's speed).
pub const RUNAWAY_CELLS: f64 = 10.0;

/// The runaway speed bound of a substep of `dt` seconds, m/s: `RUNAWAY_CELLS · cfl · Δx / Δt`
/// (at least [`RUNAWAY_CELLS`] times the planned speed, and at least ten times the free-fall
/// term √(5Δx|g|) of the CFL rule, so a first frame from rest is never flagged).
pub fn runaway_speed(scene: &Scene, dt: f64) -> f64 {
    RUNAWAY_CELLS * scene.time.cfl * scene.domain.cell_size / dt
}

/// Substeps of the next frame: each frame is split into n equal substeps so that it lands exactly
/// on `k / fps`, with `n = ceil((1/fps) / Δt_cfl)` and `Δt_cfl = cfl·Δx / (v + |g|/fps + √(5Δx|g|))`.
///
/// `v` is the largest particle speed at the start of the frame (m/s); `|g|/fps` bounds what gravity
/// adds during the frame, so the plan holds to the frame's end without re-reading speeds inside it
/// (the GPU backend plans once per frame, without a round trip per substep); `√(5Δx|g|)` keeps the
/// first step of a fluid at rest finite. With surface tension the substeps also stay within the
/// capillary limit [`capillary_dt`], whatever the speed. Returned as a float so that absurd counts
/// can be reported rather than overflow (infinite for a non-finite speed, never NaN); at least 1.
pub fn frame_substeps(scene: &Scene, max_speed: f64) -> f64 {
    let frame_time = 1.0 / scene.time.fps;
    let g = scene.physics.gravity;
    let gmag = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let dx = scene.domain.cell_size;
    let speed = max_speed + gmag * frame_time + (5.0 * dx * gmag).sqrt();
    let capillary = capillary_dt(scene).map_or(1.0, |dt| (frame_time / dt).ceil());
    if speed > 0.0 && speed.is_finite() {
        (frame_time * speed / (scene.time.cfl * dx))
            .ceil()
            .max(capillary)
    } else if speed.is_finite() {
        capillary
    } else {
        f64::INFINITY
    }
}

/// The capillary time-step limit √(ρΔx³/(2πσ)) of explicit surface tension (Brackbill et al.
/// 1992), s: the period of the shortest capillary wave the grid holds, over 2π. A longer substep
/// lets that wave grow instead of oscillate. `None` without surface tension.
pub fn capillary_dt(scene: &Scene) -> Option<f64> {
    let sigma = scene.physics.surface_tension;
    (sigma > 0.0).then(|| {
        let dx = scene.domain.cell_size;
        (scene.physics.density * dx * dx * dx / (2.0 * std::f64::consts::PI * sigma)).sqrt()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_and_motion() {
        let mut s = Scene::dam_break();
        s.time.fps = 30.0;
        s.domain.cell_size = 0.01;
        // At rest: (0.327 + 0.700) m/s · (1/30) s / 0.01 m = 3.42 → 4.
        assert_eq!(frame_substeps(&s, 0.0), 4.0);
        assert_eq!(frame_substeps(&s, 3.0), 14.0);
        s.physics.gravity = [0.0; 3];
        assert_eq!(frame_substeps(&s, 0.0), 1.0);
        assert!(frame_substeps(&s, f64::NAN).is_infinite());
        // Water's σ at 1 cm cells: √(1000 · 1e-6 / (2π · 0.072)) = 0.047 s a substep at most, so
        // a 30 fps frame at rest takes 1 (the limit binds only at small cells or large σ) …
        s.physics.surface_tension = 0.072;
        assert!((capillary_dt(&s).expect("σ > 0") - 0.04701).abs() < 1e-5);
        assert_eq!(frame_substeps(&s, 0.0), 1.0);
        // … and at 1 mm cells (1.5e-3 s) the 1/30 s frame takes ceil(22.5) = 23, moving or not.
        s.domain.cell_size = 0.001;
        assert_eq!(frame_substeps(&s, 0.0), 23.0);
        assert_eq!(frame_substeps(&s, 0.01), 23.0);
    }
}
