//! Resource use of this process for `--stats` and the benchmarks (`canopus-bench` includes
//! this file): CPU clocks (`clock_gettime`, nanosecond resolution; a stage's CPU time
//! excludes the time its thread waited for a core, which the wall clock includes on a shared
//! machine) and peak memory.

/// CPU seconds of the calling thread (NaN where the clock is unavailable).
pub fn thread_cpu_secs() -> f64 {
    cpu_clock(libc::CLOCK_THREAD_CPUTIME_ID).unwrap_or(f64::NAN)
}

/// CPU seconds of the whole process so far, every thread (user + system).
pub fn process_cpu_secs() -> Option<f64> {
    cpu_clock(libc::CLOCK_PROCESS_CPUTIME_ID)
}

fn cpu_clock(id: libc::clockid_t) -> Option<f64> {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `t` is a valid, writable timespec for the duration of the call.
    let rc = unsafe { libc::clock_gettime(id, &mut t) };
    (rc == 0).then_some(t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9)
}

/// Peak resident memory of this process (VmHWM), MB; `None` off Linux.
pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}
