//! The host side of the Krylov solvers' reductions (`shaders/shared/krylov.wgsl`), shared by the
//! pressure solve ([`super::pressure`]) and the viscosity solve ([`super::viscosity`]): which
//! reduction levels a reduction over `n` values runs, the uniform that tells a reduce dispatch its
//! level, and the table from which a gate kernel writes the indirect dispatch arguments.

use surge_core::gpu::WORKGROUP_SIZE;

/// Levels a reduction may need beyond the first: level 1 has ceil(n/256) partials, and levels 1
/// and 2 reduced bring any `u32` count to at most 256 partials, which the single-workgroup kernel
/// that uses the result reduces itself.
pub(crate) const REDUCE_LEVELS: usize = 2;

/// The sizes (partials each reduces) of the middle levels of a reduction over `n` values, in the
/// order they are dispatched: level 1 holds ceil(n/WG) partials, and while a level holds more
/// than WG a reduce dispatch reduces it into the next. At most [`REDUCE_LEVELS`] of them.
pub(crate) fn middle_levels(n: u32) -> impl Iterator<Item = u32> {
    std::iter::successors(Some(n.div_ceil(WORKGROUP_SIZE)), |&size| {
        Some(size.div_ceil(WORKGROUP_SIZE))
    })
    .take_while(|&size| size > WORKGROUP_SIZE)
}

/// The uniform of a reduce dispatch (the shaders' `Level`): `[level, 0, 0, 0]`, the level it
/// reads (1 = the partials of the producing kernel; 0 where a kernel of the same layout reduces
/// nothing).
pub(crate) fn level_uniform(device: &wgpu::Device, label: &str, level: u32) -> wgpu::Buffer {
    crate::alloc::buffer_init(
        device,
        &wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::bytes_of(&[level, 0, 0, 0]),
            usage: wgpu::BufferUsages::UNIFORM,
        },
    )
}

/// A gate table's header and entries: `[entries, 0, 0, 0]`, then per `(threads, tag)` entry the
/// full workgroup counts of `threads` threads and the tag, `[x, y, 1, tag]` (the pressure gate's
/// tag is the entry's condition; the viscosity gate's is 0). The gate copies `x, y, 1` into the
/// entry's indirect arguments while the solve runs and zeros once it stopped.
pub(crate) fn gate_table(entries: &[(u32, u32)]) -> Vec<u32> {
    let mut table = vec![entries.len() as u32, 0, 0, 0];
    for &(threads, tag) in entries {
        let (x, y) = crate::kernel::workgroups(threads);
        table.extend([x, y, 1, tag]);
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn middle_levels_bring_any_count_within_one_workgroup() {
        assert_eq!(middle_levels(1).count(), 0);
        assert_eq!(middle_levels(65_536).count(), 0);
        assert_eq!(middle_levels(65_537).collect::<Vec<_>>(), [257]);
        let most: Vec<_> = middle_levels(u32::MAX).collect();
        assert_eq!(most, [16_777_216, 65_536]);
        assert!(most.len() <= REDUCE_LEVELS);
    }

    #[test]
    fn gate_table_rows_hold_the_full_workgroups() {
        let table = gate_table(&[(256, 0), (257, 3)]);
        assert_eq!(table, [2, 0, 0, 0, 1, 1, 1, 0, 2, 1, 1, 3]);
    }
}
