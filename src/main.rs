//! The `canopus` command line: thin sinks over the library stages. Built for wasm32
//! (scripts/web_build.sh), the same binary is the browser entry instead: it starts the app on
//! the page's canvas.

#[cfg(not(target_arch = "wasm32"))]
mod cli;

#[cfg(not(target_arch = "wasm32"))]
fn main() -> std::process::ExitCode {
    use clap::Parser;
    restore_sigpipe();
    keep_freed_memory();
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("canopus: error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Lets `canopus ... | head` end quietly: Rust ignores SIGPIPE, so printing to a closed pipe
/// would panic; the default action ends the process as other command-line tools do.
#[cfg(not(target_arch = "wasm32"))]
fn restore_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal disposition to its default before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Lets glibc's allocator keep freed buffers for reuse: the overhead stages allocate and free
/// grids of tens of MB per tile, and by default glibc returns those to the kernel (mmap /
/// heap trimming), so every tile paid its page faults again (12 % of a 5000 x 5000 run).
/// Allocations up to 32 MB (glibc's maximum) come from the heap, and the heap is not trimmed.
#[cfg(not(target_arch = "wasm32"))]
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator thresholds; called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        // One arena: a rayon worker's own arena gives its big buffers back to the kernel.
        libc::mallopt(libc::M_ARENA_MAX, 1);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}

/// The browser entry (web/index.html, scripts/web_build.sh): the inspection tool on the canvas
/// `canopus_canvas`.
#[cfg(all(target_arch = "wasm32", feature = "gui"))]
fn main() {
    canopus::web::start("canopus_canvas");
}

#[cfg(all(target_arch = "wasm32", not(feature = "gui")))]
fn main() {
    panic!("the web build needs the `gui` feature: scripts/web_build.sh enables it");
}
