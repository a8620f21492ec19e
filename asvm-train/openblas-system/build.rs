//! Links the system's OpenBLAS as a shared library (`-lopenblas`), searched in `OPENBLAS_LIB_DIR`
//! first when it is set, then in the linker's default paths (Debian's libopenblas-dev puts
//! libopenblas.so there). The `static` feature, which clarabel asks for, is accepted and changes
//! nothing: crates.io's openblas-src with `system` resolves it through pkg-config, which on Debian
//! links the shared library from the system path too.
fn main() {
    println!("cargo:rerun-if-env-changed=OPENBLAS_LIB_DIR");
    if let Ok(dir) = std::env::var("OPENBLAS_LIB_DIR") {
        println!("cargo:rustc-link-search=native={dir}");
    }
    println!("cargo:rustc-link-lib=dylib=openblas");
}
