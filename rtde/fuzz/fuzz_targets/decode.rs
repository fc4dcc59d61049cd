//! libFuzzer target: every decoding path of rbfst-rtde on arbitrary bytes
//! (both directions, protocol v1 and v2, the FrameReader whole and chunked,
//! data packages against several recipes). See rbfst_rtde::fuzzing.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    rbfst_rtde::fuzzing::check_decode(data);
});
