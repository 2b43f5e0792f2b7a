//! The process's memory: freed heap given back to the system.

/// Give the heap's free pages back to the system. glibc keeps what a
/// process frees for its later allocations, so without this a run's peak
/// resident set holds what was freed before it: the bed file's text and
/// the preflight's at the start of a phase, the world's while the series
/// is encoded at the end. Called once per phase and once at a run's end;
/// it takes microseconds to a millisecond. Elsewhere than glibc a no-op.
pub fn release_freed() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free heap pages to the system; it
    // touches no live allocation.
    unsafe {
        libc::malloc_trim(0);
    }
}
