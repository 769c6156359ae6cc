// Obstacles: φ_s at the grid nodes, each face's open fraction and solid velocity, and the particle constraint.
//
// Twin: surge_cpu::solid::SolidField (update, constrain_particles) with the geometry of
// surge_core::obstacle (ShapeSdf::eval, SolidState, face_open_fraction), written operation for
// operation in the same f32 order. The records (surge_core::gpu_obstacle::GpuObstacle) hold both
// poses of the substep and its rigid motion; every grid entry sees the solid at the substep's end.
// All entry points share one bind group layout (bindings 0-11); each uses a subset.
// - `nodes`: node_phi[i + (nx+1)(j + (ny+1)k)] = φ of the union at node (i, j, k)·Δx, metres.
// - `faces`: open[f] ∈ {0} ∪ [min_open, 1] (0 on the domain walls), solid_velocity[f] = the
//   nearest obstacle's velocity component at the face centre on faces not fully open while
//   anything moves (0 elsewhere), m/s. Reads node_phi.
// - `constrain`: per particle of the chunk, the path check from previous (before advection) to
//   positions (after it) in each obstacle's frame, the push-out along ∇φ_s, the domain clamp, and
//   atomicAdd of status[STATUS_PARTICLES_IN_SOLID] for a particle still inside a solid or outside.
// - `most_in_solid` (one thread, after `constrain`): status[STATUS_MOST_IN_SOLID] = max of itself and the
//   substep's count (the host clears the count before each substep).

struct Obstacle {
    kind: vec4<u32>,   // shape (SHAPE_*), cylinder axis, moving, 0
    shape: vec4<f32>,  // box half extents; sphere radius (x); cylinder radius (x), half height (y);
                       // mesh: local position of lattice node 0 (xyz), node spacing (w)
    lattice: vec4<u32>, // mesh: nodes along x, y, z, offset of its values in mesh_values
    inv_rot1_x: vec4<f32>, // columns of R1ᵀ (world to local at the substep's end)
    inv_rot1_y: vec4<f32>,
    inv_rot1_z: vec4<f32>,
    rot1_x: vec4<f32>,     // columns of R1 (local to world)
    rot1_y: vec4<f32>,
    rot1_z: vec4<f32>,
    trans1: vec4<f32>,
    inv_rot0_x: vec4<f32>, // columns of R0ᵀ (world to local at the substep's start)
    inv_rot0_y: vec4<f32>,
    inv_rot0_z: vec4<f32>,
    trans0: vec4<f32>,
    motion_a_x: vec4<f32>, // columns of A: v(x) = A·(x − trans1) + b
    motion_a_y: vec4<f32>,
    motion_a_z: vec4<f32>,
    motion_b: vec4<f32>,
}

struct SolidInfo {
    count: u32,     // obstacles
    moving: u32,    // 1 when any obstacle moves this substep
    min_open: f32,  // open fractions below it are closed
    margin: f32,    // clearance of the particle constraint, cells
}

const SHAPE_BOX: u32 = 0u;
const SHAPE_SPHERE: u32 = 1u;
const SHAPE_CYLINDER: u32 = 2u;
const SHAPE_MESH: u32 = 3u;
const FACE_INFLATE: f32 = 1e-3;      // surge_core::obstacle::FACE_INFLATE
const WALL_MARGIN: f32 = 1e-3;       // surge_cpu::advect::WALL_MARGIN
const PUSH_ITERATIONS: u32 = 8u;     // surge_cpu::solid::PUSH_ITERATIONS
const BISECTIONS: u32 = 8u;          // surge_cpu::solid::BISECTIONS
const STATUS_PARTICLES_IN_SOLID: u32 = 4u; // u32 count of particles left in a solid or outside, this substep
const STATUS_MOST_IN_SOLID: u32 = 5u;      // u32 largest such count of any substep of the frame
const FAR: f32 = 3.4028235e38;       // φ of no obstacle (the CPU's f32::INFINITY only ever loses a min)

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<uniform> info: SolidInfo;
@group(0) @binding(2) var<storage, read> obstacles: array<Obstacle>;
@group(0) @binding(3) var<storage, read_write> node_phi: array<f32>;
@group(0) @binding(4) var<storage, read_write> open: array<f32>;
@group(0) @binding(5) var<storage, read_write> solid_velocity: array<f32>;
@group(0) @binding(6) var<storage, read_write> positions: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> previous: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> status: array<atomic<u32>>;
@group(0) @binding(9) var<uniform> chunk: Chunk;
@group(0) @binding(10) var<storage, read> ids: array<u32>;
@group(0) @binding(11) var<storage, read> mesh_values: array<f32>; // every mesh's φ lattice, x fastest

