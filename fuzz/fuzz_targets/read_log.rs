//! `tpm check-limits`'s path: any bytes read back as a run log (`CommandLog::from_bytes`: the
//! damage check, then the `mcap` crate's readers and the protobuf messages). Promise: an error
//! or a log, never a panic, a hang or an unbounded allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(log) = record::CommandLog::from_bytes(Path::new("fuzz.mcap"), data) {
        assert_eq!(log.t.len(), log.commanded.len(), "one command a tick");
        if let Some(q) = &log.measured_q {
            assert_eq!(q.len(), log.t.len(), "one measured position set a tick");
            let joints = log.joint_names.len();
            assert!(q.iter().all(|row| row.len() == joints), "one position a joint");
        }
    }
});
