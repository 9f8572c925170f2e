//! Stage 6: exact Euclidean distance transform (Felzenszwalb & Huttenlocher, 2012).
//!
//! For every foreground pixel, the distance to the nearest background pixel of the image, in
//! metres. Outside the image is not background (as scipy's `distance_transform_edt`), so
//! crowns cut by the image or tile edge keep their interior. Two 1-D passes of the lower
//! envelope of parabolas: O(n) and exact.

use crate::raster::Grid;

/// Squared distance used for "no background on this line yet".
const FAR: f64 = 1e20;

/// Distances in metres from each `true` pixel to the nearest `false` pixel (0 on background).
pub fn distance_transform(mask: &Grid<bool>, pixel_m: f64) -> Grid<f32> {
    let (w, h) = (mask.width, mask.height);
    let cols = column_distances_px(mask);
    let mut out = vec![0.0f32; w * h];
    let mut buf = Scratch::new(w.max(h));
    let mut f = vec![0.0f64; w];
    for (src, dst) in cols.chunks(w).zip(out.chunks_mut(w)) {
        if src.iter().all(|&v| v == 0) {
            continue; // a background row: 0 everywhere
        }
        f.iter_mut().zip(src).for_each(|(f, &v)| *f = squared(v, h));
        for (d, &v) in dst.iter_mut().zip(buf.envelope(&f)) {
            *d = if v >= FAR { f32::MAX } else { (v.sqrt() * pixel_m) as f32 };
        }
    }
    Grid::from_vec(w, h, out)
}

/// Squared pixel distances to the nearest background pixel (`FAR` if there is none).
pub fn squared_distance_px(mask: &Grid<bool>) -> Grid<f64> {
    let (w, h) = (mask.width, mask.height);
    let mut g = column_distances(mask);
    let mut buf = Scratch::new(w.max(h));
    for row in g.chunks_mut(w) {
        let out = buf.envelope(row);
        row.copy_from_slice(&out[..w]);
    }
    Grid::from_vec(w, h, g)
}

/// First pass: the squared distance along each column to the nearest background pixel
/// (`FAR` if the column has none), by a downward and an upward sweep over whole rows.
fn column_distances(mask: &Grid<bool>) -> Vec<f64> {
    let h = mask.height;
    column_distances_px(mask).into_iter().map(|v| squared(v, h)).collect()
}

/// The squared distance for a column distance of [`column_distances_px`] in an image `h`
/// rows high (`FAR` for a column without background).
#[inline]
fn squared(v: u32, h: usize) -> f64 {
    // Runs of NONE+1.. only arise in columns with no background at all.
    if v >= (h as u32).saturating_add(1) {
        FAR
    } else {
        (v as f64) * (v as f64)
    }
}

/// The pixel distance along each column to the nearest background pixel (more than the
/// height if the column has none), by a downward and an upward sweep over whole rows.
fn column_distances_px(mask: &Grid<bool>) -> Vec<u32> {
    let (w, h) = (mask.width, mask.height);
    const NONE: u32 = u32::MAX;
    let mut d = vec![NONE; w * h];
    let mut above = vec![NONE; w];
    for (y, row) in mask.data.chunks(w).enumerate() {
        for ((a, &m), out) in above.iter_mut().zip(row).zip(&mut d[y * w..(y + 1) * w]) {
            *a = if m { a.saturating_add(1) } else { 0 };
            *out = *a;
        }
    }
    let mut below = vec![NONE; w];
    for y in (0..h).rev() {
        let row = &mask.data[y * w..(y + 1) * w];
        for ((b, &m), out) in below.iter_mut().zip(row).zip(&mut d[y * w..(y + 1) * w]) {
            *b = if m { b.saturating_add(1) } else { 0 };
            *out = (*out).min(*b);
        }
    }
    d
}

/// Reusable buffers of the 1-D transform.
struct Scratch {
    v: Vec<usize>,
    z: Vec<f64>,
    d: Vec<f64>,
}

impl Scratch {
    fn new(n: usize) -> Scratch {
        Scratch { v: vec![0; n], z: vec![0.0; n + 1], d: vec![0.0; n] }
    }

    /// `d[q] = min_p (q - p)^2 + f[p]`, the lower envelope of parabolas rooted at `f`.
    fn envelope(&mut self, f: &[f64]) -> &[f64] {
        let n = f.len();
        let Some(first) = (0..n).find(|&q| f[q] < FAR) else {
            self.d[..n].iter_mut().for_each(|d| *d = FAR);
            return &self.d[..n];
        };
        let (v, z) = (&mut self.v, &mut self.z);
        let mut k = 0usize;
        v[0] = first;
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        for q in first + 1..n {
            if f[q] >= FAR {
                continue;
            }
            let mut s = intersect(f, q, v[k]);
            while s <= z[k] {
                k -= 1;
                s = intersect(f, q, v[k]);
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
        }
        let mut j = 0;
        for q in 0..n {
            while z[j + 1] < q as f64 {
                j += 1;
            }
            let dq = q as f64 - v[j] as f64;
            self.d[q] = dq * dq + f[v[j]];
        }
        &self.d[..n]
    }
}

/// Abscissa where the parabolas rooted at `q` and `p` (q > p) intersect.
fn intersect(f: &[f64], q: usize, p: usize) -> f64 {
    let (qf, pf) = (q as f64, p as f64);
    ((f[q] + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Brute force: every foreground pixel against every background pixel.
    fn slow(mask: &Grid<bool>) -> Vec<f64> {
        let (w, h) = (mask.width, mask.height);
        let bg: Vec<(f64, f64)> =
            (0..w * h).filter(|&i| !mask.data[i]).map(|i| ((i % w) as f64, (i / w) as f64)).collect();
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                bg.iter().map(|&(bx, by)| (bx - x).powi(2) + (by - y).powi(2)).fold(FAR, f64::min)
            })
            .collect()
    }

    #[test]
    fn single_background_pixel() {
        let mut m = Grid::filled(5, 4, true);
        *m.get_mut(0, 0) = false;
        let d = squared_distance_px(&m);
        assert_eq!(*d.get(4, 3), 25.0);
        assert_eq!(*d.get(0, 0), 0.0);
        let dm = distance_transform(&m, 0.5);
        assert!((dm.get(4, 3) - 2.5).abs() < 1e-6);
    }

    #[test]
    fn all_foreground_is_far() {
        let d = distance_transform(&Grid::filled(3, 3, true), 1.0);
        assert!(d.data.iter().all(|&v| v == f32::MAX));
    }

    proptest! {
        #[test]
        fn matches_brute_force(w in 1usize..14, h in 1usize..14, bits in proptest::collection::vec(any::<bool>(), 196)) {
            let m = Grid::from_vec(w, h, bits[..w * h].to_vec());
            let slow = slow(&m);
            prop_assert_eq!(&squared_distance_px(&m).data, &slow);
            let metres: Vec<f32> = slow.iter().map(|&v| if v >= FAR { f32::MAX } else { (v.sqrt() * 0.3) as f32 }).collect();
            prop_assert_eq!(distance_transform(&m, 0.3).data, metres);
        }
    }
}
