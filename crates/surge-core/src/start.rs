//! The particles a simulation starts from, checked and prepared the same way on both backends:
//! the scene validated, the positions clamped into the domain, the particle capacity fixed, and
//! the largest initial speed (the first frame's CFL plan) taken.

use glam::Vec3;

use crate::Scene;

/// Particles ready to start a simulation from ([`prepare`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Start {
    /// Positions, world metres, clamped into [`crate::Grid::particle_bounds`].
    pub positions: Vec<Vec3>,
    /// Velocities, m/s, as given.
    pub velocities: Vec<Vec3>,
    /// The particle capacity ([`capacity`]).
    pub max_particles: u64,
}

/// Validates `scene` and the particles (world metres, m/s; as many velocities as positions),
/// clamps the positions into the domain and fixes the capacity. The error is the message of the
/// first problem found.
pub fn prepare(
    scene: &Scene,
    mut positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
) -> Result<Start, String> {
    if let Some(p) = scene.validate(None).first() {
        return Err(p.to_string());
    }
    if positions.len() != velocities.len() {
        return Err(format!(
            "{} positions but {} velocities",
            positions.len(),
            velocities.len()
        ));
    }
    let (lo, hi) = scene.grid().particle_bounds();
    for x in &mut positions {
        *x = x.clamp(lo, hi);
    }
    let max_particles = capacity(scene, positions.len())?;
    Ok(Start {
        positions,
        velocities,
        max_particles,
    })
}

/// The particle capacity of a simulation that starts with `n` particles: `solver.max_particles`
/// when declared, else the `n` particles plus what the emitters can add
/// ([`Scene::emission_bound`]). An error when the declared capacity is below `n`.
pub fn capacity(scene: &Scene, n: usize) -> Result<u64, String> {
    let max_particles = scene
        .solver
        .max_particles
        .unwrap_or_else(|| (n as u64).saturating_add(scene.emission_bound()));
    if n as u64 > max_particles {
        return Err(format!(
            "solver.max_particles: {max_particles} is less than the {n} particles the scene starts with"
        ));
    }
    Ok(max_particles)
}

/// Particles added to a running simulation from code (`add_particles` on either backend), checked
/// and prepared the same way on both: as many velocities as positions, every value finite, the
/// positions clamped into the domain as at the start, and the `live` particles plus these within
/// `solver.max_particles` when the scene declares it (an undeclared capacity grows with them).
/// The error is the message of the first problem found.
pub fn added(
    scene: &Scene,
    live: usize,
    mut positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
) -> Result<(Vec<Vec3>, Vec<Vec3>), String> {
    if positions.len() != velocities.len() {
        return Err(format!(
            "{} positions but {} velocities",
            positions.len(),
            velocities.len()
        ));
    }
    let bad = |what: &str, list: &[Vec3]| {
        list.iter()
            .position(|x| !x.is_finite())
            .map(|i| format!("{what} {i} is {} (not finite)", list[i]))
    };
    if let Some(e) = bad("position", &positions).or_else(|| bad("velocity", &velocities)) {
        return Err(e);
    }
    let total = (live as u64).saturating_add(positions.len() as u64);
    if let Some(max) = scene.solver.max_particles
        && total > max
    {
        return Err(format!(
            "solver.max_particles = {max}: {live} particles and {} added would make {total}; raise solver.max_particles",
            positions.len()
        ));
    }
    let (lo, hi) = scene.grid().particle_bounds();
    for x in &mut positions {
        *x = x.clamp(lo, hi);
    }
    Ok((positions, velocities))
}

/// Largest particle speed, m/s (0 without particles; NaN speeds are passed over, as `f32::max`
/// does, so the order of the particles does not matter).
pub fn max_speed(velocities: &[Vec3]) -> f64 {
    f64::from(velocities.iter().map(|v| v.length()).fold(0.0, f32::max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamps_and_bounds() {
        let mut scene = Scene::dam_break();
        let x = vec![Vec3::new(-1.0, 0.1, 5.0), Vec3::splat(0.1)];
        let v = vec![Vec3::new(3.0, 4.0, 0.0), Vec3::ZERO];
        let s = prepare(&scene, x.clone(), v.clone()).expect("valid");
        let (lo, hi) = scene.grid().particle_bounds();
        assert_eq!(s.positions[0], Vec3::new(lo.x, 0.1, hi.z));
        assert_eq!(s.positions[1], Vec3::splat(0.1));
        assert_eq!(s.max_particles, 2);
        assert_eq!(max_speed(&s.velocities), 5.0);
        assert!(prepare(&scene, x.clone(), v[..1].to_vec()).is_err());
        scene.solver.max_particles = Some(1);
        assert!(prepare(&scene, x, v).is_err());
    }

    #[test]
    fn added_particles_are_checked_and_clamped() {
        let mut scene = Scene::dam_break();
        let (lo, hi) = scene.grid().particle_bounds();
        let x = vec![Vec3::new(-1.0, 0.1, 5.0), Vec3::splat(0.1)];
        let v = vec![Vec3::X, Vec3::ZERO];
        let (x2, v2) = added(&scene, 10, x.clone(), v.clone()).expect("valid");
        assert_eq!(x2, vec![Vec3::new(lo.x, 0.1, hi.z), Vec3::splat(0.1)]);
        assert_eq!(v2, v);
        let e = added(&scene, 10, x.clone(), v[..1].to_vec()).expect_err("lengths");
        assert_eq!(e, "2 positions but 1 velocities");
        let e = added(&scene, 10, x.clone(), vec![Vec3::ZERO, Vec3::NAN]).expect_err("NaN");
        assert!(e.starts_with("velocity 1 is "), "{e}");
        let e = added(&scene, 0, vec![Vec3::INFINITY], vec![Vec3::ZERO]).expect_err("inf");
        assert!(e.starts_with("position 0 is "), "{e}");
        scene.solver.max_particles = Some(11);
        let e = added(&scene, 10, x.clone(), v.clone()).expect_err("full");
        assert!(
            e.contains("solver.max_particles = 11") && e.contains("make 12"),
            "{e}"
        );
        scene.solver.max_particles = Some(12);
        assert!(added(&scene, 10, x, v).is_ok());
    }
}
