//! Drift check for the committed C header: regenerates `include/vrparity.h` in
//! memory with the pinned cbindgen (dev-dependency `=0.29.4`) from `src/ffi/`
//! and fails on any difference. `VRPARITY_BLESS=1 cargo test --test header`
//! rewrites the committed header instead.

use std::path::Path;

fn generate() -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config =
        cbindgen::Config::from_file(root.join("cbindgen.toml")).expect("cbindgen.toml must parse");
    let mut out = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        // Only the ABI module: items elsewhere in the crate never leak into the header.
        .with_src(root.join("src/ffi/mod.rs"))
        .generate()
        .expect("cbindgen must parse src/ffi")
        .write(&mut out);
    String::from_utf8(out).expect("cbindgen output is UTF-8")
}

#[test]
fn committed_header_matches_cbindgen_output() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("include/vrparity.h");
    let generated = generate();
    if std::env::var_os("VRPARITY_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &generated).expect("write include/vrparity.h");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed == generated {
        return;
    }
    let first_diff = committed
        .lines()
        .zip(generated.lines())
        .position(|(a, b)| a != b)
        .unwrap_or_else(|| committed.lines().count().min(generated.lines().count()));
    let line = |s: &str| {
        s.lines()
            .nth(first_diff)
            .unwrap_or("<end of file>")
            .to_owned()
    };
    panic!(
        "include/vrparity.h is out of date with src/ffi (first difference at line {}):\n\
         committed: {}\n\
         generated: {}\n\
         Regenerate it with `VRPARITY_BLESS=1 cargo test --test header` and commit it.",
        first_diff + 1,
        line(&committed),
        line(&generated),
    );
}