// glam's Mat3 · Vec3 (columns c): (c.x·v.x + c.y·v.y) + c.z·v.z, component by component.
fn mat_mul(cx: vec4<f32>, cy: vec4<f32>, cz: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    return (cx.xyz * v.x + cy.xyz * v.y) + cz.xyz * v.z;
}

fn len3(v: vec3<f32>) -> f32 {
    return sqrt((v.x * v.x + v.y * v.y) + v.z * v.z);
}

// Local coordinates of world x at the substep's end (Pose::to_local).
fn to_local1(o: u32, x: vec3<f32>) -> vec3<f32> {
    let ob = obstacles[o];
    return mat_mul(ob.inv_rot1_x, ob.inv_rot1_y, ob.inv_rot1_z, x - ob.trans1.xyz);
}

fn to_local0(o: u32, x: vec3<f32>) -> vec3<f32> {
    let ob = obstacles[o];
    return mat_mul(ob.inv_rot0_x, ob.inv_rot0_y, ob.inv_rot0_z, x - ob.trans0.xyz);
}

fn to_world1(o: u32, l: vec3<f32>) -> vec3<f32> {
    let ob = obstacles[o];
    return mat_mul(ob.rot1_x, ob.rot1_y, ob.rot1_z, l) + ob.trans1.xyz;
}

// φ of a mesh's lattice at local point l (MeshSdf::eval): trilinear inside the lattice; outside it, φ at the
// nearest lattice point plus the distance to it.
fn mesh_eval(ob: Obstacle, l: vec3<f32>) -> f32 {
    let n = ob.lattice.xyz;
    let h = ob.shape.w;
    let g = (l - ob.shape.xyz) / h;
    let top = vec3<f32>(n - vec3<u32>(1u));
    let gc = clamp(g, vec3<f32>(0.0), top);
    let extra = len3(g - gc) * h;
    let base = min(floor(gc), top - vec3<f32>(1.0));
    let f = gc - base;
    let b = vec3<u32>(base);
    let o = ob.lattice.w;
    let i00 = o + b.x + n.x * (b.y + n.y * b.z);
    let sy = n.x;
    let sz = n.x * n.y;
    let x00 = mix_exact(mesh_values[i00], mesh_values[i00 + 1u], f.x);
    let x10 = mix_exact(mesh_values[i00 + sy], mesh_values[i00 + sy + 1u], f.x);
    let x01 = mix_exact(mesh_values[i00 + sz], mesh_values[i00 + sz + 1u], f.x);
    let x11 = mix_exact(mesh_values[i00 + sy + sz], mesh_values[i00 + sy + sz + 1u], f.x);
    return mix_exact(mix_exact(x00, x10, f.y), mix_exact(x01, x11, f.y), f.z) + extra;
}

// a + (b − a)·t, the twin's lerp (WGSL's mix may be evaluated as a·(1 − t) + b·t).
fn mix_exact(a: f32, b: f32, t: f32) -> f32 {
    return a + (b - a) * t;
}

// Signed distance of obstacle o's shape at local point l, metres (ShapeSdf::eval).
fn shape_eval(o: u32, l: vec3<f32>) -> f32 {
    let ob = obstacles[o];
    let kind = ob.kind.x;
    if kind == SHAPE_MESH {
        return mesh_eval(ob, l);
    }
    if kind == SHAPE_BOX {
        let q = abs(l) - ob.shape.xyz;
        return len3(max(q, vec3<f32>(0.0))) + min(max(q.x, max(q.y, q.z)), 0.0);
    }
    if kind == SHAPE_SPHERE {
        return len3(l) - ob.shape.x;
    }
    let a = l[ob.kind.y];
    let radial = sqrt(max(((l.x * l.x + l.y * l.y) + l.z * l.z) - a * a, 0.0)) - ob.shape.x;
    let along = abs(a) - ob.shape.y;
    let px = max(radial, 0.0);
    let py = max(along, 0.0);
    return sqrt(px * px + py * py) + min(max(radial, along), 0.0);
}

// (φ of the union at world x at the substep's end, nearest obstacle) (SolidState::nearest).
fn nearest(x: vec3<f32>) -> vec2<f32> {
    var best = FAR;
    var which = 0u;
    for (var o = 0u; o < info.count; o++) {
        let d = shape_eval(o, to_local1(o, x));
        if d < best {
            best = d;
            which = o;
        }
    }
    return vec2<f32>(best, f32(which));
}

