//! The benchmarks are in benches/; a package needs a library or a binary beside them.
