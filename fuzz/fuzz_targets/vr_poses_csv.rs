#![no_main]
//! Target `vr_poses_csv`: its body is `bodies::run("vr_poses_csv", …)` in fuzz/bodies.rs,
//! which tests/fuzz_corpus.rs also runs on the committed corpus in every
//! `cargo test` (docs/reliability.md).
use libfuzzer_sys::fuzz_target;

#[path = "../bodies.rs"]
mod bodies;

fuzz_target!(|data: &[u8]| {
    assert!(bodies::run("vr_poses_csv", data));
});
