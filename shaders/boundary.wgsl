// Pass 7, boundary: zeroes the normal velocity (m/s) of faces on the domain walls or touching a SOLID cell.
//
// V·n = 0 with static walls and obstacles (twin: surge_cpu::boundary::enforce_solid_boundary). One
// thread per face of the u, v, w buffer.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_type: array<u32>;
@group(0) @binding(2) var<storage, read_write> velocity: array<f32>;

// Component (0 u, 1 v, 2 w) of face `f` of the concatenated face buffer.
fn face_axis(f: u32) -> u32 {
    if f < params.face_counts.x {
        return 0u;
    }
    if f < params.face_counts.x + params.face_counts.y {
        return 1u;
    }
    return 2u;
}

// Lattice coordinates of face `f` of component `axis` (face i lies between cells i-1 and i).
fn face_coords(f: u32, axis: u32) -> vec3<u32> {
    let l = f - face_base(params.face_counts, axis);
    let fd = face_dims(params.dims, axis);
    return vec3<u32>(l % fd.x, (l / fd.x) % fd.y, l / (fd.x * fd.y));
}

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
    let axis = face_axis(f);
    if is_solid_face(axis, face_coords(f, axis)) {
        velocity[f] = 0.0;
    }
}
