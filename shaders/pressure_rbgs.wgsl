// Pass 9, pressure solve by red-black Gauss–Seidel with SOR: one colour's half-sweep p_c += ω·r_c/diag_c, in place.
//
// Twin surge_cpu::pressure::rbgs. Red cells have i + j + k even. The 7-point stencil couples a colour only to the
// other one, so a half-sweep reads only cells it does not write and can update field.pressure in place, with the
// result of a sequential Gauss–Seidel sweep in red-then-black order. Threads map to the cells of one colour
// row by row: thread t → row t / ceil(nx/2), i = 2·(t mod ceil(nx/2)) + parity. The iterate is the double-float
// hi + lo of field.pressure and scratch.precond (see pressure_control.wgsl). A half-sweep leaves at once when the
// iteration has stopped (scalars[SCALAR_DONE]); the black half counts the iterations actually done.

const SCALAR_DONE: u32 = 4u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> solver: Solver;
@group(0) @binding(2) var<storage, read> cell_type: array<u32>;
@group(0) @binding(3) var<storage, read> rhs: array<f32>;
@group(0) @binding(4) var<storage, read_write> pressure: array<f32>;
@group(0) @binding(5) var<storage, read_write> lo: array<f32>;
@group(0) @binding(6) var<storage, read_write> scalars: array<u32>;
@group(0) @binding(7) var<storage, read> face_open: array<f32>; // face weights (see side_open)

// One neighbour's term of (A·p)_c in difference form, hi and lo parts each (see pressure_control.wgsl), and
// its share of the diagonal.
fn term(n: u32, v: vec2<f32>, w: f32) -> vec2<f32> {
    let t = cell_type[n];
    if t == CELL_FLUID {
        return vec2<f32>(w * ((v.x - pressure[n]) + (v.y - lo[n])), w);
    }
    if t == CELL_AIR {
        return vec2<f32>(w * (v.x + v.y), w);
    }
    return vec2<f32>(0.0, 0.0);
}

// ((A·p)_c, diag_c) for p_c = v (hi, lo), neighbours in the order +x, −x, +y, −y, +z, −z.
fn stencil(c: u32, vc: vec2<f32>) -> vec2<f32> {
    let d = params.dims;
    let q = cell_coords(d, c);
    var a = vec2<f32>(0.0, 0.0);
    if q.x + 1u < d.x { a += term(c + 1u, vc, side_open(q, 0u)); }
    if q.x > 0u { a += term(c - 1u, vc, side_open(q, 1u)); }
    if q.y + 1u < d.y { a += term(c + d.x, vc, side_open(q, 2u)); }
    if q.y > 0u { a += term(c - d.x, vc, side_open(q, 3u)); }
    if q.z + 1u < d.z { a += term(c + d.x * d.y, vc, side_open(q, 4u)); }
    if q.z > 0u { a += term(c - d.x * d.y, vc, side_open(q, 5u)); }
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
    let v = vec2<f32>(pressure[c], lo[c]);
    let a = stencil(c, v);
    if a.y > 0.0 {
        let p = df_add(v, solver.omega * (rhs[c] - a.x) / a.y);
        pressure[c] = p.x;
        lo[c] = p.y;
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
