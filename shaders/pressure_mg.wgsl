// Pass 9, pressure solve by MGPCG: the multigrid V-cycle that preconditions the CG of pressure_pcg.wgsl
// (z = M⁻¹r), and the hierarchy it runs on, built on the GPU at the start of every solve.
//
// Twin: surge_cpu::pressure::mgpcg (read its module docs first): piecewise-constant prolongation P, restriction
// ALPHA·Pᵀ, Galerkin coarse matrices PᵀAP (7-point: the coupling of two coarse unknowns is the sum of the fine
// couplings across their shared face, the diagonal the children's diagonals less twice the couplings inside the
// block), cell classes unknown / Dirichlet / Neumann per level, coarse n = ceil(n/2), red-black Gauss–Seidel
// over-relaxed by OMEGA (2 sweeps red→black before the coarse correction, 2 black→red after, from x = 0).
// Unlike the CPU, the coarsest level (at most WG cells) is not factored exactly: one workgroup runs
// COARSEST_SWEEPS red→black sweeps then as many black→red sweeps from zero in workgroup memory, a palindromic
// sequence, so the preconditioner stays a fixed symmetric positive definite linear operator.
//
// Every level's matrix row is (diag, +x, +y, +z couplings) (`row`). The class is coded in diag: diag > 0 an
// unknown, diag < 0 (−1) Dirichlet, diag = 0 Neumann; couplings are 0 unless both sides are unknowns and across
// the domain faces. A coarse level stores a row as 4 f32 words. Level 0's entries are small integers, packed in
// one u32 per cell (the level's `packed` flag): bits 0..=2 diag (0..=6), bit 3 Dirichlet, bits 4, 5, 6 the +x,
// +y, +z couplings (0 or 1), so the fine level costs 4 bytes a cell, not 16; bits 7..=31 an extra diagonal in
// units of 1/1024 (0 unless the ghost-fluid surface's `mg_diag`, ghost_faces.wgsl, adds its Σ w·(1/θ − 1) after
// fine_matrix, so that the V-cycle smooths and coarsens the ghost-fluid operator). Level 0's matrix is the fine system
// read off the cell types (fine_matrix; the
// classes follow the CPU's rule read off the matrix: a cell that is no unknown is Dirichlet when it neighbours an
// unknown with an air neighbour, else Neumann). Level 0's x is z = scratch.product and its b is r =
// scratch.residual; the coarse levels have their own x and b.
//
// Every kernel is bound to one level (`level` = its dims and the next coarser level's; the coarse slots c* are
// that next level's buffers). Each V-cycle kernel returns at once once scalars[SCALAR_DONE] is set, like the CG
// kernels, so a converged solve does no work in the rest of its recorded iterations.

const SCALAR_DONE: u32 = 4u; // u32: 1 once the iteration stopped
// Over-relaxation of the smoother (surge_cpu mgpcg's SMOOTH_OMEGA).
const OMEGA: f32 = 1.15;
// Scale of the restriction ALPHA·Pᵀ on the Galerkin coarse matrix (surge_cpu mgpcg's OVERCORRECTION).
const ALPHA: f32 = 2.0;
// Sweeps of each direction on the coarsest level (multigrid::COARSEST_SWEEPS on the host).
const COARSEST_SWEEPS: u32 = 16u;

struct Level {
    dims: vec4<u32>,   // this level: nx, ny, nz, cells
    coarse: vec4<u32>, // the next coarser level (cells 0 on the coarsest)
    packed: vec4<u32>, // x: 1 when this level's matrix is level 0's packed u32 one
}

@group(0) @binding(0) var<uniform> level: Level;
@group(0) @binding(1) var<storage, read> cell_type: array<u32>;
@group(0) @binding(2) var<storage, read_write> mat: array<u32>;
@group(0) @binding(3) var<storage, read_write> x: array<f32>;
@group(0) @binding(4) var<storage, read_write> b: array<f32>;
@group(0) @binding(5) var<storage, read_write> cmat: array<u32>;
@group(0) @binding(6) var<storage, read_write> cx: array<f32>;
@group(0) @binding(7) var<storage, read_write> cb: array<f32>;
@group(0) @binding(8) var<storage, read_write> scalars: array<u32>;

var<workgroup> wg_flag: u32;
var<workgroup> wmat: array<vec4<f32>, WG>;
var<workgroup> wx: array<f32, WG>;

fn done() -> bool {
    return scalars[SCALAR_DONE] != 0u;
}

