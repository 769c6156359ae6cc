// Pass 6, forces: adds gravity·dt to every face velocity that particles informed (weight > 0).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> weight: array<f32>;
@group(0) @binding(2) var<storage, read_write> velocity: array<f32>;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    let axis = face_axis_of(params.face_counts, f);
    if weight[f] > 0.0 {
        velocity[f] = velocity[f] + params.gravity_dt[axis] * params.gravity_dt.w;
    }
}
