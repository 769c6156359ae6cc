// The conjugate-gradient steps: composed after krylov.wgsl for pressure_pcg.wgsl and viscosity.wgsl
// (crates/surge-gpu/src/shader.rs, `headers`). A pass composed with it declares `scalars` (array<u32>, its
// scalar block) and names five of its words: CG_ITERATIONS (u32, iterations done), CG_DONE (u32, 1 once the
// iteration stopped), CG_RHO (f32, ρ = z·r), CG_ALPHA (f32, the step α) and CG_BETA (f32, β; 0 starts afresh
// with s = z). Every kernel of the iteration leaves at once when CG_DONE is set, so the iterations recorded after
// convergence do no work; α and β are computed on the GPU by single-workgroup kernels, thread 0 writing.

fn scalar_f32(word: u32) -> f32 {
    return bitcast<f32>(scalars[word]);
}

// The whole workgroup leaves together once the iteration has stopped (uniform, so barriers may follow).
fn stopped(lid: u32) -> bool {
    if lid == 0u {
        wg_flag = scalars[CG_DONE];
    }
    return workgroupUniformLoad(&wg_flag) != 0u;
}

// α = ρ/(s·q) and count the iteration, from s·q (`sq`, reduced). s·q ≤ 0 or not finite, or ρ not finite, is a
// breakdown (A not positive definite on s, or a NaN) and stops the iteration, as the CPU twins do.
fn cg_alpha(lid: u32, sq: f32) {
    if lid != 0u {
        return;
    }
    let rho_now = scalar_f32(CG_RHO);
    if sq > 0.0 && !non_finite(sq) && !non_finite(rho_now) {
        scalars[CG_ALPHA] = bitcast<u32>(rho_now / sq);
        scalars[CG_ITERATIONS] = scalars[CG_ITERATIONS] + 1u;
    } else {
        scalars[CG_DONE] = 1u;
    }
}

// β = ρ_new/ρ (0 on a `restart` or when ρ is not positive: s = z), then ρ ← ρ_new. Thread 0 only.
fn cg_beta(rho_new: f32, restart: bool) {
    let old = scalar_f32(CG_RHO);
    var ratio = 0.0;
    if !restart && old > 0.0 {
        ratio = rho_new / old;
    }
    scalars[CG_BETA] = bitcast<u32>(ratio);
    scalars[CG_RHO] = bitcast<u32>(rho_new);
}

// The next search direction from z = M⁻¹r and the previous one: z + β·s, or z itself when β = 0, so that a stale
// s cannot leak in through 0·NaN.
fn cg_direction(z: f32, s_old: f32) -> f32 {
    let ratio = scalar_f32(CG_BETA);
    if ratio == 0.0 {
        return z;
    }
    return z + ratio * s_old;
}
