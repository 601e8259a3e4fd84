//! `tpm run` and its log, end to end: the same scene gives the same bytes, and Ctrl-C leaves a
//! finished file holding every tick up to the interruption.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("record_cli");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn scene(name: &str) -> String {
    format!("{}/scenes/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Metadata records by name.
type Metadata = BTreeMap<String, BTreeMap<String, String>>;

/// (topic, log time) of every message, and the metadata records.
fn read(path: &Path) -> (Vec<(String, u64)>, Metadata) {
    let bytes = std::fs::read(path).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "the file has a summary: it was finished"
    );
    let messages = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.expect("every message decodes");
            (m.channel.topic.clone(), m.log_time)
        })
        .collect();
    let mut metadata = BTreeMap::new();
    for rec in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = rec.unwrap() {
            metadata.insert(m.name, m.metadata);
        }
    }
    (messages, metadata)
}

fn validate(path: &Path) {
    let validator = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/tools/mcap-check/validate_mcap.py"
    );
    let has_deps = Command::new("python3")
        .args(["-c", "import mcap, foxglove_schemas_protobuf"])
        .status();
    if !Path::new(validator).exists() || !has_deps.is_ok_and(|s| s.success()) {
        eprintln!(
            "note: the Python MCAP validator or its packages are missing; .ci/run installs them"
        );
        return;
    }
    let out = Command::new("python3")
        .arg(validator)
        .arg(path)
        .arg("--strict")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "validator: {stdout}");
    assert!(
        stdout.lines().last().unwrap_or("").starts_with("OK"),
        "{stdout}"
    );
}

/// Byte-identical files (hence the same SHA-256) from two runs of one scene.
#[test]
fn two_runs_of_one_scene_give_identical_files() {
    let run = |name: &str| {
        let out = tmp(name);
        let status = Command::new(env!("CARGO_BIN_EXE_tpm"))
            .args(["run", &scene("near.toml"), "--duration", "1", "--out"])
            .arg(&out)
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success());
        std::fs::read(out).unwrap()
    };
    let a = run("same-a.mcap");
    let b = run("same-b.mcap");
    assert!(a.len() > 100_000, "a real log: {} bytes", a.len());
    assert!(a == b, "the two files differ");
}

/// SIGINT mid-run: the run stops at the next tick, exits 130, says so, and the log is
/// finished, readable, validated, with one message per tick on /tf for every tick from 0 to
/// the last one, consecutive.
#[test]
fn ctrl_c_leaves_a_finished_log_with_every_tick() {
    let out = tmp("interrupted.mcap");
    let _ = std::fs::remove_file(&out);
    let child = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .args(["run", &scene("near.toml"), "--duration", "600", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while !out.exists() && started.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(400));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let output = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(130),
        "stdout {stdout} stderr {stderr}"
    );
    assert!(stdout.contains("INTERRUPTED"), "{stdout}");
    assert!(stderr.contains("interrupted"), "{stderr}");

    let (messages, metadata) = read(&out);
    assert_eq!(metadata["run_end"]["status"], "interrupted");
    let offset: u64 = metadata
        .values()
        .find_map(|m| m.get("log_time_offset_ns"))
        .expect("offset")
        .parse()
        .unwrap();
    let tf: Vec<u64> = messages
        .iter()
        .filter(|(t, _)| t == "/tf")
        .map(|(_, time)| time - offset)
        .collect();
    assert!(
        tf.len() > 10 && tf.len() < 600_000,
        "{} ticks logged",
        tf.len()
    );
    for (k, time) in tf.iter().enumerate() {
        assert_eq!(
            *time,
            k as u64 * 1_000_000,
            "tick {k} is at {time} ns: ticks are missing or repeated"
        );
    }
    let ticks: u64 = metadata["run_end"]["ticks"].parse().unwrap();
    assert_eq!(ticks as usize, tf.len());
    for topic in [
        "/joint_states",
        "/command",
        "/control/tasks",
        "/control/distances",
        "/control/priority",
    ] {
        assert_eq!(
            messages.iter().filter(|(t, _)| t == topic).count(),
            tf.len(),
            "{topic}"
        );
    }
    validate(&out);
}
