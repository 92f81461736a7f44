//! Fuzzes the CARMEN log reader (plain or gzip) and the conversion of what
//! it reads to a stream.
#![no_main]

use diptych_datasets::carmen::{CarmenReadOptions, CarmenStreamOptions, read_carmen};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(log) = read_carmen(data, Path::new("fuzz.clf"), &CarmenReadOptions::default()) {
        let _ = log.to_stream(&CarmenStreamOptions::default());
    }
});