fn phi(x: vec3<f32>) -> f32 {
    return nearest(x).x;
}

// Velocity of the nearest obstacle's material at x, m/s (SolidState::velocity).
fn solid_velocity_at(x: vec3<f32>) -> vec3<f32> {
    if info.count == 0u {
        return vec3<f32>(0.0);
    }
    let ob = obstacles[u32(nearest(x).y)];
    if ob.kind.z == 0u {
        return vec3<f32>(0.0);
    }
    return mat_mul(ob.motion_a_x, ob.motion_a_y, ob.motion_a_z, x - ob.trans1.xyz) + ob.motion_b.xyz;
}

// Unit outward normal of the union at x by central differences of step h (SolidState::gradient).
fn gradient(x: vec3<f32>, h: f32) -> vec3<f32> {
    let ex = vec3<f32>(h, 0.0, 0.0);
    let ey = vec3<f32>(0.0, h, 0.0);
    let ez = vec3<f32>(0.0, 0.0, h);
    let g = vec3<f32>(phi(x + ex) - phi(x - ex), phi(x + ey) - phi(x - ey), phi(x + ez) - phi(x - ez));
    let rcp = 1.0 / len3(g);
    // try_normalize: a finite, positive reciprocal length, else +y.
    if rcp > 0.0 && rcp <= FAR {
        return g * rcp;
    }
    return vec3<f32>(0.0, 1.0, 0.0);
}

// Fraction of segment [a, b] where the level set is negative (fraction_inside_1d).
fn inside_1d(a: f32, b: f32) -> f32 {
    let ia = a < 0.0;
    let ib = b < 0.0;
    if ia && ib {
        return 1.0;
    }
    if ia {
        return a / (a - b);
    }
    if ib {
        return b / (b - a);
    }
    return 0.0;
}

// The corners rotated so that r[0] is corner `start`.
fn rotated(p: vec4<f32>, start: u32) -> vec4<f32> {
    return vec4<f32>(p[start % 4u], p[(start + 1u) % 4u], p[(start + 2u) % 4u], p[(start + 3u) % 4u]);
}

// Fraction of a face inside the solid from φ at its corners in cyclic order (face_fraction_inside).
fn fraction_inside(p: vec4<f32>) -> f32 {
    var inside = 0u;
    for (var n = 0u; n < 4u; n++) {
        inside += select(0u, 1u, p[n] < 0.0);
    }
    if inside == 4u {
        return 1.0;
    }
    if inside == 3u {
        var s = 0u;
        for (var n = 3u; n < 4u; n--) {
            if p[n] >= 0.0 { s = n; }
        }
        let r = rotated(p, s);
        let a = 1.0 - inside_1d(r[0], r[3]);
        let b = 1.0 - inside_1d(r[0], r[1]);
        return 1.0 - 0.5 * a * b;
    }
    if inside == 2u {
        var s = 0u;
        for (var n = 3u; n < 4u; n--) {
            if p[n] < 0.0 && p[(n + 1u) % 4u] >= 0.0 { s = n; }
        }
        let r = rotated(p, s);
        if r[2] < 0.0 {
            if ((r[0] + r[1]) + r[2]) + r[3] < 0.0 {
                let c1 = (1.0 - inside_1d(r[0], r[1])) * (1.0 - inside_1d(r[2], r[1]));
                let c3 = (1.0 - inside_1d(r[0], r[3])) * (1.0 - inside_1d(r[2], r[3]));
                return 1.0 - 0.5 * (c1 + c3);
            }
            let c0 = inside_1d(r[0], r[1]) * inside_1d(r[0], r[3]);
            let c2 = inside_1d(r[2], r[1]) * inside_1d(r[2], r[3]);
            return 0.5 * (c0 + c2);
        }
        return 0.5 * (inside_1d(r[0], r[1]) + inside_1d(r[3], r[2]));
    }
    if inside == 1u {
        var s = 0u;
        for (var n = 3u; n < 4u; n--) {
            if p[n] < 0.0 { s = n; }
        }
        let r = rotated(p, s);
        return 0.5 * inside_1d(r[0], r[1]) * inside_1d(r[0], r[3]);
    }
    return 0.0;
}

fn node_at(c: vec3<u32>) -> f32 {
    let mx = params.dims.x + 1u;
    let my = params.dims.y + 1u;
    return node_phi[c.x + mx * (c.y + my * c.z)];
}

