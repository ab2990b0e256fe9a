//! The checked-in header is what cbindgen makes of the source.

use std::path::PathBuf;

#[test]
fn the_checked_in_header_is_current() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let bindings = cbindgen::Builder::new()
        .with_src(dir.join("src/lib.rs"))
        .with_config(config)
        .generate()
        .expect("cbindgen");
    let mut fresh = Vec::new();
    bindings.write(&mut fresh);
    let path = dir.join("include/footfall.h");
    if std::env::var_os("FOOTFALL_BLESS").is_some() {
        std::fs::write(&path, &fresh).expect("write the header");
        return;
    }
    let checked = std::fs::read(&path).unwrap_or_default();
    assert!(
        checked == fresh,
        "capi/include/footfall.h is stale: run `FOOTFALL_BLESS=1 cargo test -p footfall-capi --test header` and commit it"
    );
}
