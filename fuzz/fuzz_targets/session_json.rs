#![no_main]
//! `RecordedSession::parse` with the fuzzer's bytes as session.json
//! (the other files valid): errors, never a panic, a hang or a blow-up.
use libfuzzer_sys::fuzz_target;

#[path = "session_common.rs"]
mod session_common;

fuzz_target!(|data: &[u8]| {
    session_common::parse_with(session_common::Replace::SessionJson, data);
});
