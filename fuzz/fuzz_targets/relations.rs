//! Fuzzes the reader of Kümmerle et al.'s relations files.
#![no_main]

use diptych_datasets::relations::read_relations;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = read_relations(text, Path::new("fuzz.relations"));
    }
});
