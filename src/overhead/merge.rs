//! Stage 7b: merging over-segmented crowns by shape.
//!
//! The watershed runs from generous markers (a low dynamic), so touching crowns are split;
//! a broad crown may then be split too. Adjacent regions are merged, shallowest boundary
//! first, while the union still looks like one crown: convex (solidity = area / convex-hull
//! area at least `min_solidity`) and no wider than the classifier's maximum diameter.

use serde::{Deserialize, Serialize};

use crate::raster::Grid;

/// Merge stage parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MergeParams {
    /// Merge two touching regions when their union has at least this solidity. Default 0.9;
    /// above 1 disables merging.
    pub min_solidity: f64,
    /// Never merge across a boundary deeper than this below the lower peak, metres of relief.
    /// Default 1.0 m.
    pub max_depth_m: f64,
}

impl Default for MergeParams {
    fn default() -> Self {
        MergeParams { min_solidity: 0.9, max_depth_m: 1.0 }
    }
}

/// One region while merging: pixel count, hull vertices, peak value and marker.
#[derive(Clone)]
struct Region {
    area: f64,
    hull: Vec<(f64, f64)>,
    peak: f32,
    marker: usize,
}

/// Merges regions of `labels` (marker `k` grew label `k + 1`) and returns the new labels
/// and markers (label `k + 1` again belongs to marker `k`).
pub fn merge(
    labels: &Grid<u32>,
    relief: &Grid<f32>,
    markers: &[(usize, usize)],
    max_diameter_px: f64,
    p: &MergeParams,
) -> (Grid<u32>, Vec<(usize, usize)>) {
    if p.min_solidity > 1.0 || markers.len() < 2 {
        return (labels.clone(), markers.to_vec());
    }
    let mut regions = initial_regions(labels, relief, markers);
    let mut parent: Vec<usize> = (0..regions.len()).collect();
    for (a, b, depth) in boundaries(labels, relief, &regions) {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra == rb || depth > p.max_depth_m as f32 {
            continue;
        }
        if let Some(u) = union_if_crown(&regions[ra], &regions[rb], max_diameter_px, p.min_solidity) {
            let (keep, gone) = if regions[ra].peak >= regions[rb].peak { (ra, rb) } else { (rb, ra) };
            regions[keep] = u;
            parent[gone] = keep;
        }
    }
    relabel(labels, &mut parent, &regions, markers)
}

fn find(p: &mut [usize], mut i: usize) -> usize {
    while p[i] != i {
        p[i] = p[p[i]];
        i = p[i];
    }
    i
}

fn initial_regions(labels: &Grid<u32>, relief: &Grid<f32>, markers: &[(usize, usize)]) -> Vec<Region> {
    let n = markers.len();
    let mut area = vec![0.0; n];
    let mut rows: Vec<Vec<(usize, usize, usize)>> = vec![Vec::new(); n]; // (row, min col, max col)
    for (y, row) in labels.data.chunks(labels.width).enumerate() {
        for (x, &l) in row.iter().enumerate() {
            if l == 0 {
                continue;
            }
            let k = l as usize - 1;
            area[k] += 1.0;
            match rows[k].last_mut() {
                Some(r) if r.0 == y => r.2 = x,
                _ => rows[k].push((y, x, x)),
            }
        }
    }
    (0..n)
        .map(|k| {
            let pts = rows[k].iter().flat_map(|&(y, x0, x1)| {
                let (y, x0, x1) = (y as f64, x0 as f64, x1 as f64 + 1.0);
                [(x0, y), (x0, y + 1.0), (x1, y), (x1, y + 1.0)]
            });
            let (mx, my) = markers[k];
            Region { area: area[k], hull: convex_hull(pts.collect()), peak: *relief.get(mx, my), marker: k }
        })
        .collect()
}

