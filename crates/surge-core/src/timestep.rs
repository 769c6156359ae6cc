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
/// first step of a fluid at rest finite. Returned as a float so that absurd counts can be reported
/// rather than overflow (infinite for a non-finite speed, never NaN); at least 1.
pub fn frame_substeps(scene: &Scene, max_speed: f64) -> f64 {
    let frame_time = 1.0 / scene.time.fps;
    let g = scene.physics.gravity;
    let gmag = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    let dx = scene.domain.cell_size;
    let speed = max_speed + gmag * frame_time + (5.0 * dx * gmag).sqrt();
    if speed > 0.0 && speed.is_finite() {
        (frame_time * speed / (scene.time.cfl * dx)).ceil().max(1.0)
    } else if speed.is_finite() {
        1.0
    } else {
        f64::INFINITY
    }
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
    }
}
