#![no_main]
//! `vrp_load` of the fuzzer's bytes as a calibration file, on one context:
//! only the documented statuses, and a refused file changes nothing.
use libfuzzer_sys::fuzz_target;
use std::ffi::CString;
use std::io::Write;
use vrparity::calibration::SavedCalibration;
use vrparity::ffi::*;

fuzz_target!(|data: &[u8]| {
    let _ = std::str::from_utf8(data).map(SavedCalibration::from_json);
    let mut file = tempfile::NamedTempFile::new().expect("temporary file");
    file.write_all(data).expect("write");
    let path = CString::new(file.path().to_str().expect("UTF-8 path")).expect("no NUL");
    let mut ctx = std::ptr::null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    let mut before = std::mem::MaybeUninit::<VrpConfig>::uninit();
    assert_eq!(unsafe { vrp_get_config(ctx, before.as_mut_ptr()) }, VrpStatus::Ok);
    let status = unsafe { vrp_load(ctx, path.as_ptr()) };
    assert!(
        matches!(
            status,
            VrpStatus::Ok | VrpStatus::IoError | VrpStatus::BadFile | VrpStatus::InvalidConfig
        ),
        "vrp_load: {status:?}"
    );
    if status != VrpStatus::Ok {
        let mut after = std::mem::MaybeUninit::<VrpConfig>::uninit();
        assert_eq!(unsafe { vrp_get_config(ctx, after.as_mut_ptr()) }, VrpStatus::Ok);
        assert_eq!(unsafe { before.assume_init() }, unsafe { after.assume_init() });
    }
    unsafe { vrp_context_destroy(ctx) };
});