@compute @workgroup_size(WG)
fn nodes(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = thread_index(gid);
    let m = params.dims.xyz + vec3<u32>(1u);
    if n >= m.x * m.y * m.z {
        return;
    }
    let c = vec3<u32>(n % m.x, (n / m.x) % m.y, n / (m.x * m.y));
    node_phi[n] = phi(vec3<f32>(c) * params.dx);
}

@compute @workgroup_size(WG)
fn faces(@builtin(global_invocation_id) gid: vec3<u32>) {
    let f = thread_index(gid);
    if f >= params.face_counts.w {
        return;
    }
    let axis = face_axis_of(params.face_counts, f);
    let fc = face_coords_of(params.dims, params.face_counts, f, axis);
    if fc[axis] == 0u || fc[axis] == params.dims[axis] {
        open[f] = 0.0;
        solid_velocity[f] = 0.0;
        return;
    }
    let a = (axis + 1u) % 3u;
    let b = (axis + 2u) % 3u;
    var c10 = fc;
    c10[a] += 1u;
    var c11 = c10;
    c11[b] += 1u;
    var c01 = fc;
    c01[b] += 1u;
    let e = FACE_INFLATE * params.dx;
    let p = vec4<f32>(node_at(fc) - e, node_at(c10) - e, node_at(c11) - e, node_at(c01) - e);
    let w = clamp(1.0 - fraction_inside(p), 0.0, 1.0);
    let w_open = select(w, 0.0, w < info.min_open);
    open[f] = w_open;
    var us = 0.0;
    if info.moving != 0u && w_open < 1.0 {
        let x = (face_offset(axis) + vec3<f32>(fc)) * params.dx;
        us = solid_velocity_at(x)[axis];
    }
    solid_velocity[f] = us;
}

// φ of obstacle o's shape along its path at parameter s: l0 + (l1 − l0)·s.
fn path_eval(o: u32, l0: vec3<f32>, l1: vec3<f32>, s: f32) -> f32 {
    return shape_eval(o, l0 + (l1 - l0) * s);
}

@compute @workgroup_size(WG)
fn constrain(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = thread_index(gid);
    // chunk.count is the chunk's capacity; params.particle_count the live particles (emitters, sinks).
    if p >= chunk.count || chunk.first + p >= params.particle_count {
        return;
    }
    let dx = params.dx;
    let margin = info.margin * dx;
    let x0 = previous[p].xyz;
    var x = positions[p].xyz;
    for (var o = 0u; o < info.count; o++) {
        let l0 = to_local0(o, x0);
        let l1 = to_local1(o, x);
        let phi0 = shape_eval(o, l0);
        let len = len3(l1 - l0);
        // Already in contact (the push-out handles it), or the whole path is clear (see the twin).
        if phi0 < margin || phi0 > 2.0 * len + margin {
            continue;
        }
        let steps = max(u32(ceil(len / (0.5 * dx))), 1u);
        var hit = 0u;
        for (var s = 1u; s <= steps; s++) {
            if path_eval(o, l0, l1, f32(s) / f32(steps)) < margin {
                hit = s;
                break;
            }
        }
        if hit == 0u {
            continue;
        }
        var clear_s = f32(hit - 1u) / f32(steps);
        var blocked = f32(hit) / f32(steps);
        for (var i = 0u; i < BISECTIONS; i++) {
            let mid = 0.5 * (clear_s + blocked);
            if path_eval(o, l0, l1, mid) < margin {
                blocked = mid;
            } else {
                clear_s = mid;
            }
        }
        x = to_world1(o, l0 + (l1 - l0) * clear_s);
    }
    let ext = vec3<f32>(params.dims.xyz) * dx;
    let wall = WALL_MARGIN * dx;
    let lo = vec3<f32>(wall);
    let hi = ext - vec3<f32>(wall);
    x = clamp(x, lo, hi);
    for (var i = 0u; i < PUSH_ITERATIONS; i++) {
        let d = phi(x);
        if d >= margin {
            break;
        }
        let n = gradient(x, 0.25 * dx);
        x = clamp(x + n * ((margin - d) + 0.1 * margin), lo, hi);
    }
    positions[p] = vec4<f32>(x, positions[p].w);
    if phi(x) < 0.0 || any(x < vec3<f32>(0.0)) || any(x > ext) {
        atomicAdd(&status[STATUS_PARTICLES_IN_SOLID], 1u);
    }
}

@compute @workgroup_size(1)
fn most_in_solid() {
    atomicMax(&status[STATUS_MOST_IN_SOLID], atomicLoad(&status[STATUS_PARTICLES_IN_SOLID]));
}
