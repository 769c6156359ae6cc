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
    // The live renderer's ray march (`surface_fs`; unused by the preview renderer): clip to world.
    inv_view_proj: mat4x4<f32>,
    // Nodes of the level set φ along x, y, z.
    phi_nodes: vec4<u32>,
    // xyz: node (0, 0, 0), metres; w: node spacing h, metres.
    phi_origin: vec4<f32>,
    // x: the water's opacity scale (1 alone, lower over the particles); y: the path through the
    // liquid (m) over which its body colour reaches 1 − 1/e of full opacity.
    water: vec4<f32>,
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
    return sphere_corner(v, centre, speed);
}

// Corner v of the camera-facing quad of the sphere at `centre`.
fn sphere_corner(v: u32, centre: vec3<f32>, speed: f32) -> SphereOut {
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
    return water_path(n, v, 1.0 / max(c, 0.1));
}

// The water material for a path through the liquid of `path` (in units of the absorption length:
// the preview's meshes take 1 / cos of the view angle, the live ray march its measured thickness).
fn water_path(n: vec3<f32>, v: vec3<f32>, path: f32) -> vec4<f32> {
    let c = clamp(dot(n, v), 0.0, 1.0);
    let fresnel = 0.02 + 0.98 * pow(1.0 - c, 5.0);
    let reflected = sky(reflect(-v, n));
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

// ---- The live renderer (`crate::live`): the simulation's particles straight from its buffers, and
// its level set ray-marched, with no readback.

// Particles from the simulation's own position and velocity buffers (vec4 each), as the preview's
// sphere impostors.
@vertex
fn live_sphere_vs(@builtin(vertex_index) v: u32, @location(0) position: vec4<f32>, @location(1) velocity: vec4<f32>) -> SphereOut {
    return sphere_corner(v, position.xyz, length(velocity.xyz));
}

@group(1) @binding(0) var<storage, read> phi: array<f32>;

fn phi_node(i: vec3<i32>) -> f32 {
    let n = vec3<i32>(view.phi_nodes.xyz);
    let c = clamp(i, vec3<i32>(0), n - 1);
    return phi[u32(c.x + n.x * (c.y + n.y * c.z))];
}

// φ at world point p, trilinear between the nodes (clamped to the node grid).
fn phi_at(p: vec3<f32>) -> f32 {
    let g = (p - view.phi_origin.xyz) / view.phi_origin.w;
    let b = vec3<i32>(floor(g));
    let f = g - floor(g);
    let x00 = mix(phi_node(b), phi_node(b + vec3<i32>(1, 0, 0)), f.x);
    let x10 = mix(phi_node(b + vec3<i32>(0, 1, 0)), phi_node(b + vec3<i32>(1, 1, 0)), f.x);
    let x01 = mix(phi_node(b + vec3<i32>(0, 0, 1)), phi_node(b + vec3<i32>(1, 0, 1)), f.x);
    let x11 = mix(phi_node(b + vec3<i32>(0, 1, 1)), phi_node(b + vec3<i32>(1, 1, 1)), f.x);
    return mix(mix(x00, x10, f.y), mix(x01, x11, f.y), f.z);
}

struct ScreenOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) ndc: vec2<f32>,
};

// One triangle that covers the screen.
@vertex
fn surface_vs(@builtin(vertex_index) v: u32) -> ScreenOut {
    let xy = vec2<f32>(f32((v << 1u) & 2u), f32(v & 2u)) * 2.0 - 1.0;
    var out: ScreenOut;
    out.clip = vec4<f32>(xy, 0.0, 1.0);
    out.ndc = xy;
    return out;
}

struct SurfaceFrag {
    @location(0) colour: vec4<f32>,
    @builtin(frag_depth) depth: f32,
};

// Most steps of the march to the surface, and through the liquid behind it.
const MARCH_STEPS: i32 = 384;
const THICKNESS_STEPS: i32 = 96;

// The liquid surface φ = 0 seen through this pixel: marched from where the ray enters the level
// set's node box in steps of the local φ (at least a quarter node, as φ is a distance only near
// the surface), refined by bisection, shaded in the water material with its normal from φ's
// gradient and its opacity from the path the ray then runs inside the liquid. Pixels whose ray
// misses the liquid are discarded; the depth written is the hit's, so solids in front hide it.
@fragment
fn surface_fs(in: ScreenOut) -> SurfaceFrag {
    let near4 = view.inv_view_proj * vec4<f32>(in.ndc, 0.0, 1.0);
    let far4 = view.inv_view_proj * vec4<f32>(in.ndc, 1.0, 1.0);
    let ro = near4.xyz / near4.w;
    let rd = normalize(far4.xyz / far4.w - ro);
    let h = view.phi_origin.w;
    let lo = view.phi_origin.xyz;
    let hi = lo + h * (vec3<f32>(view.phi_nodes.xyz) - 1.0);
    // The slab test against the node box (a zero direction component gives ±inf, which works).
    let inv = 1.0 / rd;
    let ta = (lo - ro) * inv;
    let tb = (hi - ro) * inv;
    let t_in = max(max(min(ta.x, tb.x), min(ta.y, tb.y)), max(min(ta.z, tb.z), 0.0));
    let t_out = min(min(max(ta.x, tb.x), max(ta.y, tb.y)), max(ta.z, tb.z));
    if t_in >= t_out {
        discard;
    }
    var t = t_in;
    var d = phi_at(ro + rd * t);
    var hit = d < 0.0;
    var i = 0;
    loop {
        if hit || i >= MARCH_STEPS || t > t_out {
            break;
        }
        let before = t;
        t = t + max(0.8 * d, 0.25 * h);
        d = phi_at(ro + rd * t);
        if d < 0.0 {
            // Bisect the crossing between the last two samples.
            var a = before;
            var b = t;
            for (var k = 0; k < 6; k = k + 1) {
                let m = 0.5 * (a + b);
                if phi_at(ro + rd * m) < 0.0 {
                    b = m;
                } else {
                    a = m;
                }
            }
            t = b;
            hit = true;
        }
        i = i + 1;
    }
    if !hit || t > t_out {
        discard;
    }
    let p = ro + rd * t;
    let e = 0.5 * h;
    let grad = vec3<f32>(
        phi_at(p + vec3<f32>(e, 0.0, 0.0)) - phi_at(p - vec3<f32>(e, 0.0, 0.0)),
        phi_at(p + vec3<f32>(0.0, e, 0.0)) - phi_at(p - vec3<f32>(0.0, e, 0.0)),
        phi_at(p + vec3<f32>(0.0, 0.0, e)) - phi_at(p - vec3<f32>(0.0, 0.0, e)),
    );
    var n = normalize(grad + vec3<f32>(0.0, 1e-9, 0.0));
    let v = -rd;
    if dot(n, v) < 0.0 {
        n = -n;
    }
    // The path inside the liquid behind the surface, in steps of one node.
    var s = t;
    for (var k = 0; k < THICKNESS_STEPS; k = k + 1) {
        s = s + h;
        if s > t_out || phi_at(ro + rd * s) > 0.0 {
            break;
        }
    }
    let path = (min(s, t_out) - t) / max(view.water.y, 1e-6);
    var colour = water_path(n, v, path);
    colour.a = colour.a * view.water.x;
    let clip = view.view_proj * vec4<f32>(p, 1.0);
    var out: SurfaceFrag;
    out.colour = colour;
    out.depth = clip.z / clip.w;
    return out;
}
