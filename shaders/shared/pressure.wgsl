// The pressure solvers' shared header: composed after the prelude (common.wgsl) and before the pass
// for pressure_control.wgsl, pressure_jacobi.wgsl, pressure_rbgs.wgsl and pressure_pcg.wgsl
// (crates/surge-gpu/src/shader.rs, `PRESSURE_PASSES`). A pass composed with it declares `params`
// (Params), `solver` (Solver) and `face_open` (array<f32>, the face weights), each at its own binding.

struct Solver {
    tolerance: f32, // relative residual to reach
    omega: f32,     // SOR factor of RBGS
    method: u32,    // METHOD_*
    zero: u32,      // always 0, opaque to the compiler (see `opaque`)
}

// Open fraction of side `side` (0 +x, 1 −x, 2 +y, 3 −y, 4 +z, 5 −z) of cell q: the obstacles' face weight
// (surge_cpu::solid, Batty et al. 2007), 1 on every interior face of a scene without obstacles, so that
// w·t = t and Σ w counts the neighbours exactly as the unweighted stencil does.
fn side_open(q: vec3<u32>, side: u32) -> f32 {
    let axis = side / 2u;
    var f = q;
    if side % 2u == 0u { f[axis] += 1u; }
    let fd = face_dims(params.dims, axis);
    return face_open[face_base(params.face_counts, axis) + f.x + fd.x * (f.y + fd.y * f.z)];
}

// x, unchanged, in a form the compiler cannot see through: OR-ing the bits with a uniform that is always 0 keeps
// it from simplifying the error-free transformation below ((a + b) − a → b, which some drivers' optimisers,
// Mesa's among them, apply to float ops not marked exact, and which would silently zero the error term).
fn opaque(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) | solver.zero);
}

// Error-free sum (Knuth's TwoSum): a + b = s + e exactly, (s, e) returned.
fn two_sum(a: f32, b: f32) -> vec2<f32> {
    let t = opaque(a + b);
    let bb = opaque(t - a);
    return vec2<f32>(t, (a - (t - bb)) + (b - bb));
}

// (hi, lo) + d as a double-float, renormalised so that |lo| ≤ ulp(hi)/2 (hi stays the f32 nearest hi + lo).
fn df_add(x: vec2<f32>, d: f32) -> vec2<f32> {
    let t = two_sum(x.x, d);
    let lo = t.y + x.y;
    let hi = opaque(t.x + lo);
    return vec2<f32>(hi, lo - (hi - t.x));
}
