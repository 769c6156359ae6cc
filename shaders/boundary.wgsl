// Pass 7, boundary: zeroes the normal velocity (m/s) of faces on the domain walls or touching a SOLID cell.
//
// V·n = 0 with static walls and obstacles (twin: surge_cpu::boundary::enforce_solid_boundary). One
// thread per face of the u, v, w buffer.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_type: array<u32>;
@group(0) @binding(2) var<storage, read_write> velocity: array<f32>;

// Whether the face at `fc` of component `axis` lies on a wall or next to a solid cell
// (surge_cpu::boundary::is_solid_face).
fn is_solid_face(axis: u32, fc: vec3<u32>) -> bool {
    let n = fc[axis];
    if n == 0u || n == params.dims[axis] {
        return true;
    }
    var lo = fc;
    lo[axis] = n - 1u;
    return cell_type[cell_index(params.dims, lo)] == CELL_SOLID
        || cell_type[cell_index(params.dims, fc)] == CELL_SOLID;
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    let axis = face_axis_of(params.face_counts, f);
    if is_solid_face(axis, face_coords_of(params.dims, params.face_counts, f, axis)) {
        velocity[f] = 0.0;
    }
}
