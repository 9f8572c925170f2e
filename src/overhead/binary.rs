//! Stage 4-5: binary image of the blurred grey, and removal of objects below the noise area.

use serde::{Deserialize, Serialize};

use crate::raster::Grid;

/// Binary stage parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BinaryParams {
    /// Foreground where the blurred grey reaches this fraction of the mean grey of the
    /// vegetation pixels. Default 0.5: a pixel is crown when the blur window around it is
    /// mostly vegetation of typical brightness (a level relative to the image, so it holds for
    /// dark and bright images alike, as MATLAB's `im2bw` level on a normalised image).
    pub level: f32,
    /// Connected objects smaller than this many square metres are noise. Default 1.8 m2:
    /// the thesis's 20-pixel noise filter at ~0.3 m pixels.
    pub noise_area_m2: f64,
}

impl Default for BinaryParams {
    fn default() -> Self {
        BinaryParams { level: 0.5, noise_area_m2: 1.8 }
    }
}

/// Foreground mask `blurred >= level * mean grey of the vegetation pixels`.
pub fn binarize(blurred: &Grid<f32>, grey: &Grid<f32>, mask: &Grid<bool>, p: &BinaryParams) -> Grid<bool> {
    binarize_about(blurred, grey.mean_on(mask), p)
}

/// Foreground mask `blurred >= level * mean`, for the mean grey of the vegetation pixels
/// `mean` (`None`: no vegetation, so no foreground).
pub fn binarize_about(blurred: &Grid<f32>, mean: Option<f64>, p: &BinaryParams) -> Grid<bool> {
    let Some(mean) = mean else {
        return blurred.map(|_| false);
    };
    let level = (p.level as f64 * mean) as f32;
    blurred.map(|&v| v > 0.0 && v >= level)
}

/// 8-connected component labels of a mask (0 = background, 1.. = components, numbered in
/// the raster order of their first pixel), and the pixel count of each component (index 0
/// unused). Run-based: runs of each row are joined (union-find) with the runs of the row
/// above that touch them, including diagonally.
pub fn components(mask: &Grid<bool>) -> (Grid<u32>, Vec<usize>) {
    let (w, h) = (mask.width, mask.height);
    let mut runs: Vec<(usize, usize, usize)> = Vec::new(); // (row, start, end) half-open
    let mut parent: Vec<u32> = Vec::new();
    let mut prev = 0..0; // the runs of the previous row
    for y in 0..h {
        let row = &mask.data[y * w..(y + 1) * w];
        let first = runs.len();
        let mut x = 0;
        while x < w {
            if !row[x] {
                x += 1;
                continue;
            }
            let start = x;
            while x < w && row[x] {
                x += 1;
            }
            let id = runs.len() as u32;
            runs.push((y, start, x));
            parent.push(id);
            for r in prev.clone() {
                let (_, a, b) = runs[r];
                if a <= x && start <= b {
                    union(&mut parent, r as u32, id);
                }
            }
        }
        prev = first..runs.len();
    }
    let mut labels = Grid::filled(w, h, 0u32);
    let mut sizes = vec![0usize];
    let mut label_of_root = vec![0u32; runs.len()];
    for (r, &(y, a, b)) in runs.iter().enumerate() {
        let root = find(&mut parent, r as u32) as usize;
        if label_of_root[root] == 0 {
            label_of_root[root] = sizes.len() as u32;
            sizes.push(0);
        }
        let l = label_of_root[root];
        sizes[l as usize] += b - a;
        labels.data[y * w + a..y * w + b].fill(l);
    }
    (labels, sizes)
}

fn find(p: &mut [u32], mut i: u32) -> u32 {
    while p[i as usize] != i {
        p[i as usize] = p[p[i as usize] as usize];
        i = p[i as usize];
    }
    i
}

/// Joins the sets of `a` and `b` under the smaller root, so a component's root is its first run.
fn union(p: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(p, a), find(p, b));
    if ra != rb {
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        p[hi as usize] = lo;
    }
}

