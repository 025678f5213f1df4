//! Builds SQLite's recovery extension (vendor/sqlite-recover, see its README) against the
//! SQLite that libsqlite3-sys bundles, so that the `.db3` readers can read past damaged pages.

fn main() {
    let dir = std::path::Path::new("vendor/sqlite-recover");
    let include = std::env::var("DEP_SQLITE3_INCLUDE")
        .expect("libsqlite3-sys (bundled) exports its include directory");
    let mut build = cc::Build::new();
    for f in ["sqlite3recover.c", "dbdata.c"] {
        let p = dir.join(f);
        println!("cargo:rerun-if-changed={}", p.display());
        build.file(p);
    }
    println!("cargo:rerun-if-changed=vendor/sqlite-recover/sqlite3recover.h");
    build
        .include(dir)
        .include(include)
        .warnings(false)
        .compile("sqlite3recover");
}
