// Preview rendering: the tank's floor and the obstacles (lit, opaque), the liquid as sphere
// impostors coloured by speed or as a triangle mesh in a translucent water material, and the
// tank's edges as faint lines.

struct View {
    view_proj: mat4x4<f32>,
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    // xyz: unit direction towards the sun (world); w: particle radius (m).
    light: vec4<f32>,
    // x: speed mapped to the top of the colour ramp (m/s); y: the floor's checker square (m).
    ramp: vec4<f32>,
    // xyz: the camera's position (world, m).
    eye: vec4<f32>,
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

// The sky the water reflects: a gradient from a pale horizon to a blue zenith, a grey ground.
fn sky(d: vec3<f32>) -> vec3<f32> {
    let horizon = vec3<f32>(0.88, 0.92, 0.96);
    let zenith = vec3<f32>(0.30, 0.52, 0.86);
    let ground = vec3<f32>(0.50, 0.50, 0.52);
    if d.y >= 0.0 {
        return mix(horizon, zenith, pow(d.y, 0.6));
    }
    return mix(horizon, ground, clamp(-4.0 * d.y, 0.0, 1.0));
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

// Materials of the opaque mesh pipeline (the vertex's `material`): 0 lit colour, 2 checkered
// floor (the water, 1, has its own pipeline and fragment shader, water_fs).
const CHECKER: f32 = 2.0;

struct MeshOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) world: vec3<f32>,
    @location(2) colour: vec3<f32>,
    @location(3) @interpolate(flat) material: f32,
};

@vertex
fn mesh_vs(
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec3<f32>,
    @location(3) material: f32,
) -> MeshOut {
    var out: MeshOut;
    out.clip = view.view_proj * vec4<f32>(position, 1.0);
    out.normal = normal;
    out.world = position;
    out.colour = colour;
    out.material = material;
    return out;
}

// Water: Schlick's Fresnel blend of the reflected sky over a blue-green body, translucent: the
// body's opacity grows with the path through it, which is longer at grazing angles (1 / cos), so
// what lies under a thin face-on layer shows through; plus the sun's specular highlight. Drawn
// blended over the opaque scene (rgb, alpha).
fn water(n: vec3<f32>, v: vec3<f32>) -> vec4<f32> {
    let c = clamp(dot(n, v), 0.0, 1.0);
    let fresnel = 0.02 + 0.98 * pow(1.0 - c, 5.0);
    let reflected = sky(reflect(-v, n));
    let path = 1.0 / max(c, 0.1);
    let absorbed = exp(-vec3<f32>(0.90, 0.25, 0.18) * path);
    let lit = 0.55 + 0.45 * max(dot(n, view.light.xyz), 0.0);
    let body = vec3<f32>(0.02, 0.08, 0.12) + absorbed * vec3<f32>(0.25, 0.70, 0.75) * lit;
    let opacity = 1.0 - exp(-0.8 * path);
    let h = normalize(view.light.xyz + v);
    let specular = 1.2 * pow(max(dot(n, h), 0.0), 160.0);
    let alpha = clamp(mix(opacity, 1.0, fresnel) + specular, 0.0, 1.0);
    let rgb = mix(body, reflected, fresnel) + vec3<f32>(specular);
    return vec4<f32>(clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0)), alpha);
}

@fragment
fn water_fs(in: MeshOut) -> @location(0) vec4<f32> {
    let v = normalize(view.eye.xyz - in.world);
    var n = normalize(in.normal);
    if dot(n, v) < 0.0 {
        n = -n;
    }
    return water(n, v);
}

@fragment
fn mesh_fs(in: MeshOut) -> @location(0) vec4<f32> {
    let v = normalize(view.eye.xyz - in.world);
    // Shade the side facing the camera (obstacle meshes may be wound either way).
    var n = normalize(in.normal);
    if dot(n, v) < 0.0 {
        n = -n;
    }
    var base = in.colour;
    if in.material == CHECKER {
        let q = floor(in.world.xz / max(view.ramp.y, 1e-6));
        let odd = (i32(q.x) + i32(q.y)) & 1;
        base = select(in.colour, 0.85 * in.colour, odd == 1);
    }
    return shade(n, base);
}

struct LineOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
};

@vertex
fn line_vs(@location(0) position: vec3<f32>, @location(1) colour: vec4<f32>) -> LineOut {
    var out: LineOut;
    out.clip = view.view_proj * vec4<f32>(position, 1.0);
    out.colour = colour;
    return out;
}

@fragment
fn line_fs(in: LineOut) -> @location(0) vec4<f32> {
    return in.colour;
}
