//! Fuzz target `legacy`: the body is `pbvr_fuzz::legacy` (fuzz/src/lib.rs), which the ordinary test
//! `crates/pbvr-core/tests/fuzz_regressions.rs` also runs on `fuzz/regressions/legacy/`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| pbvr_fuzz::legacy(data));
