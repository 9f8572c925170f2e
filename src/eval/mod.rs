//! Evaluation against truth (thesis ch. 6).
//!
//! 1. `assign` / [`crowns`]: one-to-one matching and detection scores.
//! 2. [`fixes`]: one fix against the true pose (right, off, wrong, no fix), and their tally.
//! 3. [`metrics`]: per-pose errors, Table 9 summaries, histograms.
//! 4. [`doe`]: parameter sweeps over any numeric params field, with the Pareto front of
//!    error versus fix rate.
//! 5. [`tune`]: the crown parameters fitted to a user's labels, with a held-out fold.

pub(crate) mod assign;
pub mod crowns;
pub mod doe;
pub mod fixes;
pub mod metrics;
pub mod tune;
