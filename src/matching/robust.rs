//! Thesis mode, step 2: the outlier loop of Table 6.
//!
//! 1. Start from the best grid solution and its mean error E.
//! 2. Try setting one stem aside — the one with the largest residual first, then the next —
//!    re-running ICP from the current pose on the rest.
//! 3. Keep it out if E drops, and start the next round; if no stem lowers E, stop.
//! 4. Stop when E < `outlier_stop_error_m`, after `outlier_max_iterations` rounds, or when
//!    only the minimum number of stems is left.

use super::icp::{icp_reusing, IcpCache, IcpParams, IcpResult};
use super::kd::TreeIndex;
use super::search::ThesisParams;

/// Never go below this many stems in the loop.
const MIN_KEPT: usize = 3;

/// The result of the loop: final ICP state over the kept stems, their indices, rounds run.
#[derive(Debug, Clone)]
pub struct Robust {
    /// ICP on the kept stems (`nearest`/`dist` are indexed like `kept`).
    pub result: IcpResult,
    /// Indices of the kept stems.
    pub kept: Vec<usize>,
}

/// Runs the loop; see the module docs.
pub fn outlier_loop(
    index: &TreeIndex,
    stems: &[[f64; 2]],
    start: IcpResult,
    icp_p: &IcpParams,
    p: &ThesisParams,
) -> Robust {
    let mut kept: Vec<usize> = (0..stems.len()).collect();
    let mut cur = start;
    // One set of ICP buffers for every trial.
    let (mut cache, mut pts) = (IcpCache::default(), Vec::with_capacity(stems.len()));
    for _ in 0..p.outlier_max_iterations {
        if cur.mean_error < p.outlier_stop_error_m || kept.len() <= MIN_KEPT {
            break;
        }
        let mut order: Vec<usize> = (0..kept.len()).collect();
        order.sort_by(|&a, &b| cur.dist[b].total_cmp(&cur.dist[a]));
        let mut improved = None;
        for o in order {
            let trial: Vec<usize> = kept.iter().enumerate().filter(|x| x.0 != o).map(|x| *x.1).collect();
            pts.clear();
            pts.extend(trial.iter().map(|&k| stems[k]));
            let r = icp_reusing(index, &pts, cur.pose, icp_p, &mut cache);
            if r.mean_error < cur.mean_error {
                improved = Some((trial, r));
                break;
            }
        }
        let Some((trial, r)) = improved else { break };
        kept = trial;
        cur = r;
    }
    Robust { result: cur, kept }
}
