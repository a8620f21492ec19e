//! The system's OpenBLAS, linked by the build script (see `Cargo.toml`): BLAS and LAPACK symbols
//! for `blas-src`/`lapack-src`, as crates.io's `openblas-src` with its `system` feature gives.
#![no_std]
