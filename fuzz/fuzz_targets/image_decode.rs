#![no_main]
//! Target `image_decode`: its body is `bodies::run("image_decode", …)` in fuzz/bodies.rs,
//! which tests/fuzz_corpus.rs also runs on the committed corpus in every
//! `cargo test` (docs/reliability.md).
use libfuzzer_sys::fuzz_target;

#[path = "../bodies.rs"]
mod bodies;

fuzz_target!(|data: &[u8]| {
    assert!(bodies::run("image_decode", data));
});
