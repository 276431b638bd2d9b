//! Fuzz target: the c3d reader on arbitrary bytes; it may refuse them, never panic, and a take
//! that reads comes back the same through the c3d writer (`fuzzing::reader` asserts it).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = markerskin::fuzzing::reader("c3d", data);
});
