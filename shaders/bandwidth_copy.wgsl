// Bandwidth copy: dst[i] = src[i] over two large buffers of vec4<u32>, the yardstick `surge bench` measures device memory bandwidth with.
//
// One 16-byte element per thread, 1D or 2D dispatch (thread_index of the prelude), bound-checked
// against the destination's length, so every byte of src is read once and every byte of dst written
// once: 2 × the buffer size of traffic per dispatch. Host side: surge_gpu::bandwidth.

@group(0) @binding(0) var<storage, read> src: array<vec4<u32>>;
@group(0) @binding(1) var<storage, read_write> dst: array<vec4<u32>>;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = thread_index(gid);
    if i >= arrayLength(&dst) {
        return;
    }
    dst[i] = src[i];
}
