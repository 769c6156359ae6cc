// Pass 9, pressure solve by red-black Gauss–Seidel with SOR: one colour's half-sweep p_c += ω·r_c/diag_c, in place.
//
// Twin surge_cpu::pressure::rbgs. Red cells have i + j + k even. The 7-point stencil couples a colour only to the
// other one, so a half-sweep reads only cells it does not write and can update field.pressure in place, with the
// result of a sequential Gauss–Seidel sweep in red-then-black order. Threads map to the cells of one colour
// row by row: thread t → row t / ceil(nx/2), i = 2·(t mod ceil(nx/2)) + parity. A half-sweep leaves at once when
// the iteration has stopped (scalars[SCALAR_DONE]); the black half counts the iterations actually done.

struct Solver {
    tolerance: f32, // relative residual to reach
    omega: f32,     // SOR factor
    method: u32,
    reserved: u32,
}

const SCALAR_DONE: u32 = 4u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> solver: Solver;
@group(0) @binding(2) var<storage, read> cell_type: array<u32>;
@group(0) @binding(3) var<storage, read> rhs: array<f32>;
@group(0) @binding(4) var<storage, read_write> pressure: array<f32>;
@group(0) @binding(5) var<storage, read_write> scalars: array<u32>;

// One neighbour's term of (A·p)_c in difference form and its share of the diagonal (see pressure_control.wgsl).
fn term(n: u32, vc: f32) -> vec2<f32> {
    let t = cell_type[n];
    if t == CELL_FLUID {
        return vec2<f32>(vc - pressure[n], 1.0);
    }
    if t == CELL_AIR {
        return vec2<f32>(vc, 1.0);
    }
    return vec2<f32>(0.0, 0.0);
}

// ((A·p)_c, diag_c), neighbours in the order +x, −x, +y, −y, +z, −z.
fn stencil(c: u32, vc: f32) -> vec2<f32> {
    let d = params.dims;
    let q = cell_coords(d, c);
    var a = vec2<f32>(0.0, 0.0);
    if q.x + 1u < d.x { a += term(c + 1u, vc); }
    if q.x > 0u { a += term(c - 1u, vc); }
    if q.y + 1u < d.y { a += term(c + d.x, vc); }
    if q.y > 0u { a += term(c - d.x, vc); }
    if q.z + 1u < d.z { a += term(c + d.x * d.y, vc); }
    if q.z > 0u { a += term(c - d.x * d.y, vc); }
    return a;
}

fn half_sweep(gid: vec3<u32>, colour: u32) {
    if scalars[SCALAR_DONE] != 0u {
        return;
    }
    let t = thread_index(gid);
    if colour == 1u && t == 0u {
        scalars[SCALAR_ITERATIONS] = scalars[SCALAR_ITERATIONS] + 1u;
    }
    let d = params.dims;
    let half = (d.x + 1u) / 2u;
    if t >= half * d.y * d.z {
        return;
    }
    let row = t / half;
    let i = 2u * (t % half) + ((row % d.y + row / d.y + colour) & 1u);
    if i >= d.x {
        return;
    }
    let c = i + d.x * row;
    if cell_type[c] != CELL_FLUID {
        return;
    }
    let vc = pressure[c];
    let a = stencil(c, vc);
    if a.y > 0.0 {
        pressure[c] = vc + solver.omega * (rhs[c] - a.x) / a.y;
    }
}

@compute @workgroup_size(WG)
fn red(@builtin(global_invocation_id) gid: vec3<u32>) {
    half_sweep(gid, 0u);
}

@compute @workgroup_size(WG)
fn black(@builtin(global_invocation_id) gid: vec3<u32>) {
    half_sweep(gid, 1u);
}
