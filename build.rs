//! Link the `cannonball` binary as a position-dependent executable on
//! Linux: its ~130 000 internal pointers (polars' tables, trait objects)
//! are then fixed at link time instead of relocated by the loader at every
//! start, which read 3 MB of relocations and wrote 2.4 MB of pointer pages
//! into every process (`--version` resident: 8.8 MB as PIE, 3.4 MB not).
//! On the 20 000-bead frictional bed that is the difference between a peak
//! at LAMMPS's and 5 MB below it (docs/speed.md). The cost: the binary's
//! own image loads at a fixed address (no ASLR for it; libraries, stack
//! and heap keep theirs). Only the final link changes: the objects stay
//! position-independent, and tests and dependencies are linked as before.
fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if os == "linux" {
        println!("cargo::rustc-link-arg-bins=-no-pie");
    }
}
