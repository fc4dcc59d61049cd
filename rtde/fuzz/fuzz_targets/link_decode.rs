//! libFuzzer target: the byte link's resynchronising decoder on arbitrary bytes
//! (rbfst_rtde_fuzz::check_link_decode).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    rbfst_rtde_fuzz::check_link_decode(data);
});
