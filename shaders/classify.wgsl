// Pass 4, classify: a cell is FLUID when its particle bin is non-empty, else AIR (u32 cell types).
//
// A scene with obstacles runs solid_grid.wgsl's `classify` instead, so no cell is SOLID here; the
// domain walls lie outside the grid and every pass treats them as solid itself (twin: surge_cpu::classify::classify_cells).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cell_count: array<u32>;
@group(0) @binding(2) var<storage, read_write> cell_type: array<u32>;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = thread_index(gid);
    if c >= params.dims.w {
        return;
    }
    cell_type[c] = select(CELL_AIR, CELL_FLUID, cell_count[c] > 0u);
}
