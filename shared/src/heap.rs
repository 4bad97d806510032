//! The allocator's tunables, set once at the start of every binary, and the process's own
//! peak memory.
//!
//! The baselines' trainers build batch matrices of a few hundred kilobytes to a few tens of
//! megabytes on every train step and free them at its end. glibc's defaults give that memory
//! back to the kernel (`brk` down) whenever the heap's free top passes the trim threshold, so
//! the next step faults every page in again: a QMIX run on the maze spent 9 of its 21 CPU
//! seconds in the kernel's page-fault path. Keeping freed memory in the heap changes no
//! number, only where the memory comes from; the price is that a process keeps its peak heap
//! until it exits.

/// Blocks up to this size come from the heap rather than from their own `mmap`: the ceiling
/// glibc puts on its own dynamic threshold on 64-bit targets (`DEFAULT_MMAP_THRESHOLD_MAX`).
pub const MMAP_THRESHOLD: usize = 32 << 20;
/// Free memory at the top of the heap up to this size is kept rather than returned.
pub const TRIM_THRESHOLD: usize = 1 << 30;

/// Set the tunables; `true` when glibc took every value (always `true` off glibc, where
/// nothing is set). Call before any thread starts.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets allocator parameters; it is called before other threads
        // exist, and glibc takes its own lock anyway.
        unsafe {
            let mmap = libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD as libc::c_int);
            let trim = libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD as libc::c_int);
            mmap == 1 && trim == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        true
    }
}

/// This process's own peak resident memory in KiB (Linux's `VmHWM` in `/proc/self/status`),
/// if the system says. Only this process: not its children, and not a process it `exec`ed
/// from (`getrusage(RUSAGE_CHILDREN)` after `cargo build && exec maal` counts the compiler).
pub fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(all(test, target_os = "linux", target_env = "gnu"))]
mod tests {
    use super::*;

    /// Minor page faults of the calling thread so far.
    fn minor_faults() -> i64 {
        // SAFETY: getrusage writes into the struct it is given.
        unsafe {
            let mut u: libc::rusage = std::mem::zeroed();
            assert_eq!(libc::getrusage(libc::RUSAGE_THREAD, &mut u), 0);
            u.ru_minflt
        }
    }

    /// A train step's pattern: a hundred 400 kB matrices (40 MB, above the old 16 MB trim
    /// threshold and far above glibc's default), written, then all freed. Once the first
    /// round has grown the heap, later rounds must reuse its pages rather than fault them in
    /// again; with glibc's defaults every round faults about 10,000 pages.
    #[test]
    fn freed_train_step_memory_is_reused_without_page_faults() {
        assert!(keep_freed_memory(), "glibc refused a tunable");
        let round = || {
            let blocks: Vec<Vec<u8>> = (0..100).map(|i| vec![i as u8 | 1; 400 << 10]).collect();
            std::hint::black_box(&blocks);
        };
        round();
        let before = minor_faults();
        for _ in 0..10 {
            round();
        }
        let faults = minor_faults() - before;
        assert!(faults < 2000, "{faults} page faults in 10 rounds of 40 MB");
    }
}
