// Surface passes' shared header: the `Surface` uniform block at binding 0 and the bin and node helpers of surface_bin, surface_phi and surface_mesh.wgsl.
//
// Prepended after common.wgsl to every `surface_*.wgsl` (`surge_gpu::shader::surface_module`);
// `Surface` matches surge_core::gpu_surface::GpuSurfaceParams (checked by the `shaders` test).

struct Surface {
    nodes: vec4<u32>,           // sample nodes nx, ny, nz, count
    bins: vec4<u32>,            // bins bx, by, bz, count
    origin_spacing: vec4<f32>,  // node (0,0,0), m; node spacing h, m
    domain_radius: vec4<f32>,   // domain box extent, m; particle radius r, m
    bin_size_kernel: vec4<f32>, // bin edge per axis, m; kernel radius R, m
    particle_count: u32,
    smoothing: u32,             // passes of surface_smooth.wgsl's filter (recorded by the host)
    keep: f32,                  // m: the filtered φ is capped at the raw φ + keep (surface_smooth.wgsl)
    smoothing_weight: f32,      // the filter's neighbour weight w: (w, 1 − 2w, w)
}

@group(0) @binding(0) var<uniform> surface: Surface;

// Bin coordinate along `axis`: floor(x / edge) clamped into [0, n − 1], as Rust's
// `(c.max(0.0) as usize).min(n − 1)` does (NaN → 0, +Inf → n − 1).
fn bin_coord(x: f32, axis: u32) -> u32 {
    let c = floor(x / surface.bin_size_kernel[axis]);
    let g = select(0.0, c, c > 0.0);
    return min(u32(min(g, 4294967040.0)), surface.bins[axis] - 1u);
}

// Sample node `n`'s coordinates (x fastest).
fn node_coords(n: u32) -> vec3<u32> {
    let nx = surface.nodes.x;
    let ny = surface.nodes.y;
    return vec3<u32>(n % nx, (n / nx) % ny, n / (nx * ny));
}

fn node_index(c: vec3<u32>) -> u32 {
    return c.x + surface.nodes.x * (c.y + surface.nodes.y * c.z);
}

// World position of the node at `c`, m.
fn node_position(c: vec3<u32>) -> vec3<f32> {
    return surface.origin_spacing.xyz + surface.origin_spacing.w * vec3<f32>(c);
}
