//! Links the BLAS and LAPACK that clarabel's SDP cones call (its `sdp` feature declares them and
//! links nothing). The system's OpenBLAS, found with pkg-config where it has a `.pc` file (Debian's
//! `libopenblas-dev` has one); else `-lopenblas` on the default search path, or the library named
//! by `BELIEFSTEER_BLAS` (for example `BELIEFSTEER_BLAS=blas,lapack` for the reference libraries).
//!
//! The `openblas-src` crate did this before, but its build dependencies (a downloader with TLS, for
//! building OpenBLAS from source, which we never do) were a fifth of a clean build.

fn main() {
    println!("cargo:rerun-if-env-changed=BELIEFSTEER_BLAS");
    if std::env::var("DOCS_RS").is_ok() {
        return;
    }
    if let Ok(libs) = std::env::var("BELIEFSTEER_BLAS") {
        for lib in libs.split(',').map(str::trim).filter(|l| !l.is_empty()) {
            println!("cargo:rustc-link-lib=dylib={lib}");
        }
        return;
    }
    if pkg_config::Config::new().probe("openblas").is_err() {
        println!("cargo:rustc-link-lib=dylib=openblas");
    }
}
