//! Wall-clock time of each pipeline stage, kept with the stage outputs so that the CLI
//! (`canopus crowns --stats`) and the benchmark can say where the time goes.

use web_time::Instant;

/// Milliseconds per stage, in pipeline order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageTimes {
    /// `(stage name, milliseconds)`, in the order the stages first ran.
    pub stages: Vec<(&'static str, f64)>,
}

impl StageTimes {
    /// Runs `f`, adding its wall-clock time to stage `name`.
    pub fn time<T>(&mut self, name: &'static str, f: impl FnOnce() -> T) -> T {
        let t0 = Instant::now();
        let out = f();
        self.add(name, t0.elapsed().as_secs_f64() * 1e3);
        out
    }

    /// Adds `ms` to stage `name` (a new stage goes last).
    pub fn add(&mut self, name: &'static str, ms: f64) {
        match self.stages.iter_mut().find(|(n, _)| *n == name) {
            Some((_, t)) => *t += ms,
            None => self.stages.push((name, ms)),
        }
    }

    /// Adds every stage of `other` (sums over tiles).
    pub fn merge(&mut self, other: &StageTimes) {
        for &(n, ms) in &other.stages {
            self.add(n, ms);
        }
    }

    /// The sum over all stages, milliseconds.
    pub fn total_ms(&self) -> f64 {
        self.stages.iter().map(|s| s.1).sum()
    }

    /// `name=ms` pairs separated by spaces (one decimal), for machine-readable output.
    pub fn key_values(&self) -> String {
        self.stages.iter().map(|(n, ms)| format!("{n}={ms:.1}")).collect::<Vec<_>>().join(" ")
    }

    /// Parses [`Self::key_values`] output back into `(name, ms)` pairs.
    pub fn parse_key_values(line: &str) -> Vec<(String, f64)> {
        line.split_whitespace()
            .filter_map(|kv| kv.split_once('='))
            .filter_map(|(k, v)| v.parse().ok().map(|ms| (k.to_string(), ms)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merging_sums_by_stage_and_keeps_the_first_order() {
        let mut a = StageTimes::default();
        a.add("read", 2.0);
        a.add("flood", 3.0);
        let mut b = StageTimes::default();
        b.add("flood", 1.5);
        b.add("merge", 0.5);
        a.merge(&b);
        assert_eq!(a.stages, vec![("read", 2.0), ("flood", 4.5), ("merge", 0.5)]);
        assert_eq!(a.total_ms(), 7.0);
        let back = StageTimes::parse_key_values(&a.key_values());
        assert_eq!(back, vec![("read".to_string(), 2.0), ("flood".to_string(), 4.5), ("merge".to_string(), 0.5)]);
    }

    #[test]
    fn time_returns_the_value_and_counts_the_stage() {
        let mut t = StageTimes::default();
        let v = t.time("sum", || (0..1000u64).sum::<u64>());
        assert_eq!(v, 499500);
        assert_eq!(t.stages.len(), 1);
        assert!(t.stages[0].1 >= 0.0);
    }
}
