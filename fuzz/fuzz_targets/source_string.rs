#![no_main]
//! Source strings: `SourceSpec::parse`, then `vrp_open_source` and
//! `vrp_close_source` with the same string: documented statuses only.
use libfuzzer_sys::fuzz_target;
use std::ffi::CString;
use vrparity::ffi::*;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = vrparity::camera::source::SourceSpec::parse(text);
    let Ok(source) = CString::new(text) else {
        return;
    };
    let mut ctx = std::ptr::null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    let status = unsafe { vrp_open_source(ctx, source.as_ptr()) };
    assert!(
        matches!(
            status,
            VrpStatus::Ok
                | VrpStatus::InvalidArgument
                | VrpStatus::NotSupported
                | VrpStatus::IoError
                | VrpStatus::BadFile
                | VrpStatus::InvalidConfig
                | VrpStatus::CameraNotSet
        ),
        "vrp_open_source({text:?}): {status:?}"
    );
    assert_eq!(unsafe { vrp_close_source(ctx) }, VrpStatus::Ok);
    unsafe { vrp_context_destroy(ctx) };
});
