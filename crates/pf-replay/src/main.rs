//! `pf-replay`: replay recordings through the particle filter, compare runs, simulate.

use std::process::ExitCode;

fn main() -> ExitCode {
    keep_freed_memory();
    pf_replay::cli::main_with_args(std::env::args_os())
}

/// Makes glibc's malloc keep freed memory for the next allocation instead of returning it to
/// the kernel. By default a block of 128 KB or more is its own mapping, unmapped when freed
/// (the threshold then adapts upward, block by block), and a heap whose free top exceeds
/// twice that is trimmed: the next such block is fresh memory again, zeroed and faulted in
/// page by page. A replay allocates many such blocks once and again (the 4 MB map chunk
/// decompressed three times, the global initialisation's candidate arrays, each message
/// chunk): on robotdata1 (defaults, AMD EPYC VM, 2 threads) 21,920 page faults per run,
/// 12,290 with these two settings; median of 7 interleaved runs, CPU (`perf stat`
/// task-clock) 784 -> 756 ms and wall 601 -> 566 ms, the first 0.1 s alone (`--end 0.1`)
/// 221 -> 191 ms CPU and 174 -> 148 ms wall; peak RSS 112 -> 115 MB. 32 MB is the largest
/// threshold `mallopt` accepts on 64-bit.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn keep_freed_memory() {
    // SAFETY: `mallopt` only sets two of malloc's parameters (it takes malloc's own lock);
    // no memory is touched. A refused value (return 0) leaves glibc's default.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
    }
}

/// Other C libraries keep their own policy.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_memory() {}
