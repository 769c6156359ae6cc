// Preview rendering: particles as shaded sphere impostors coloured by speed, or a triangle mesh.

struct View {
    view_proj: mat4x4<f32>,
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    // xyz: unit direction towards the light (world); w: particle radius (m).
    light: vec4<f32>,
    // x: speed mapped to the top of the colour ramp (m/s).
    ramp: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;

fn shade(n: vec3<f32>, base: vec3<f32>) -> vec4<f32> {
    let lambert = max(dot(n, view.light.xyz), 0.0);
    return vec4<f32>(base * (0.25 + 0.75 * lambert), 1.0);
}

// Blue (slow) through cyan to white (fast).
fn ramp(speed: f32) -> vec3<f32> {
    let t = clamp(speed / max(view.ramp.x, 1e-6), 0.0, 1.0);
    return mix(vec3<f32>(0.10, 0.30, 0.85), vec3<f32>(0.90, 0.97, 1.0), t);
}

struct SphereOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) centre_view: vec3<f32>,
    @location(2) colour: vec3<f32>,
};

@vertex
fn sphere_vs(@builtin(vertex_index) v: u32, @location(0) centre: vec3<f32>, @location(1) speed: f32) -> SphereOut {
    var corners = array<vec2<f32>, 4>(vec2(-1.0, -1.0), vec2(1.0, -1.0), vec2(-1.0, 1.0), vec2(1.0, 1.0));
    let uv = corners[v];
    let c = (view.view * vec4<f32>(centre, 1.0)).xyz;
    let r = view.light.w;
    // The quad sits on the sphere's front so the depth test never clips the impostor.
    let p = c + vec3<f32>(uv * r, r);
    var out: SphereOut;
    out.clip = view.proj * vec4<f32>(p, 1.0);
    out.uv = uv;
    out.centre_view = c;
    out.colour = ramp(speed);
    return out;
}

struct SphereFrag {
    @location(0) colour: vec4<f32>,
    @builtin(frag_depth) depth: f32,
};

@fragment
fn sphere_fs(in: SphereOut) -> SphereFrag {
    let d2 = dot(in.uv, in.uv);
    if d2 > 1.0 {
        discard;
    }
    let n_view = vec3<f32>(in.uv, sqrt(1.0 - d2));
    let p = in.centre_view + view.light.w * n_view;
    let clip = view.proj * vec4<f32>(p, 1.0);
    // View space to world: the view matrix is a rotation plus translation, so its transpose
    // rotates back.
    let n_world = transpose(mat3x3<f32>(view.view[0].xyz, view.view[1].xyz, view.view[2].xyz)) * n_view;
    var out: SphereFrag;
    out.colour = shade(normalize(n_world), in.colour);
    out.depth = clip.z / clip.w;
    return out;
}

struct MeshOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
};

@vertex
fn mesh_vs(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>) -> MeshOut {
    var out: MeshOut;
    out.clip = view.view_proj * vec4<f32>(position, 1.0);
    out.normal = normal;
    return out;
}

@fragment
fn mesh_fs(in: MeshOut) -> @location(0) vec4<f32> {
    return shade(normalize(in.normal), vec3<f32>(0.25, 0.50, 0.90));
}
