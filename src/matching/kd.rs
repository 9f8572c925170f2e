//! The map k-d tree, built once per map and shared by every matcher.
//!
//! 1. Tree positions are kept as `[easting, northing]` in a `Vec` (index = tree index in the
//!    constellation).
//! 2. A `kiddo` immutable k-d tree over them answers nearest-neighbour and radius queries.
//! 3. Nearest-tree queries go to an exact look-up raster ([`NearestCells`]) built on the
//!    first such query (or by [`TreeIndex::prepare_nearest`]); points outside it ask the
//!    k-d tree.
//! 4. An empty map has no k-d tree; every query then returns nothing.

use std::sync::OnceLock;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::cells::NearestCells;

/// Map tree positions plus their k-d tree.
pub struct TreeIndex {
    pts: Vec<[f64; 2]>,
    kd: Option<ImmutableKdTree<f64, 2>>,
    cells: OnceLock<Option<NearestCells>>,
    spacing: OnceLock<f64>,
}

/// Trees sampled for [`TreeIndex::spacing`].
const SPACING_SAMPLES: usize = 2000;
/// Neighbours farther than this do not count for [`TreeIndex::spacing`], metres.
const SPACING_REACH_M: f64 = 10.0;

impl std::fmt::Debug for TreeIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "TreeIndex({} trees)", self.pts.len())
    }
}

impl TreeIndex {
    /// Builds the index over `pts` (non-finite points must be removed by the caller).
    pub fn new(pts: Vec<[f64; 2]>) -> TreeIndex {
        let kd = if pts.is_empty() { None } else { ImmutableKdTree::new_from_slice(&pts).ok() };
        TreeIndex { pts, kd, cells: OnceLock::new(), spacing: OnceLock::new() }
    }
    /// Median distance from a tree to its nearest neighbour, metres, over up to 2000 trees
    /// sampled evenly (neighbours beyond 10 m ignored; infinite when no tree has one).
    pub fn spacing(&self) -> f64 {
        *self.spacing.get_or_init(|| {
            let step = self.pts.len().div_ceil(SPACING_SAMPLES).max(1);
            let mut d: Vec<f64> = (0..self.pts.len())
                .step_by(step)
                .filter_map(|i| {
                    let near = self.within(self.pts[i], SPACING_REACH_M).into_iter();
                    near.filter(|x| x.0 != i).map(|x| x.1).reduce(f64::min)
                })
                .collect();
            if d.is_empty() {
                return f64::INFINITY;
            }
            let mid = d.len() / 2;
            *d.select_nth_unstable_by(mid, f64::total_cmp).1
        })
    }
    /// Builds the nearest-tree raster now rather than on the first query.
    pub fn prepare_nearest(&self) -> Option<&NearestCells> {
        self.cells.get_or_init(|| NearestCells::build(&self.pts, self.kd.as_ref()?)).as_ref()
    }
    /// Number of trees.
    pub fn len(&self) -> usize {
        self.pts.len()
    }
    /// True if the map has no trees.
    pub fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }
    /// The tree positions.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.pts
    }
    /// Position of tree `i`.
    #[inline]
    pub fn point(&self, i: usize) -> [f64; 2] {
        self.pts[i]
    }
    /// Nearest tree to `p`: `(index, distance in metres)`.
    #[inline]
    pub fn nearest(&self, p: [f64; 2]) -> Option<(usize, f64)> {
        self.nearest_sq(p).map(|(i, d2)| (i, d2.sqrt()))
    }
    /// Nearest tree to `p`: `(index, squared distance)`.
    #[inline]
    pub fn nearest_sq(&self, p: [f64; 2]) -> Option<(usize, f64)> {
        if let Some(hit) = self.prepare_nearest().and_then(|c| c.nearest_sq(p)) {
            return Some(hit);
        }
        self.nearest_kd(p)
    }
    /// Nearest tree to `p` from the k-d tree alone: `(index, squared distance)`.
    pub fn nearest_kd(&self, p: [f64; 2]) -> Option<(usize, f64)> {
        let kd = self.kd.as_ref()?;
        let r = kd.query(&p).nearest_one::<SquaredEuclidean<f64>>().execute();
        Some((r.item as usize, r.distance))
    }
    /// All trees within `radius` metres of `p`, unsorted: `(index, distance)`.
    pub fn within(&self, p: [f64; 2], radius: f64) -> Vec<(usize, f64)> {
        let Some(kd) = self.kd.as_ref() else {
            return Vec::new();
        };
        kd.query(&p)
            .within::<SquaredEuclidean<f64>>(radius * radius)
            .unsorted()
            .execute()
            .into_iter()
            .map(|r| (r.item as usize, r.distance.sqrt()))
            .collect()
    }
    /// Number of trees within `radius` of `p`.
    pub fn count_within(&self, p: [f64; 2], radius: f64) -> usize {
        self.within(p, radius).len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_and_within_agree_with_brute_force() {
        let pts: Vec<[f64; 2]> =
            (0..200).map(|i| [((i * 37) % 101) as f64 * 0.7, ((i * 53) % 97) as f64 * 0.9]).collect();
        let idx = TreeIndex::new(pts.clone());
        for q in [[10.0, 20.0], [-5.0, 3.0], [70.0, 87.0]] {
            let d = |p: &[f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
            let best = pts.iter().map(d).fold(f64::INFINITY, f64::min);
            assert!((idx.nearest(q).unwrap().1 - best).abs() < 1e-12);
            assert_eq!(idx.nearest_sq(q).unwrap().1, idx.nearest_kd(q).unwrap().1);
            let brute = pts.iter().filter(|p| d(p) <= 8.0).count();
            assert_eq!(idx.within(q, 8.0).len(), brute);
        }
    }

    #[test]
    fn empty_map_answers_nothing() {
        let idx = TreeIndex::new(Vec::new());
        assert!(idx.nearest([0.0, 0.0]).is_none() && idx.within([0.0, 0.0], 5.0).is_empty());
    }
}
