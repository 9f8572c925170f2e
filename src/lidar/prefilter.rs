//! The breast-height slice's prefilter kernel ([`super::slice`]): which points' z lies in
//! their cell's window. The scalar reference ([`prefilter_body`]), its AVX2 build, the
//! AVX-512 version, and [`prefilter`], which picks the best this CPU has (the same results
//! either way; `slice`'s tests compare them).

use super::grid::{CellMap, Grid, BLOCK};

/// A point that passed [`prefilter`]: its index in the cloud and its coordinates (copied while
/// they are in cache, so the exact test does not read the cloud again at random).
pub(super) type Passed = (u32, [f32; 3]);

/// The points (from index `first` of the cloud) whose z lies in their cell's `window` (lower,
/// upper bound): a superset of the slice, checked exactly afterwards. Per block of [`BLOCK`]
/// points, a vectorisable phase finds each point's cell, then a branch-free phase keeps the
/// indices that pass (whether a point passes is unpredictable in scan order, so a branch there
/// mispredicts). The straightforward version, and the reference of the AVX-512 pass.
#[inline(always)]
pub(super) fn prefilter_body(xyz: &[[f32; 3]], first: u32, m: CellMap, window: &[(f32, f32)], out: &mut Vec<Passed>) {
    let (mut cell, mut kept) = ([0u32; BLOCK], [0u32; BLOCK]);
    for (b, block) in xyz.chunks(BLOCK).enumerate() {
        for (c, q) in cell.iter_mut().zip(block) {
            *c = m.cell(q[0], q[1]);
        }
        let mut k = 0;
        for (j, (q, &c)) in block.iter().zip(&cell).enumerate() {
            let (lo, hi) = window[c as usize];
            kept[k] = (b * BLOCK + j) as u32;
            k += (q[2] >= lo && q[2] <= hi) as usize;
        }
        out.extend(kept[..k].iter().map(|&j| (first + j, xyz[j as usize])));
    }
}

/// [`prefilter_body`] compiled with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) fn prefilter_avx2(xyz: &[[f32; 3]], m: CellMap, window: &[(f32, f32)], out: &mut Vec<Passed>) {
    prefilter_body(xyz, 0, m, window, out)
}

