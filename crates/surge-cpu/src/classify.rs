//! Pass 4: classify cells as fluid (holds a particle), air or solid.
//!
//! The domain walls lie outside the grid and are treated as solid by every pass; obstacles inside
//! the domain arrive in a later release, so no cell inside is solid yet.

use rayon::prelude::*;
use surge_core::CellType;

use crate::bin::CellBins;

/// Marks each cell fluid when its bin holds a particle, else air.
pub fn classify_cells(bins: &CellBins, cell_type: &mut [CellType]) {
    cell_type.par_iter_mut().enumerate().for_each(|(c, t)| {
        *t = if bins.count(c) > 0 {
            CellType::Fluid
        } else {
            CellType::Air
        };
    });
}
