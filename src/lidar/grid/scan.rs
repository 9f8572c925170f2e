//! The kernel of the grid of lowest points ([`scan`]): the pass over the points (the scalar
//! body), its AVX2 build, and the dispatch to the best this CPU has; the grid tests compare
//! the result with a plain per-point loop.

use super::{bbox_body, union, z_key, Acc, Bounds, CellMap, BLOCK};

/// The grid pass over `xyz`, the body of [`lowest_points`], compiled once per instruction set.
/// With `check`, it also returns the bounding box of the points, block by block while the
/// block is in the L1 cache; otherwise `None`.
#[inline(always)]
pub(super) fn scan_body(xyz: &[[f32; 3]], m: CellMap, acc: &mut Acc, check: bool) -> Option<Bounds> {
    let (mut cell, mut zk) = ([0u32; BLOCK], [0u32; BLOCK]);
    let mut seen: Option<Bounds> = None;
    for (b, block) in xyz.chunks(BLOCK).enumerate() {
        if check {
            seen = union(seen, bbox_body(block));
        }
        // phase 1, branch-free and vectorisable: cell and z key of each point
        for ((c, k), p) in cell.iter_mut().zip(zk.iter_mut()).zip(block) {
            *c = m.cell(p[0], p[1]);
            *k = z_key(p[2]);
        }
        // phase 2: per point one minimum and one increment in its cell
        let base = (b * BLOCK) as u64;
        let add = |acc: &mut Acc, j: usize| {
            let key = ((zk[j] as u64) << 32) | (base + j as u64);
            let c = cell[j] as usize;
            acc.key[c] = acc.key[c].min(key);
            acc.count[c] += 1;
        };
        if block.len() == BLOCK {
            // four interleaved quarters of the block: consecutive points mostly share a cell,
            // and the quarters mostly do not, so the updates of one quarter wait less on the
            // previous update of the same cell (the minimum and the sum ignore the order)
            const Q: usize = BLOCK / 4;
            for j in 0..Q {
                add(acc, j);
                add(acc, j + Q);
                add(acc, j + 2 * Q);
                add(acc, j + 3 * Q);
            }
        } else {
            (0..block.len()).for_each(|j| add(acc, j));
        }
    }
    seen
}

/// [`scan_body`] compiled with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) fn scan_avx2(xyz: &[[f32; 3]], m: CellMap, acc: &mut Acc, check: bool) -> Option<Bounds> {
    scan_body(xyz, m, acc, check)
}

/// [`scan_body`] with the best instruction set this CPU has (the same results either way).
pub(super) fn scan(xyz: &[[f32; 3]], m: CellMap, acc: &mut Acc, check: bool) -> Option<Bounds> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { scan_avx2(xyz, m, acc, check) };
    }
    scan_body(xyz, m, acc, check)
}