/// [`prefilter_body`] with AVX-512, in two stages per block of [`BLOCK`] points.
///
/// 1. 16 points per step: the z of the points (de-interleaved by two permutations) against the
///    range of all the windows, `[min lo, max hi]`, a necessary condition that needs no lookup
///    (on the tiled TLS cloud 2.6 % of the points are in range); the points in range are
///    compressed into a small buffer (x, y, z and index).
/// 2. 16 buffered points per step: the cell as [`CellMap::cell`], the `(lo, hi)` pairs
///    gathered (8 bytes a cell), the exact window test; the few that pass are appended.
///
/// The cloud is read once, at close to memory speed. The last `len % 16` points go through
/// [`prefilter_body`]. Needs `window.len() == nx * ny < 2^31` (checked by the caller).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn prefilter_avx512(xyz: &[[f32; 3]], m: CellMap, window: &[(f32, f32)], out: &mut Vec<Passed>) {
    use std::arch::x86_64::*;
    const { assert!(BLOCK.is_multiple_of(16)) };
    // x, y, z of 16 points from the 48 floats a | b | c: first from a | b, then the rest from c
    let x_ab = _mm512_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21, 24, 27, 30, 0, 0, 0, 0, 0);
    let x_c = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 17, 20, 23, 26, 29);
    let y_ab = _mm512_setr_epi32(1, 4, 7, 10, 13, 16, 19, 22, 25, 28, 31, 0, 0, 0, 0, 0);
    let y_c = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 18, 21, 24, 27, 30);
    let z_ab = _mm512_setr_epi32(2, 5, 8, 11, 14, 17, 20, 23, 26, 29, 0, 0, 0, 0, 0, 0);
    let z_c = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 16, 19, 22, 25, 28, 31);
    let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let z_lo = _mm512_set1_ps(window.iter().map(|w| w.0).fold(f32::INFINITY, f32::min));
    let z_hi = _mm512_set1_ps(window.iter().map(|w| w.1).fold(f32::NEG_INFINITY, f32::max));
    let (x0, y0, inv) = (_mm512_set1_ps(m.x0), _mm512_set1_ps(m.y0), _mm512_set1_ps(m.inv));
    let side = super::grid::MAX_SIDE_CELLS as i32;
    let (top_x, top_y) = (_mm512_set1_ps(m.mx.min(side) as f32), _mm512_set1_ps(m.my.min(side) as f32));
    let (mx, my, nx) = (_mm512_set1_epi32(m.mx), _mm512_set1_epi32(m.my), _mm512_set1_epi32(m.nx));
    let zero = _mm512_setzero_ps();
    let pair_base: *const f64 = window.as_ptr().cast();
    let even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    let odd = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    let (mut bx, mut by, mut bz, mut bi) = ([0f32; BLOCK], [0f32; BLOCK], [0f32; BLOCK], [0u32; BLOCK]);
    let flat = xyz.as_flattened();
    let full = xyz.len() / 16 * 16;
    for start in (0..full).step_by(BLOCK) {
        // stage 1. SAFETY: the loads read the 48 floats of points i..i+16 < full of `xyz`; the
        // stores write 16 lanes at k <= i - start <= BLOCK - 16 of the buffers.
        let mut k = 0usize;
        for i in (start..(start + BLOCK).min(full)).step_by(16) {
            let p = flat[3 * i..3 * i + 48].as_ptr();
            // SAFETY: the 48 floats of points i..i+16 (stage 1 above).
            let (a, b, c) = unsafe { (_mm512_loadu_ps(p), _mm512_loadu_ps(p.add(16)), _mm512_loadu_ps(p.add(32))) };
            let z = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, z_ab, b), z_c, c);
            let live = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(z, z_lo) & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(z, z_hi);
            if live != 0 {
                let x = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, x_ab, b), x_c, c);
                let y = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, y_ab, b), y_c, c);
                let idx = _mm512_add_epi32(_mm512_set1_epi32(i as i32), iota);
                // SAFETY: 16 lanes at k <= BLOCK - 16 of each buffer (stage 1 above).
                unsafe {
                    _mm512_storeu_ps(bx.as_mut_ptr().add(k), _mm512_maskz_compress_ps(live, x));
                    _mm512_storeu_ps(by.as_mut_ptr().add(k), _mm512_maskz_compress_ps(live, y));
                    _mm512_storeu_ps(bz.as_mut_ptr().add(k), _mm512_maskz_compress_ps(live, z));
                    _mm512_storeu_si512(bi.as_mut_ptr().add(k).cast(), _mm512_maskz_compress_epi32(live, idx));
                }
                k += live.count_ones() as usize;
            }
        }
        // stage 2. SAFETY: the loads read 16 lanes at j <= BLOCK - 16 of the buffers (lanes at
        // k and after hold stale values: masked off below, and their cells are clamped); the
        // gathers read at cell indices clamped to [0, mx] x [0, my], below
        // `nx * ny == window.len()`, 8 bytes (one `(lo, hi)` pair) each from its start.
        for j in (0..k).step_by(16) {
            let live: u16 = if k - j >= 16 { u16::MAX } else { (1u16 << (k - j)) - 1 };
            // SAFETY: 16 lanes at j <= BLOCK - 16 of each buffer (stage 2 above).
            let (x, y, z) = unsafe {
                (
                    _mm512_loadu_ps(bx.as_ptr().add(j)),
                    _mm512_loadu_ps(by.as_ptr().add(j)),
                    _mm512_loadu_ps(bz.as_ptr().add(j)),
                )
            };
            // `v.max(0.0)`: `max_ps` returns its second operand (0) when `v` is NaN, as f32::max
            let fx = _mm512_min_ps(_mm512_max_ps(_mm512_mul_ps(_mm512_sub_ps(x, x0), inv), zero), top_x);
            let fy = _mm512_min_ps(_mm512_max_ps(_mm512_mul_ps(_mm512_sub_ps(y, y0), inv), zero), top_y);
            let ix = _mm512_min_epi32(_mm512_cvttps_epi32(fx), mx);
            let iy = _mm512_min_epi32(_mm512_cvttps_epi32(fy), my);
            let cell = _mm512_add_epi32(_mm512_mullo_epi32(iy, nx), ix);
            // one 8-byte gather per 8 cells fetches both bounds, then even floats are lo, odd hi
            // SAFETY: cells clamped inside `window` (stage 2 above).
            let (w0, w1) = unsafe {
                (
                    _mm512_i32gather_pd::<8>(_mm512_castsi512_si256(cell), pair_base),
                    _mm512_i32gather_pd::<8>(_mm512_extracti64x4_epi64::<1>(cell), pair_base),
                )
            };
            let (w0, w1) = (_mm512_castpd_ps(w0), _mm512_castpd_ps(w1));
            let (lo, hi) = (_mm512_permutex2var_ps(w0, even, w1), _mm512_permutex2var_ps(w0, odd, w1));
            let mut pass = live & _mm512_cmp_ps_mask::<_CMP_GE_OQ>(z, lo) & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(z, hi);
            while pass != 0 {
                let l = j + pass.trailing_zeros() as usize;
                out.push((bi[l], [bx[l], by[l], bz[l]]));
                pass &= pass - 1;
            }
        }
    }
    prefilter_body(&xyz[full..], full as u32, m, window, out);
}

/// [`prefilter_body`] with the best instruction set this CPU has (the same results either way).
pub(super) fn prefilter(xyz: &[[f32; 3]], grid: &Grid, window: &[(f32, f32)]) -> Vec<Passed> {
    let mut out = Vec::new();
    let m = CellMap::of(grid);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") && !window.is_empty() && window.len() < i32::MAX as usize {
            // SAFETY: the CPU has AVX-512F (checked just above), the grid is not empty and its
            // cell indices fit an i32.
            unsafe { prefilter_avx512(xyz, m, window, &mut out) };
            return out;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { prefilter_avx2(xyz, m, window, &mut out) };
            return out;
        }
    }
    prefilter_body(xyz, 0, m, window, &mut out);
    out
}