/// Indices of the up to 8 neighbours of pixel `i` in a `w x h` grid.
#[inline(always)]
pub fn neighbours8(i: usize, w: usize, h: usize) -> Neighbours {
    // 32-bit division is several times cheaper than 64-bit on common CPUs.
    let (x, y) = if i <= u32::MAX as usize && w <= u32::MAX as usize {
        let (i32_, w32) = (i as u32, w as u32);
        ((i32_ % w32) as usize, (i32_ / w32) as usize)
    } else {
        (i % w, i / w)
    };
    let mut n = Neighbours { idx: [0; 8], len: 0, pos: 0 };
    if x > 0 && y > 0 && x + 1 < w && y + 1 < h {
        n.idx = [i - w - 1, i - w, i - w + 1, i - 1, i + 1, i + w - 1, i + w, i + w + 1];
        n.len = 8;
        return n;
    }
    const D: [(isize, isize); 8] = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)];
    for (dx, dy) in D {
        let (nx, ny) = (x as isize + dx, y as isize + dy);
        if nx >= 0 && ny >= 0 && nx < w as isize && ny < h as isize {
            n.idx[n.len] = ny as usize * w + nx as usize;
            n.len += 1;
        }
    }
    n
}

/// The neighbours of one pixel (at most 8), as an iterator without allocation.
pub struct Neighbours {
    idx: [usize; 8],
    len: usize,
    pos: usize,
}

impl Iterator for Neighbours {
    type Item = usize;
    #[inline]
    fn next(&mut self) -> Option<usize> {
        (self.pos < self.len).then(|| {
            self.pos += 1;
            self.idx[self.pos - 1]
        })
    }
}

/// The mask without the components smaller than `p.noise_area_m2`.
pub fn remove_small(mask: &Grid<bool>, p: &BinaryParams, pixel_m: f64) -> Grid<bool> {
    let min_px = (p.noise_area_m2 / (pixel_m * pixel_m)).ceil() as usize;
    let (labels, sizes) = components(mask);
    labels.map(|&l| l != 0 && sizes[l as usize] >= min_px)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask(rows: &[&str]) -> Grid<bool> {
        let w = rows[0].len();
        Grid::from_vec(w, rows.len(), rows.iter().flat_map(|r| r.chars().map(|c| c == '#')).collect())
    }

    #[test]
    fn diagonal_pixels_are_one_component() {
        let (l, sizes) = components(&mask(&["#..", ".#.", "..#", "#.."]));
        assert_eq!(sizes, vec![0, 3, 1]);
        assert_eq!(l.data[0], l.data[4]);
    }

    /// Flood-fill reference of the 8-connected labelling.
    fn slow_components(m: &Grid<bool>) -> (Vec<u32>, Vec<usize>) {
        let (w, h) = (m.width, m.height);
        let (mut l, mut sizes) = (vec![0u32; w * h], vec![0usize]);
        for s in 0..w * h {
            if !m.data[s] || l[s] != 0 {
                continue;
            }
            let id = sizes.len() as u32;
            let (mut stack, mut n) = (vec![s], 0);
            l[s] = id;
            while let Some(i) = stack.pop() {
                n += 1;
                for j in neighbours8(i, w, h) {
                    if m.data[j] && l[j] == 0 {
                        l[j] = id;
                        stack.push(j);
                    }
                }
            }
            sizes.push(n);
        }
        (l, sizes)
    }

    proptest::proptest! {
        #[test]
        fn runs_match_the_flood_fill(w in 1usize..20, h in 1usize..20, bits in proptest::collection::vec(proptest::bool::weighted(0.5), 400)) {
            let m = Grid::from_vec(w, h, bits[..w * h].to_vec());
            let (l, sizes) = components(&m);
            let (l2, sizes2) = slow_components(&m);
            proptest::prop_assert_eq!(l.data, l2);
            proptest::prop_assert_eq!(sizes, sizes2);
        }
    }

    #[test]
    fn small_objects_go() {
        let m = mask(&["##...", "##..#", "....."]);
        let out = remove_small(&m, &BinaryParams { level: 0.5, noise_area_m2: 2.0 }, 1.0);
        assert_eq!(out.data.iter().filter(|&&b| b).count(), 4);
        assert!(!out.get(4, 1));
    }
}
