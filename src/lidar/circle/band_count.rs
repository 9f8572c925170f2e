//! The kernel of the robust circle fit's consensus count ([`count_in_band_over`]): the
//! scalar body, its AVX2 and AVX-512 builds, and the dispatch to the best this CPU has; the
//! circle tests compare them with the straightforward count.

/// Points per chunk of [`count_in_band_over`]: how often it checks whether the rest of the
/// points can still make the count exceed the best one.
const COUNT_CHUNK: usize = 32;

/// The number of points within `band` of the circle (compared on squared distances, no square
/// roots) when it exceeds `best`, else `None`: a chunk at a time, it stops as soon as the
/// points left could not lift the count above `best`. When it returns a count, it is the
/// count of the straightforward version (`count_in_band`, kept in the tests).
#[inline(always)]
pub(super) fn count_in_band_over_body(
    pts: &[[f64; 2]],
    cx: f64,
    cy: f64,
    r: f64,
    band: f64,
    best: usize,
) -> Option<usize> {
    let (lo, hi) = ((r - band).max(0.0).powi(2), (r + band).powi(2));
    let (mut count, mut left) = (0usize, pts.len());
    for c in pts.chunks(COUNT_CHUNK) {
        if count + left <= best {
            return None;
        }
        let in_band = |q: &[f64; 2]| {
            let d2 = (q[0] - cx).powi(2) + (q[1] - cy).powi(2);
            (d2 >= lo && d2 <= hi) as usize
        };
        count += c.iter().map(in_band).sum::<usize>();
        left -= c.len();
    }
    (count > best).then_some(count)
}

/// [`count_in_band_over_body`] compiled with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) fn count_in_band_over_avx2(
    pts: &[[f64; 2]],
    cx: f64,
    cy: f64,
    r: f64,
    band: f64,
    best: usize,
) -> Option<usize> {
    count_in_band_over_body(pts, cx, cy, r, band, best)
}

/// [`count_in_band_over_body`] compiled with AVX-512.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn count_in_band_over_avx512(pts: &[[f64; 2]], cx: f64, cy: f64, r: f64, band: f64, best: usize) -> Option<usize> {
    count_in_band_over_body(pts, cx, cy, r, band, best)
}

/// [`count_in_band_over_body`] with the best instruction set this CPU has (the same results:
/// the same operations per point, and an integer sum).
pub(super) fn count_in_band_over(pts: &[[f64; 2]], cx: f64, cy: f64, r: f64, band: f64, best: usize) -> Option<usize> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F (checked just above).
        return unsafe { count_in_band_over_avx512(pts, cx, cy, r, band, best) };
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { count_in_band_over_avx2(pts, cx, cy, r, band, best) };
    }
    count_in_band_over_body(pts, cx, cy, r, band, best)
}
