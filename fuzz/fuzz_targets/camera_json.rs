#![no_main]
//! `load_intrinsics` (`?intrinsics=<file>`, `vrparity detect --camera`) of
//! the fuzzer's bytes as a file: our JSON, a session.json, or anything else
//! (handed to OpenCV's FileStorage). What loads is within the physical ranges.
use libfuzzer_sys::fuzz_target;
use std::io::Write;

fuzz_target!(|data: &[u8]| {
    let mut file = tempfile::NamedTempFile::new().expect("temporary file");
    file.write_all(data).expect("write");
    if let Ok(k) = vrparity::camera::intrinsics_file::load_intrinsics(file.path()) {
        assert!(k.validate().is_ok());
        assert!(k.width >= 1 && k.width <= 16_384 && k.height >= 1 && k.height <= 16_384);
    }
});