// Row c of this level's matrix: (diag, +x, +y, +z couplings), diag coding the class (see the top).
fn row(c: u32) -> vec4<f32> {
    if level.packed.x != 0u {
        let w = mat[c];
        let d = select(f32(w & 7u) + f32(w >> 7u) * (1.0 / 1024.0), -1.0, (w & 8u) != 0u);
        return vec4<f32>(d, f32((w >> 4u) & 1u), f32((w >> 5u) & 1u), f32((w >> 6u) & 1u));
    }
    let i = 4u * c;
    return vec4<f32>(
        bitcast<f32>(mat[i]),
        bitcast<f32>(mat[i + 1u]),
        bitcast<f32>(mat[i + 2u]),
        bitcast<f32>(mat[i + 3u]),
    );
}

// Diagonal (class code) of row cc of the next coarser level.
fn coarse_diag(cc: u32) -> f32 {
    return bitcast<f32>(cmat[4u * cc]);
}

// (non-solid neighbours, air neighbours) of fine cell c.
fn open_air(c: u32) -> vec2<u32> {
    let d = level.dims;
    let q = cell_coords(d, c);
    var open = 0u;
    var air = 0u;
    var n = cell_neighbours(d, c, q);
    for (var i = 0u; i < 6u; i++) {
        if n[i] != NO_CELL {
            let t = cell_type[n[i]];
            open += select(0u, 1u, t != CELL_SOLID);
            air += select(0u, 1u, t == CELL_AIR);
        }
    }
    return vec2<u32>(open, air);
}

// Whether fine cell n is an unknown with an air neighbour (a Dirichlet contribution to its diagonal).
fn excess(n: u32) -> bool {
    if cell_type[n] != CELL_FLUID {
        return false;
    }
    let oa = open_air(n);
    return oa.x > 0u && oa.y > 0u;
}

// Level 0 (setup): the fine matrix from the cell types, as PoissonSystem::from_cell_types builds it (diag = non-solid
// neighbours, coupling 1 to a fluid neighbour), with the class coded in diag (see the top).
@compute @workgroup_size(WG)
fn fine_matrix(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    let d = level.dims;
    if c >= d.w {
        return;
    }
    let q = cell_coords(d, c);
    if cell_type[c] == CELL_FLUID {
        let oa = open_air(c);
        if oa.x > 0u {
            // A fluid neighbour of an unknown is itself one (it has c as a non-solid neighbour).
            var w = oa.x;
            if q.x + 1u < d.x && cell_type[c + 1u] == CELL_FLUID { w |= 16u; }
            if q.y + 1u < d.y && cell_type[c + d.x] == CELL_FLUID { w |= 32u; }
            if q.z + 1u < d.z && cell_type[c + d.x * d.y] == CELL_FLUID { w |= 64u; }
            mat[c] = w;
            return;
        }
    }
    var dirichlet = false;
    if q.x + 1u < d.x { dirichlet = dirichlet || excess(c + 1u); }
    if q.x > 0u { dirichlet = dirichlet || excess(c - 1u); }
    if q.y + 1u < d.y { dirichlet = dirichlet || excess(c + d.x); }
    if q.y > 0u { dirichlet = dirichlet || excess(c - d.x); }
    if q.z + 1u < d.z { dirichlet = dirichlet || excess(c + d.x * d.y); }
    if q.z > 0u { dirichlet = dirichlet || excess(c - d.x * d.y); }
    mat[c] = select(0u, 8u, dirichlet);
}

// Setup, per coarse cell: class and diagonal of the next level into cb (as coded in diag), from this level's
// matrix. Dirichlet if any child is, else an unknown if any child is one and the block is not closed by itself,
// else Neumann.
@compute @workgroup_size(WG)
fn coarsen_diag(@builtin(global_invocation_id) gid: vec3<u32>) {
    let cc = thread_index(gid);
    let f = level.dims;
    if cc >= level.coarse.w {
        return;
    }
    let p = cell_coords(level.coarse, cc);
    var any_dirichlet = false;
    var any_unknown = false;
    var sum = 0.0;
    var inner = 0.0;
    for (var dk = 0u; dk < 2u; dk++) {
        let k = 2u * p.z + dk;
        for (var dj = 0u; dj < 2u; dj++) {
            let j = 2u * p.y + dj;
            for (var di = 0u; di < 2u; di++) {
                let i = 2u * p.x + di;
                if i >= f.x || j >= f.y || k >= f.z {
                    continue;
                }
                let m = row(cell_index(f, vec3<u32>(i, j, k)));
                if m.x < 0.0 {
                    any_dirichlet = true;
                } else if m.x > 0.0 {
                    any_unknown = true;
                    sum += m.x;
                    // Couplings to the +x, +y, +z neighbour inside the block.
                    if di == 0u && i + 1u < f.x { inner += m.y; }
                    if dj == 0u && j + 1u < f.y { inner += m.z; }
                    if dk == 0u && k + 1u < f.z { inner += m.w; }
                }
            }
        }
    }
    let dg = sum - 2.0 * inner;
    let unknown = !any_dirichlet && any_unknown && dg > 1e-6 * sum;
    var code = 0.0;
    if any_dirichlet {
        code = -1.0;
    } else if unknown {
        code = dg;
    }
    cb[cc] = code;
}

