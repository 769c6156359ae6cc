// Pass 9, pressure solve by Jacobi: one sweep dst = src + D⁻¹(b − A·src) over the unknowns (twin surge_cpu::pressure::jacobi).
//
// Every cell reads only src, so the sweep is order-free; the host ping-pongs p (field.pressure) and
// scratch.residual, and pressure_control.wgsl checks the true residual every K sweeps. A sweep leaves at once when
// the iteration has stopped (scalars[SCALAR_DONE]); thread 0 counts the sweeps actually done.

const SCALAR_DONE: u32 = 4u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_type: array<u32>;
@group(0) @binding(2) var<storage, read> rhs: array<f32>;
@group(0) @binding(3) var<storage, read> src: array<f32>;
@group(0) @binding(4) var<storage, read_write> dst: array<f32>;
@group(0) @binding(5) var<storage, read_write> scalars: array<u32>;

// One neighbour's term of (A·src)_c in difference form and its share of the diagonal (see pressure_control.wgsl).
fn term(n: u32, vc: f32) -> vec2<f32> {
    let t = cell_type[n];
    if t == CELL_FLUID {
        return vec2<f32>(vc - src[n], 1.0);
    }
    if t == CELL_AIR {
        return vec2<f32>(vc, 1.0);
    }
    return vec2<f32>(0.0, 0.0);
}

// ((A·src)_c, diag_c), neighbours in the order +x, −x, +y, −y, +z, −z.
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

@compute @workgroup_size(WG)
fn sweep(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w || scalars[SCALAR_DONE] != 0u {
        return;
    }
    if c == 0u {
        scalars[SCALAR_ITERATIONS] = scalars[SCALAR_ITERATIONS] + 1u;
    }
    var p = 0.0;
    if cell_type[c] == CELL_FLUID {
        let vc = src[c];
        let a = stencil(c, vc);
        if a.y > 0.0 {
            p = vc + (rhs[c] - a.x) / a.y;
        }
    }
    dst[c] = p;
}
