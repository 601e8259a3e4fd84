//! `recover` on damaged logs the fuzzer found (fuzz/seeds/recover/crash-*): a log whose good
//! chunks are followed by a chunk with a record length no chunk can hold, or by a record too
//! short for its own header. Each must keep the good chunks and drop the damaged record,
//! without reserving the claimed bytes (an abort), overflowing or slicing out of bounds (a
//! panic). The damaged chunks are built by hand, byte by byte, after the MCAP
//! spec: not by the `mcap` crate whose reader is under test.

use record::recover::recover;
use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

const ATTACHMENT: u8 = 0x09;
const CHUNK: u8 = 0x06;
const DATA_END: u8 = 0x0F;
const MESSAGE: u8 = 0x05;

/// A log of two ticks (two messages at t = 1 and t = 2 ns each), in small uncompressed chunks,
/// cut before its DataEnd record as a SIGKILL leaves it.
fn good_prefix() -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(64))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let schema = w.add_schema("s", "jsonschema", b"{}").unwrap();
    let a = w
        .add_channel(schema, "/a", "json", &BTreeMap::new())
        .unwrap();
    let b = w
        .add_channel(schema, "/b", "json", &BTreeMap::new())
        .unwrap();
    for (t, channel) in [(1, a), (1, b), (2, a), (2, b)] {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 0,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, b"{}").unwrap();
    }
    w.finish().unwrap();
    let bytes = w.into_inner().into_inner();
    let mut at = 8;
    loop {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if bytes[at] == DATA_END {
            return bytes[..at].to_vec();
        }
        at += 9 + len;
    }
}

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

/// A chunk record holding `payload` under `compression`: `uncompressed_size` and
/// `compressed_size` as claimed (the bytes after `compressed_size` are the chunk's padding), no
/// CRC (0: not checked).
fn chunk(
    compression: &str,
    uncompressed_size: u64,
    compressed_size: u64,
    payload: &[u8],
) -> Vec<u8> {
    let mut body = Vec::new();
    body.extend_from_slice(&3u64.to_le_bytes()); // message_start_time
    body.extend_from_slice(&3u64.to_le_bytes()); // message_end_time
    body.extend_from_slice(&uncompressed_size.to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes()); // uncompressed_crc
    body.extend_from_slice(&(compression.len() as u32).to_le_bytes());
    body.extend_from_slice(compression.as_bytes());
    body.extend_from_slice(&compressed_size.to_le_bytes());
    body.extend_from_slice(payload);
    record(CHUNK, &body)
}

/// A zstd frame holding `content` as one raw block (RFC 8878 §3.1.1: single segment, a
/// one-byte content size, block header `last | raw | size << 3`).
fn zstd_raw_frame(content: &[u8]) -> Vec<u8> {
    assert!(content.len() < 256);
    let mut f = 0xFD2F_B528u32.to_le_bytes().to_vec();
    f.push(0x20);
    f.push(content.len() as u8);
    let block = 1 | ((content.len() as u32) << 3);
    f.extend_from_slice(&block.to_le_bytes()[..3]);
    f.extend_from_slice(content);
    f
}

/// A message record's opcode and length claiming `len` bytes, then `bytes` bytes of it.
fn message_head(len: u64, bytes: usize) -> Vec<u8> {
    let mut m = vec![MESSAGE];
    m.extend_from_slice(&len.to_le_bytes());
    m.resize(9 + bytes, 0);
    m
}

/// Recovers `log`; the output must read back whole with the messages recover counted.
fn recovered(log: &[u8]) -> record::recover::Recovered {
    let (done, out) = recover(
        log,
        Cursor::new(Vec::new()),
        Path::new("in.mcap.part"),
        Path::new("out.mcap"),
    )
    .expect("a log with a good start is recovered");
    let bytes = out.into_inner();
    assert!(mcap::Summary::read(&bytes).unwrap().is_some());
    let messages = mcap::MessageStream::new(&bytes).unwrap().count() as u64;
    assert_eq!(messages, done.messages);
    done
}

#[test]
fn the_good_prefix_alone_recovers_both_ticks() {
    // The reference for the damaged logs below: the last tick (t = 2) is kept since it has as
    // many messages as the one before.
    let done = recovered(&good_prefix());
    assert_eq!((done.ticks, done.messages), (2, 4));
}

#[test]
fn a_zstd_chunk_whose_record_claims_2_pow_63_bytes_is_dropped_not_reserved() {
    let mut log = good_prefix();
    let reference = recovered(&log);
    let content = message_head(1 << 63, 20);
    let frame = zstd_raw_frame(&content);
    log.extend(chunk(
        "zstd",
        content.len() as u64,
        frame.len() as u64,
        &frame,
    ));
    let done = recovered(&log);
    assert_eq!(done, reference, "the damaged chunk adds nothing");
}

#[test]
fn an_uncompressed_chunk_whose_record_runs_into_its_padding_is_dropped_without_overflow() {
    let mut log = good_prefix();
    let reference = recovered(&log);
    // A 109-byte record in a chunk of 20 bytes and 89 of padding: the mcap reader took the
    // record whole and its `compressed_remaining -= 9 + len` overflowed.
    let content = message_head(100, 100);
    log.extend(chunk("", content.len() as u64, 20, &content));
    let done = recovered(&log);
    assert_eq!(done, reference, "the damaged chunk adds nothing");
}

#[test]
fn an_attachment_shorter_than_its_own_header_ends_the_recovery_without_a_panic() {
    let mut log = good_prefix();
    let reference = recovered(&log);
    // log_time, create_time, name "", media_type "", data_len: 32 bytes of header and no room
    // for the CRC after it (mcap's parser sliced body[32..28]).
    log.extend(record(ATTACHMENT, &[0; 32]));
    let done = recovered(&log);
    let lost = record::recover::Recovered {
        lost_bytes: 9 + 32,
        ..reference
    };
    assert_eq!(
        done, lost,
        "what came before is kept, the record counts as lost"
    );
}

#[test]
fn a_chunk_claiming_2_pow_60_uncompressed_bytes_fails_the_damage_check_not_the_allocator() {
    // Found by the read_log target: `check_damage`, unlike `recover`, took the claimed size as
    // the record length limit, and a record claiming 2^59 bytes went to the reader's buffer.
    let mut log = good_prefix();
    let content = message_head(1 << 59, 8);
    let frame = zstd_raw_frame(&content);
    log.extend(chunk("zstd", 1 << 60, frame.len() as u64, &frame));
    assert!(record::recover::check_damage(&log).is_err());
    assert_eq!(recovered(&log), recovered(&good_prefix()));
}

#[test]
fn the_fuzzers_crash_inputs_recover_without_a_panic() {
    let mut crashes = 0;
    for path in fixtures::fuzz_crashes("recover") {
        let bytes = std::fs::read(&path).unwrap();
        let _ = recover(
            &bytes[..],
            Cursor::new(Vec::new()),
            &path,
            Path::new("out.mcap"),
        );
        crashes += 1;
    }
    assert!(crashes >= 4, "the crash inputs are in fuzz/seeds/recover");
}
