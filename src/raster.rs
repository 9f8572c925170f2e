//! A plain row-major raster, the currency of the overhead stages.
//!
//! Row 0 is the northern (top) row, column 0 the western one; `get(col, row)`.

use serde::{Deserialize, Serialize};

/// A `width x height` grid of `T`, row-major, row 0 at the top.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Grid<T> {
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
    /// The cells, row-major: cell `(c, r)` is at index `r * width + c`.
    pub data: Vec<T>,
}

impl<T: Clone> Grid<T> {
    /// A grid filled with `value`.
    pub fn filled(width: usize, height: usize, value: T) -> Self {
        Grid { width, height, data: vec![value; width * height] }
    }
    /// Wraps existing row-major data; `data.len()` must be `width * height`.
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Self {
        assert_eq!(data.len(), width * height, "grid data length");
        Grid { width, height, data }
    }
    /// The value at column `c`, row `r`.
    #[inline]
    pub fn get(&self, c: usize, r: usize) -> &T {
        &self.data[r * self.width + c]
    }
    /// Mutable access at column `c`, row `r`.
    #[inline]
    pub fn get_mut(&mut self, c: usize, r: usize) -> &mut T {
        &mut self.data[r * self.width + c]
    }
    /// Applies `f` to every cell.
    pub fn map<U: Clone>(&self, f: impl Fn(&T) -> U) -> Grid<U> {
        Grid { width: self.width, height: self.height, data: self.data.iter().map(f).collect() }
    }
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// True when the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

impl Grid<f32> {
    /// The mean of the cells where `mask` holds (summed in `f64`), as a positive scale: at
    /// least 1e-6, and 1 on an empty mask.
    pub fn mean_scale_on(&self, mask: &Grid<bool>) -> f32 {
        self.mean_on(mask).map_or(1.0, |m| m.max(1e-6) as f32)
    }

    /// The mean of the cells where `mask` holds, summed in `f64`; `None` on an empty mask.
    pub fn mean_on(&self, mask: &Grid<bool>) -> Option<f64> {
        let (s, n) = self
            .data
            .iter()
            .zip(&mask.data)
            .filter(|(_, &m)| m)
            .fold((0.0f64, 0usize), |(s, n), (&v, _)| (s + v as f64, n + 1));
        (n > 0).then(|| s / n as f64)
    }
}
