// Pass 9, pressure solve by Jacobi: one sweep dst = src + D⁻¹(b − A·src) over the unknowns (twin surge_cpu::pressure::jacobi).
//
// Every cell reads only src, so the sweep is order-free; the host ping-pongs the iterate between
// (field.pressure, scratch.precond) and (scratch.residual, scratch.search), each pair the hi and lo parts of a
// double-float value (see pressure_control.wgsl), and pressure_control.wgsl checks the residual of hi every K
// sweeps. A sweep leaves at once when the iteration has stopped (scalars[SCALAR_DONE]); thread 0 counts the
// sweeps actually done.

const SCALAR_DONE: u32 = 4u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_type: array<u32>;
@group(0) @binding(2) var<storage, read> rhs: array<f32>;
@group(0) @binding(3) var<storage, read> src: array<f32>;
@group(0) @binding(4) var<storage, read> src_lo: array<f32>;
@group(0) @binding(5) var<storage, read_write> dst: array<f32>;
@group(0) @binding(6) var<storage, read_write> dst_lo: array<f32>;
@group(0) @binding(7) var<storage, read_write> scalars: array<u32>;
@group(0) @binding(8) var<uniform> solver: Solver;
@group(0) @binding(9) var<storage, read> face_open: array<f32>; // face weights (see side_open)

// One neighbour's term of (A·src)_c in difference form, hi and lo parts each (see pressure_control.wgsl), and
// its share of the diagonal.
fn term(n: u32, v: vec2<f32>, w: f32) -> vec2<f32> {
    let t = cell_type[n];
    if t == CELL_FLUID {
        return vec2<f32>(w * ((v.x - src[n]) + (v.y - src_lo[n])), w);
    }
    if t == CELL_AIR {
        return vec2<f32>(w * (v.x + v.y), w);
    }
    return vec2<f32>(0.0, 0.0);
}

// ((A·src)_c, diag_c) for src_c = v (hi, lo), neighbours in the order +x, −x, +y, −y, +z, −z.
fn stencil(c: u32, v: vec2<f32>) -> vec2<f32> {
    let d = params.dims;
    let q = cell_coords(d, c);
    var a = vec2<f32>(0.0, 0.0);
    if q.x + 1u < d.x { a += term(c + 1u, v, side_open(q, 0u)); }
    if q.x > 0u { a += term(c - 1u, v, side_open(q, 1u)); }
    if q.y + 1u < d.y { a += term(c + d.x, v, side_open(q, 2u)); }
    if q.y > 0u { a += term(c - d.x, v, side_open(q, 3u)); }
    if q.z + 1u < d.z { a += term(c + d.x * d.y, v, side_open(q, 4u)); }
    if q.z > 0u { a += term(c - d.x * d.y, v, side_open(q, 5u)); }
    return a;
}

@compute @workgroup_size(WG)
fn sweep(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w || scalars[SCALAR_DONE] != 0u {
        return;
    }
    if c == 0u {
        scalars[SCALAR_ITERATIONS] = scalars[SCALAR_ITERATIONS] + 1u;
    }
    var p = vec2<f32>(0.0, 0.0);
    if cell_type[c] == CELL_FLUID {
        let v = vec2<f32>(src[c], src_lo[c]);
        let a = stencil(c, v);
        if a.y > 0.0 {
            p = df_add(v, (rhs[c] - a.x) / a.y);
        }
    }
    dst[c] = p.x;
    dst_lo[c] = p.y;
}
