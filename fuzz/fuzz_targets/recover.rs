//! `tpm recover`'s path: whatever bytes a cut-off or damaged `.mcap.part` holds, rewritten by
//! `record::recover::recover`. Promise: an error, or an MCAP file that reads back whole (its
//! summary, and exactly the messages it says it saved); never a panic, a hang or an unbounded
//! allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::io::Cursor;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let output = Cursor::new(Vec::new());
    let Ok((done, output)) = record::recover::recover(
        data,
        output,
        Path::new("fuzz.mcap.part"),
        Path::new("fuzz.mcap"),
    ) else {
        return;
    };
    let bytes = output.into_inner();
    let summary = mcap::Summary::read(&bytes).expect("the recovered log has a readable summary");
    assert!(summary.is_some(), "the recovered log has a summary section");
    let mut messages = 0u64;
    for message in mcap::MessageStream::new(&bytes).expect("the recovered log starts as MCAP") {
        message.expect("every message of the recovered log reads back");
        messages += 1;
    }
    assert_eq!(messages, done.messages, "the messages recover says it saved");
});
