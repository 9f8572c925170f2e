//! Background work: one small abstraction over "run this closure off the UI".
//!
//! 1. [`Job::spawn`] runs the closure on a worker thread (native) or queues it (wasm32: the
//!    browser gives no threads; [`run_queued`] runs one queued job per frame on the main
//!    thread, after the frame that started it has been drawn) and asks egui to repaint when it
//!    ends.
//! 2. The closure gets a [`Progress`] to report a fraction and to poll for cancel.
//! 3. The UI calls [`Job::poll`] each frame; it returns the result once, when done.

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{mpsc, Arc};

/// Shared progress and cancel flag of one job.
#[derive(Clone, Default)]
pub struct Progress {
    cancel: Arc<AtomicBool>,
    permille: Arc<AtomicU32>,
}

impl Progress {
    /// Records the fraction done, 0..=1.
    pub fn set(&self, fraction: f64) {
        self.permille.store((fraction.clamp(0.0, 1.0) * 1000.0) as u32, Ordering::Relaxed);
    }
    /// Fraction done, 0..=1.
    pub fn fraction(&self) -> f32 {
        self.permille.load(Ordering::Relaxed) as f32 / 1000.0
    }
    /// Whether the user asked to stop.
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// The outcome of a job: its value, or the error message (also for a cancelled job).
pub type JobResult<T> = Result<T, String>;

/// One running (or finished, not yet polled) piece of work.
pub struct Job<T> {
    /// What runs, for the status bar.
    pub name: String,
    progress: Progress,
    rx: mpsc::Receiver<JobResult<T>>,
}

impl<T: Send + 'static> Job<T> {
    /// Starts `work`; `ctx` is repainted when it ends.
    pub fn spawn<F>(name: &str, ctx: &egui::Context, work: F) -> Job<T>
    where
        F: FnOnce(&Progress) -> crate::Result<T> + Send + 'static,
    {
        let (tx, rx) = mpsc::channel();
        let progress = Progress::default();
        let p = progress.clone();
        let ctx = ctx.clone();
        let body = move || {
            // A job cancelled before it ran (wasm32: still queued) does no work.
            let out = if p.cancelled() { Err("cancelled".to_string()) } else { work(&p).map_err(|e| e.to_string()) };
            let out = if p.cancelled() { Err("cancelled".to_string()) } else { out };
            let _ = tx.send(out);
            ctx.request_repaint();
        };
        run_off_ui(name, body);
        Job { name: name.to_string(), progress, rx }
    }
}

impl<T> Job<T> {
    /// The result, once, when the job has ended.
    pub fn poll(&mut self) -> Option<JobResult<T>> {
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(mpsc::TryRecvError::Empty) => None,
            Err(mpsc::TryRecvError::Disconnected) => Some(Err(format!("{}: worker stopped", self.name))),
        }
    }
    /// Asks the job to stop (it ends at its next check; its result is then dropped).
    pub fn cancel(&self) {
        self.progress.cancel.store(true, Ordering::Relaxed);
    }
    /// Fraction done.
    pub fn fraction(&self) -> f32 {
        self.progress.fraction()
    }
}

#[cfg(not(target_arch = "wasm32"))]
fn run_off_ui(name: &str, body: impl FnOnce() + Send + 'static) {
    let spawned = std::thread::Builder::new().name(format!("canopus-{name}")).spawn(body);
    if let Err(e) = spawned {
        eprintln!("canopus gui: cannot start a worker thread for {name}: {e}");
    }
}

#[cfg(target_arch = "wasm32")]
thread_local! {
    /// Jobs waiting for a frame (wasm32 has one thread: the page's).
    static QUEUE: std::cell::RefCell<std::collections::VecDeque<Box<dyn FnOnce()>>> = Default::default();
}

#[cfg(target_arch = "wasm32")]
fn run_off_ui(_name: &str, body: impl FnOnce() + Send + 'static) {
    QUEUE.with(|q| q.borrow_mut().push_back(Box::new(body)));
}

/// Runs the oldest queued job, if any (wasm32; called once per frame before the jobs are
/// polled, so the page repaints between jobs). Returns whether one ran. On native, jobs run on
/// their own threads and this does nothing.
pub fn run_queued() -> bool {
    #[cfg(target_arch = "wasm32")]
    {
        let next = QUEUE.with(|q| q.borrow_mut().pop_front());
        if let Some(body) = next {
            body();
            return true;
        }
    }
    false
}

/// A slot for at most one job of a kind: starting a new one cancels the old.
pub struct Slot<T> {
    job: Option<Job<T>>,
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Slot { job: None }
    }
}

impl<T: Send + 'static> Slot<T> {
    /// Cancels the running job, if any, and starts `work`.
    pub fn start<F>(&mut self, name: &str, ctx: &egui::Context, work: F)
    where
        F: FnOnce(&Progress) -> crate::Result<T> + Send + 'static,
    {
        if let Some(old) = self.job.take() {
            old.cancel();
        }
        self.job = Some(Job::spawn(name, ctx, work));
    }
}

impl<T> Slot<T> {
    /// The result when the job has just ended.
    pub fn poll(&mut self) -> Option<JobResult<T>> {
        let r = self.job.as_mut()?.poll();
        if let Some(r) = &r {
            let name = self.job.take().map(|j| j.name).unwrap_or_default();
            // The browser console (web build); no logger is installed on the desktop.
            match r {
                Ok(_) => log::info!("canopus: {name} done"),
                Err(e) => log::warn!("canopus: {name} failed: {e}"),
            }
        }
        r
    }
    /// Whether a job runs.
    pub fn busy(&self) -> bool {
        self.job.is_some()
    }
    /// Name and progress of the running job.
    pub fn status(&self) -> Option<(&str, f32)> {
        self.job.as_ref().map(|j| (j.name.as_str(), j.fraction()))
    }
    /// Cancels the running job.
    pub fn cancel(&mut self) {
        if let Some(j) = self.job.take() {
            j.cancel();
        }
    }
}