// Σ of this level's +x (axis 0), +y (1) or +z (2) couplings from the children of coarse cell p on its + face.
fn face_sum(p: vec3<u32>, axis: u32) -> f32 {
    let f = level.dims;
    var s = 0.0;
    for (var a = 0u; a < 2u; a++) {
        for (var e = 0u; e < 2u; e++) {
            var q = vec3<u32>(0u);
            if axis == 0u {
                q = vec3<u32>(2u * p.x + 1u, 2u * p.y + a, 2u * p.z + e);
            } else if axis == 1u {
                q = vec3<u32>(2u * p.x + a, 2u * p.y + 1u, 2u * p.z + e);
            } else {
                q = vec3<u32>(2u * p.x + a, 2u * p.y + e, 2u * p.z + 1u);
            }
            if q.x < f.x && q.y < f.y && q.z < f.z {
                let m = row(cell_index(f, q));
                s += select(select(m.w, m.z, axis == 1u), m.y, axis == 0u);
            }
        }
    }
    return s;
}

// Setup, per coarse cell: the next level's matrix (diag from cb, couplings summed across the shared faces where
// both coarse cells are unknowns).
@compute @workgroup_size(WG)
fn coarsen_couplings(@builtin(global_invocation_id) gid: vec3<u32>) {
    let cc = thread_index(gid);
    let cd = level.coarse;
    if cc >= cd.w {
        return;
    }
    let dg = cb[cc];
    var m = vec4<f32>(dg, 0.0, 0.0, 0.0);
    if dg > 0.0 {
        let p = cell_coords(cd, cc);
        if p.x + 1u < cd.x && cb[cc + 1u] > 0.0 { m.y = face_sum(p, 0u); }
        if p.y + 1u < cd.y && cb[cc + cd.x] > 0.0 { m.z = face_sum(p, 1u); }
        if p.z + 1u < cd.z && cb[cc + cd.x * cd.y] > 0.0 { m.w = face_sum(p, 2u); }
    }
    let i = 4u * cc;
    cmat[i] = bitcast<u32>(m.x);
    cmat[i + 1u] = bitcast<u32>(m.y);
    cmat[i + 2u] = bitcast<u32>(m.z);
    cmat[i + 3u] = bitcast<u32>(m.w);
}

// Σ_n coupling·x_n over the six neighbours of cell c (at p, matrix row m) of this level.
fn neighbour_sum(c: u32, p: vec3<u32>, m: vec4<f32>) -> f32 {
    let d = level.dims;
    let sy = d.x;
    let sz = d.x * d.y;
    var s = 0.0;
    if p.x + 1u < d.x { s += m.y * x[c + 1u]; }
    if p.x > 0u { s += row(c - 1u).y * x[c - 1u]; }
    if p.y + 1u < d.y { s += m.z * x[c + sy]; }
    if p.y > 0u { s += row(c - sy).z * x[c - sy]; }
    if p.z + 1u < d.z { s += m.w * x[c + sz]; }
    if p.z > 0u { s += row(c - sz).w * x[c - sz]; }
    return s;
}

// The first half-sweep from x = 0: red unknowns x = OMEGA·b/diag, every other cell 0.
@compute @workgroup_size(WG)
fn smooth_first(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= level.dims.w || done() {
        return;
    }
    let m = row(c);
    let p = cell_coords(level.dims, c);
    var v = 0.0;
    if m.x > 0.0 && ((p.x + p.y + p.z) & 1u) == 0u {
        v = OMEGA * b[c] / m.x;
    }
    x[c] = v;
}

// Half a Gauss–Seidel sweep over the unknowns of `colour` (0 red: i + j + k even), in place (a colour reads only
// the other), over-relaxed by OMEGA.
fn relax(gid: vec3<u32>, colour: u32) {
    let c = thread_index(gid);
    if c >= level.dims.w || done() {
        return;
    }
    let m = row(c);
    let p = cell_coords(level.dims, c);
    if m.x <= 0.0 || ((p.x + p.y + p.z) & 1u) != colour {
        return;
    }
    let xc = x[c];
    x[c] = xc + OMEGA * ((b[c] + neighbour_sum(c, p, m)) / m.x - xc);
}

