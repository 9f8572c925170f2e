//! A uniform 2-D grid of object ids, the spatial index of the scene.
//!
//! 1. Every object gives its id and its axis-aligned footprint (local metres).
//! 2. Each grid cell lists the ids whose footprint overlaps it (compressed rows: one
//!    `starts` array and one `items` array, no per-cell allocation).
//! 3. Queries return the ids of one cell; callers test the exact geometry.

/// Footprint of an object: `[min_x, min_y, max_x, max_y]` in local metres.
pub type Bbox = [f64; 4];

/// A uniform grid index over a rectangle.
#[derive(Debug, Clone, Default)]
pub struct GridIndex {
    /// Cell side, metres.
    pub cell_m: f64,
    /// Local x of the grid's left (west) edge, metres.
    pub x0: f64,
    /// Local y of the grid's bottom (south) edge, metres.
    pub y0: f64,
    /// Number of cells along x.
    pub nx: usize,
    /// Number of cells along y.
    pub ny: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl GridIndex {
    /// Indexes `objects` (id, footprint) over `[x0, x0 + w] x [y0, y0 + h]`; footprints
    /// beyond the rectangle are clipped to its border cells.
    pub fn build(x0: f64, y0: f64, w: f64, h: f64, cell_m: f64, objects: &[(u32, Bbox)]) -> Self {
        let cell_m = cell_m.max(1e-3);
        let nx = ((w / cell_m).ceil() as usize).max(1);
        let ny = ((h / cell_m).ceil() as usize).max(1);
        let mut g = GridIndex { cell_m, x0, y0, nx, ny, starts: vec![0; nx * ny + 1], items: Vec::new() };
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for &(id, b) in objects {
            let (i0, j0) = g.clamp_cell(b[0], b[1]);
            let (i1, j1) = g.clamp_cell(b[2], b[3]);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    pairs.push(((j * nx + i) as u32, id));
                }
            }
        }
        pairs.sort_unstable();
        for &(c, _) in &pairs {
            g.starts[c as usize + 1] += 1;
        }
        for k in 0..nx * ny {
            g.starts[k + 1] += g.starts[k];
        }
        g.items = pairs.into_iter().map(|(_, id)| id).collect();
        g
    }
    /// The cell holding `(x, y)`, clamped into the grid.
    #[inline]
    pub fn clamp_cell(&self, x: f64, y: f64) -> (usize, usize) {
        let i = ((x - self.x0) / self.cell_m).floor().clamp(0.0, (self.nx - 1) as f64) as usize;
        let j = ((y - self.y0) / self.cell_m).floor().clamp(0.0, (self.ny - 1) as f64) as usize;
        (i, j)
    }
    /// The cell holding `(x, y)`, or `None` outside the grid.
    #[inline]
    pub fn cell(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let fi = ((x - self.x0) / self.cell_m).floor();
        let fj = ((y - self.y0) / self.cell_m).floor();
        if fi < 0.0 || fj < 0.0 || fi >= self.nx as f64 || fj >= self.ny as f64 {
            return None;
        }
        Some((fi as usize, fj as usize))
    }
    /// Ids listed in cell `(i, j)`.
    #[inline]
    pub fn in_cell(&self, i: usize, j: usize) -> &[u32] {
        let k = j * self.nx + i;
        &self.items[self.starts[k] as usize..self.starts[k + 1] as usize]
    }
    /// Ids whose footprint may contain `(x, y)` (empty outside the grid).
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> &[u32] {
        match self.cell(x, y) {
            Some((i, j)) => self.in_cell(i, j),
            None => &[],
        }
    }
    /// Ids (possibly repeated) listed in the cells overlapping `b`.
    pub fn in_box(&self, b: Bbox) -> Vec<u32> {
        let (i0, j0) = self.clamp_cell(b[0], b[1]);
        let (i1, j1) = self.clamp_cell(b[2], b[3]);
        let mut out = Vec::new();
        for j in j0..=j1 {
            for i in i0..=i1 {
                out.extend_from_slice(self.in_cell(i, j));
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_objects_by_cell() {
        let objs = vec![(0, [1.0, 1.0, 2.0, 2.0]), (1, [5.0, 5.0, 9.0, 6.0])];
        let g = GridIndex::build(0.0, 0.0, 10.0, 10.0, 2.0, &objs);
        assert_eq!(g.at(1.5, 1.5), &[0]);
        assert_eq!(g.at(8.5, 5.5), &[1]);
        assert!(g.at(8.5, 9.5).is_empty());
        assert!(g.at(-1.0, 1.0).is_empty());
        assert_eq!(g.in_box([0.0, 0.0, 10.0, 10.0]), vec![0, 1]);
    }
}