/// Adjacent region pairs with their boundary depth below the lower peak, shallowest first.
fn boundaries(labels: &Grid<u32>, relief: &Grid<f32>, regions: &[Region]) -> Vec<(usize, usize, f32)> {
    let mut saddle: std::collections::HashMap<(usize, usize), f32> = Default::default();
    let (w, h) = (labels.width, labels.height);
    // The forward neighbours (right, and the three below) of every labelled pixel: each
    // touching pair once. The saddle is a max, so the visiting order does not matter.
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let a = labels.data[i];
            if a == 0 {
                continue;
            }
            let mut visit = |j: usize| {
                let b = labels.data[j];
                if b == 0 || b == a {
                    return;
                }
                let key = ((a.min(b) - 1) as usize, (a.max(b) - 1) as usize);
                let level = relief.data[i].min(relief.data[j]);
                let s = saddle.entry(key).or_insert(f32::MIN);
                *s = s.max(level);
            };
            let right = x + 1 < w;
            if right {
                visit(i + 1);
            }
            if y + 1 < h {
                if x > 0 {
                    visit(i + w - 1);
                }
                visit(i + w);
                if right {
                    visit(i + w + 1);
                }
            }
        }
    }
    let mut out: Vec<(usize, usize, f32)> =
        saddle.into_iter().map(|((a, b), s)| (a, b, regions[a].peak.min(regions[b].peak) - s)).collect();
    out.sort_by(|x, y| x.2.total_cmp(&y.2).then((x.0, x.1).cmp(&(y.0, y.1))));
    out
}

fn union_if_crown(a: &Region, b: &Region, max_diameter_px: f64, min_solidity: f64) -> Option<Region> {
    let area = a.area + b.area;
    if 2.0 * (area / std::f64::consts::PI).sqrt() >= max_diameter_px {
        return None;
    }
    let hull = convex_hull(a.hull.iter().chain(&b.hull).copied().collect());
    if area / polygon_area(&hull) < min_solidity {
        return None;
    }
    let top = if a.peak >= b.peak { a } else { b };
    Some(Region { area, hull, peak: top.peak, marker: top.marker })
}

fn relabel(
    labels: &Grid<u32>,
    parent: &mut [usize],
    regions: &[Region],
    markers: &[(usize, usize)],
) -> (Grid<u32>, Vec<(usize, usize)>) {
    let mut new_id = vec![0u32; regions.len()];
    let mut new_markers = Vec::new();
    for k in 0..regions.len() {
        if find(parent, k) == k {
            new_markers.push(markers[regions[k].marker]);
            new_id[k] = new_markers.len() as u32;
        }
    }
    let map: Vec<u32> = (0..regions.len()).map(|k| new_id[find(parent, k)]).collect();
    (labels.map(|&l| if l == 0 { 0 } else { map[l as usize - 1] }), new_markers)
}

/// Convex hull (Andrew's monotone chain), counter-clockwise, without collinear points.
pub fn convex_hull(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(pts.len() * 2);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Area of a simple polygon (shoelace).
pub fn polygon_area(poly: &[(f64, f64)]) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            a.0 * b.1 - b.0 * a.1
        })
        .sum::<f64>()
        .abs()
        / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let h = convex_hull(vec![(0.0, 0.0), (2.0, 0.0), (1.0, 1.0), (2.0, 2.0), (0.0, 2.0), (1.0, 0.0)]);
        assert_eq!(h.len(), 4);
        assert_eq!(polygon_area(&h), 4.0);
    }

    #[test]
    fn halves_of_a_square_merge_but_an_l_shape_does_not() {
        // Two 4x8 halves of an 8x8 square: convex union -> merged.
        let l = Grid::from_vec(8, 8, (0..64).map(|i| if i % 8 < 4 { 1 } else { 2 }).collect());
        let relief = Grid::filled(8, 8, 1.0f32);
        let (m, mk) = merge(&l, &relief, &[(1, 1), (6, 6)], 100.0, &MergeParams::default());
        assert_eq!(mk.len(), 1);
        assert!(m.data.iter().all(|&v| v == 1));
        // An L of two 2x8 bars: union solidity ~0.44 -> kept apart.
        let l2 = Grid::from_vec(
            8,
            8,
            (0..64)
                .map(|i| {
                    if i % 8 < 2 {
                        1
                    } else if i / 8 >= 6 {
                        2
                    } else {
                        0
                    }
                })
                .collect(),
        );
        let (_, mk2) = merge(&l2, &relief, &[(0, 0), (7, 7)], 100.0, &MergeParams::default());
        assert_eq!(mk2.len(), 2);
    }
}
