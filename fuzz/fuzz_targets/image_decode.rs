#![no_main]
//! Frame and photo decoding (PNG and JPEG, by content) of the fuzzer's
//! bytes, bounded by the side and allocation limits; once more as a session
//! frame that must be 64x48. Whatever decodes has the size it says.
use libfuzzer_sys::fuzz_target;
use vrparity::camera::decode_image;

fuzz_target!(|data: &[u8]| {
    if let Ok(image) = decode_image(data, "fuzz", None) {
        assert_eq!(image.pixels.len(), image.width as usize * image.height as usize);
        assert!(image.width <= 16_384 && image.height <= 16_384);
    }
    if let Ok(image) = decode_image(data, "fuzz", Some((64, 48))) {
        assert_eq!((image.width, image.height), (64, 48));
    }
});