@compute @workgroup_size(WG)
fn smooth_red(@builtin(global_invocation_id) gid: vec3<u32>) {
    relax(gid, 0u);
}

@compute @workgroup_size(WG)
fn smooth_black(@builtin(global_invocation_id) gid: vec3<u32>) {
    relax(gid, 1u);
}

// Per coarse cell: cb = ALPHA·Σ_children (b − A·x) over the unknown children; 0 off the coarse unknowns.
@compute @workgroup_size(WG)
fn restrict_residual(@builtin(global_invocation_id) gid: vec3<u32>) {
    let cc = thread_index(gid);
    if cc >= level.coarse.w || done() {
        return;
    }
    if coarse_diag(cc) <= 0.0 {
        cb[cc] = 0.0;
        return;
    }
    let f = level.dims;
    let pc = cell_coords(level.coarse, cc);
    var s = 0.0;
    for (var dk = 0u; dk < 2u; dk++) {
        for (var dj = 0u; dj < 2u; dj++) {
            for (var di = 0u; di < 2u; di++) {
                let q = vec3<u32>(2u * pc.x + di, 2u * pc.y + dj, 2u * pc.z + dk);
                if q.x >= f.x || q.y >= f.y || q.z >= f.z {
                    continue;
                }
                let c = cell_index(f, q);
                let m = row(c);
                if m.x > 0.0 {
                    s += b[c] - (m.x * x[c] - neighbour_sum(c, q, m));
                }
            }
        }
    }
    cb[cc] = ALPHA * s;
}

// x += P·(coarse x): every unknown adds its parent's correction (0 under a parent that is no unknown).
@compute @workgroup_size(WG)
fn prolong(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= level.dims.w || done() {
        return;
    }
    if row(c).x > 0.0 {
        let p = cell_coords(level.dims, c);
        x[c] += cx[cell_index(level.coarse, p / 2u)];
    }
}

// One half-sweep of `colour` in workgroup memory (cell c = lid of the coarsest level).
fn coarsest_half(c: u32, p: vec3<u32>, m: vec4<f32>, bc: f32, colour: u32) {
    let d = level.dims;
    if c < d.w && m.x > 0.0 && ((p.x + p.y + p.z) & 1u) == colour {
        let sy = d.x;
        let sz = d.x * d.y;
        var s = 0.0;
        if p.x + 1u < d.x { s += m.y * wx[c + 1u]; }
        if p.x > 0u { s += wmat[c - 1u].y * wx[c - 1u]; }
        if p.y + 1u < d.y { s += m.z * wx[c + sy]; }
        if p.y > 0u { s += wmat[c - sy].z * wx[c - sy]; }
        if p.z + 1u < d.z { s += m.w * wx[c + sz]; }
        if p.z > 0u { s += wmat[c - sz].w * wx[c - sz]; }
        let xc = wx[c];
        wx[c] = xc + OMEGA * ((bc + s) / m.x - xc);
    }
    workgroupBarrier();
}

// One workgroup: the coarsest level (at most WG cells) by COARSEST_SWEEPS red→black sweeps from x = 0, then as many
// black→red ones (a palindrome of symmetric half-sweeps: a fixed symmetric positive definite approximation of
// its inverse).
@compute @workgroup_size(WG)
fn coarsest(@builtin(local_invocation_index) lid: u32) {
    if lid == 0u {
        wg_flag = scalars[SCALAR_DONE];
    }
    if workgroupUniformLoad(&wg_flag) != 0u {
        return;
    }
    let d = level.dims;
    let c = lid;
    var m = vec4<f32>(0.0);
    var bc = 0.0;
    if c < d.w {
        m = row(c);
        bc = b[c];
    }
    let p = cell_coords(d, c);
    wmat[c] = m;
    wx[c] = 0.0;
    workgroupBarrier();
    for (var s = 0u; s < COARSEST_SWEEPS; s++) {
        coarsest_half(c, p, m, bc, 0u);
        coarsest_half(c, p, m, bc, 1u);
    }
    for (var s = 0u; s < COARSEST_SWEEPS; s++) {
        coarsest_half(c, p, m, bc, 1u);
        coarsest_half(c, p, m, bc, 0u);
    }
    if c < d.w {
        x[c] = wx[c];
    }
}
