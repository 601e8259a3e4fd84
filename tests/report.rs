//! `tpm report` end to end on shortened runs: every figure and the table are written, and the
//! table's numbers equal those recomputed from the MCAP logs. The logs are decoded here by an
//! independent route: a small protobuf wire reader driven by the schemas stored in each file,
//! so the check shares no code with the recorder or the report.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

// ---------------------------------------------------------------------------------------------
// Protobuf, from the wire format and the FileDescriptorSet in the file.

#[derive(Clone, Debug)]
enum Value {
    F64(f64),
    Int(i128),
    Str(String),
    Msg(Msg),
}

type Msg = BTreeMap<String, Vec<Value>>;

#[derive(Clone, Debug)]
struct Field {
    name: String,
    kind: u64,
    type_name: String,
}

/// Message types by full name (".package.Name"), each field by number.
#[derive(Default)]
struct Types(HashMap<String, HashMap<u64, Field>>);

fn varint(b: &mut &[u8]) -> u64 {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let (byte, rest) = b.split_first().expect("truncated varint");
        *b = rest;
        v |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return v;
        }
    }
    panic!("varint too long")
}

fn take<'a>(b: &mut &'a [u8], n: usize) -> &'a [u8] {
    let (head, rest) = b.split_at(n);
    *b = rest;
    head
}

/// (field number, wire type, payload) of every field of one message.
enum Wire<'a> {
    Varint(u64),
    Fixed64(u64),
    Fixed32(u32),
    Bytes(&'a [u8]),
}

fn fields(mut b: &[u8]) -> Vec<(u64, Wire<'_>)> {
    let mut out = Vec::new();
    while !b.is_empty() {
        let key = varint(&mut b);
        let wire = match key & 7 {
            0 => Wire::Varint(varint(&mut b)),
            1 => Wire::Fixed64(u64::from_le_bytes(take(&mut b, 8).try_into().unwrap())),
            2 => {
                let n = varint(&mut b) as usize;
                Wire::Bytes(take(&mut b, n))
            }
            5 => Wire::Fixed32(u32::from_le_bytes(take(&mut b, 4).try_into().unwrap())),
            w => panic!("wire type {w}"),
        };
        out.push((key >> 3, wire));
    }
    out
}

fn string(b: &[u8]) -> String {
    String::from_utf8(b.to_vec()).expect("utf-8")
}

impl Types {
    fn add_message(&mut self, prefix: &str, b: &[u8]) {
        let mut name = String::new();
        let mut fs = HashMap::new();
        let mut nested = Vec::new();
        for (n, w) in fields(b) {
            match (n, w) {
                (1, Wire::Bytes(s)) => name = string(s),
                (2, Wire::Bytes(f)) => {
                    let mut field = Field {
                        name: String::new(),
                        kind: 0,
                        type_name: String::new(),
                    };
                    let mut number = 0;
                    for (k, w) in fields(f) {
                        match (k, w) {
                            (1, Wire::Bytes(s)) => field.name = string(s),
                            (3, Wire::Varint(v)) => number = v,
                            (5, Wire::Varint(v)) => field.kind = v,
                            (6, Wire::Bytes(s)) => field.type_name = string(s),
                            _ => {}
                        }
                    }
                    fs.insert(number, field);
                }
                (3, Wire::Bytes(m)) => nested.push(m),
                _ => {}
            }
        }
        let full = format!("{prefix}.{name}");
        for m in nested {
            self.add_message(&full, m);
        }
        self.0.insert(full, fs);
    }

    fn from_descriptor_set(data: &[u8]) -> Types {
        let mut types = Types::default();
        for (n, w) in fields(data) {
            if let (1, Wire::Bytes(file)) = (n, w) {
                let mut package = String::new();
                let mut messages = Vec::new();
                for (k, w) in fields(file) {
                    match (k, w) {
                        (2, Wire::Bytes(p)) => package = string(p),
                        (4, Wire::Bytes(m)) => messages.push(m),
                        _ => {}
                    }
                }
                let prefix = if package.is_empty() {
                    String::new()
                } else {
                    format!(".{package}")
                };
                for m in messages {
                    types.add_message(&prefix, m);
                }
            }
        }
        types
    }

    fn scalar(kind: u64, w: &Wire) -> Value {
        match (kind, w) {
            (1, Wire::Fixed64(v)) => Value::F64(f64::from_bits(*v)),
            (2, Wire::Fixed32(v)) => Value::F64(f64::from(f32::from_bits(*v))),
            (17, Wire::Varint(v)) | (18, Wire::Varint(v)) => {
                Value::Int(i128::from((*v >> 1) as i64 ^ -((*v & 1) as i64)))
            }
            (3 | 5, Wire::Varint(v)) => Value::Int(i128::from(*v as i64)),
            (4 | 8 | 13 | 14, Wire::Varint(v)) => Value::Int(i128::from(*v)),
            (6 | 16, Wire::Fixed64(v)) => Value::Int(i128::from(*v)),
            (7 | 15, Wire::Fixed32(v)) => Value::Int(i128::from(*v)),
            _ => panic!("field type {kind} with an unexpected wire type"),
        }
    }

    /// A full name, or a relative one (protobuf scoping, searched from the innermost scope
    /// outwards: here, any type whose name ends with it).
    fn resolve(&self, type_name: &str) -> &HashMap<u64, Field> {
        if let Some(fs) = self.0.get(type_name) {
            return fs;
        }
        let suffix = format!(".{}", type_name.trim_start_matches('.'));
        let mut found = self.0.iter().filter(|(k, _)| k.ends_with(&suffix));
        match (found.next(), found.next()) {
            (Some((_, fs)), None) => fs,
            _ => panic!("no single type {type_name}"),
        }
    }

    fn decode(&self, type_name: &str, b: &[u8]) -> Msg {
        let fs = self.resolve(type_name);
        let mut msg = Msg::new();
        for (n, w) in fields(b) {
            let Some(f) = fs.get(&n) else { continue };
            let values = msg.entry(f.name.clone()).or_default();
            match (f.kind, &w) {
                (9, Wire::Bytes(s)) => values.push(Value::Str(string(s))),
                (11, Wire::Bytes(m)) => values.push(Value::Msg(self.decode(&f.type_name, m))),
                (12, Wire::Bytes(_)) => {}
                (_, Wire::Bytes(packed)) => {
                    // Packed repeated scalars.
                    let mut p: &[u8] = packed;
                    while !p.is_empty() {
                        let w = match f.kind {
                            1 | 6 | 16 => Wire::Fixed64(u64::from_le_bytes(
                                take(&mut p, 8).try_into().unwrap(),
                            )),
                            2 | 7 | 15 => Wire::Fixed32(u32::from_le_bytes(
                                take(&mut p, 4).try_into().unwrap(),
                            )),
                            _ => Wire::Varint(varint(&mut p)),
                        };
                        values.push(Self::scalar(f.kind, &w));
                    }
                }
                _ => values.push(Self::scalar(f.kind, &w)),
            }
        }
        msg
    }
}

fn f64s(m: &Msg, name: &str) -> Vec<f64> {
    m.get(name)
        .map(|v| {
            v.iter()
                .map(|x| match x {
                    Value::F64(f) => *f,
                    other => panic!("{name}: {other:?} is not a double"),
                })
                .collect()
        })
        .unwrap_or_default()
}

/// A singular double (0 when absent, as proto3 has it), or `None` for an absent optional.
fn opt_f64(m: &Msg, name: &str) -> Option<f64> {
    f64s(m, name).last().copied()
}

fn f64_or_zero(m: &Msg, name: &str) -> f64 {
    opt_f64(m, name).unwrap_or(0.0)
}

fn text(m: &Msg, name: &str) -> String {
    match m.get(name).and_then(|v| v.last()) {
        Some(Value::Str(s)) => s.clone(),
        None => String::new(),
        other => panic!("{name}: {other:?} is not a string"),
    }
}

fn flag(m: &Msg, name: &str) -> bool {
    match m.get(name).and_then(|v| v.last()) {
        Some(Value::Int(i)) => *i != 0,
        None => false,
        other => panic!("{name}: {other:?} is not a bool"),
    }
}

fn messages<'a>(m: &'a Msg, name: &str) -> Vec<&'a Msg> {
    m.get(name)
        .map(|v| {
            v.iter()
                .map(|x| match x {
                    Value::Msg(m) => m,
                    other => panic!("{name}: {other:?} is not a message"),
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Every message of a log on the given topics, in log order: (topic, log time, message).
fn read_log(path: &Path, topics: &[&str]) -> Vec<(String, u64, Msg)> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut types: HashMap<u16, Types> = HashMap::new();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if !topics.contains(&m.channel.topic.as_str()) {
            continue;
        }
        let schema = m.channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "protobuf");
        let t = types
            .entry(schema.id)
            .or_insert_with(|| Types::from_descriptor_set(&schema.data));
        let msg = t.decode(&format!(".{}", schema.name), &m.data);
        out.push((m.channel.topic.clone(), m.log_time, msg));
    }
    out.sort_by_key(|(_, t, _)| *t);
    out
}

// ---------------------------------------------------------------------------------------------
// What the logs say about a run, recomputed.

#[derive(Debug, Default)]
struct Recomputed {
    ticks: usize,
    point_min: BTreeMap<String, f64>,
    /// Ticks each point spent in the dangerous and the critical region.
    point_regions: BTreeMap<String, (usize, usize)>,
    ee_max: f64,
    ee_final: f64,
    elevation_max: f64,
    elevation_final: f64,
    peak_rate: f64,
    rms_rate_norm: f64,
    reorderings: usize,
    time_below_d: f64,
    /// Controller period from the log times, s.
    tick: f64,
}

fn recompute(path: &Path) -> Recomputed {
    let all = read_log(
        path,
        &[
            "/command",
            "/control/tasks",
            "/control/distances",
            "/control/priority",
        ],
    );
    let mut r = Recomputed::default();
    let mut rate_sq = 0.0;
    let mut below = 0usize;
    let mut times = Vec::new();
    for (topic, t, m) in &all {
        match topic.as_str() {
            "/command" => {
                r.ticks += 1;
                times.push(*t);
                for v in f64s(m, "commanded") {
                    r.peak_rate = r.peak_rate.max(v.abs());
                    rate_sq += v * v;
                }
            }
            "/control/tasks" => {
                for task in messages(m, "tasks") {
                    let e = f64_or_zero(task, "error").abs();
                    match text(task, "name").as_str() {
                        "end_effector" => {
                            r.ee_max = r.ee_max.max(e);
                            r.ee_final = e;
                        }
                        "elevation" => {
                            r.elevation_max = r.elevation_max.max(e);
                            r.elevation_final = e;
                        }
                        _ => {}
                    }
                }
            }
            "/control/distances" => {
                let d_dangerous = f64_or_zero(m, "dangerous");
                let mut smallest = f64::INFINITY;
                for p in messages(m, "points") {
                    let counts = r.point_regions.entry(text(p, "name")).or_default();
                    match text(p, "region").as_str() {
                        "dangerous" => counts.0 += 1,
                        "critical" => counts.1 += 1,
                        _ => {}
                    }
                    if let Some(d) = opt_f64(p, "distance") {
                        let e = r.point_min.entry(text(p, "name")).or_insert(f64::INFINITY);
                        *e = e.min(d);
                        smallest = smallest.min(d);
                    }
                }
                below += usize::from(smallest < d_dangerous);
            }
            "/control/priority" => r.reorderings += usize::from(flag(m, "order_changed")),
            _ => {}
        }
    }
    r.rms_rate_norm = (rate_sq / r.ticks.max(1) as f64).sqrt();
    let tick = if times.len() > 1 {
        (times[1] - times[0]) as f64 * 1e-9
    } else {
        0.0
    };
    r.time_below_d = below as f64 * tick;
    r.tick = tick;
    r
}

// ---------------------------------------------------------------------------------------------
// results.md

/// The rows of the markdown table under `heading`, each as column name -> cell.
fn table(markdown: &str, heading: &str) -> Vec<BTreeMap<String, String>> {
    let mut lines = markdown
        .lines()
        .skip_while(|l| l.trim() != heading)
        .skip(1)
        .skip_while(|l| !l.starts_with('|'));
    let cells = |l: &str| -> Vec<String> {
        let l = l.trim().trim_start_matches('|').trim_end_matches('|');
        l.split('|').map(|c| c.trim().to_string()).collect()
    };
    let header = cells(
        lines
            .next()
            .unwrap_or_else(|| panic!("no table under {heading}")),
    );
    let rule = lines.next().expect("a rule line");
    assert!(rule.contains("---"));
    lines
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let c = cells(l);
            assert_eq!(c.len(), header.len(), "row {l}");
            header.iter().cloned().zip(c).collect()
        })
        .collect()
}

/// Half a unit of the last printed digit of a number: how far the printed value may lie from
/// the exact one.
fn resolution(cell: &str) -> f64 {
    let (mantissa, exponent) = match cell.split_once(['e', 'E']) {
        Some((m, e)) => (m, e.parse::<i32>().expect("exponent")),
        None => (cell, 0),
    };
    let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len()) as i32;
    0.5 * 10f64.powi(exponent - decimals)
}

#[track_caller]
fn assert_printed(cell: &str, exact: f64, what: &str) {
    let printed: f64 = cell
        .parse()
        .unwrap_or_else(|_| panic!("{what}: `{cell}` is not a number"));
    let tolerance = resolution(cell) * 1.000001 + 1e-15;
    assert!(
        (printed - exact).abs() <= tolerance,
        "{what}: table says {cell}, the log gives {exact:e} (tolerance {tolerance:e})"
    );
}

// ---------------------------------------------------------------------------------------------

const RUNS: [&str; 16] = [
    "far-always-tpm",
    "far-on-danger-tpm",
    "near-always-tpm",
    "near-on-danger-tpm",
    "on-path-always-tpm",
    "on-path-on-danger-tpm",
    "cluttered-2-on-danger-tpm",
    "cluttered-3-on-danger-tpm",
    "far-always-ss",
    "far-on-danger-ss",
    "near-always-ss",
    "near-on-danger-ss",
    "on-path-always-ss",
    "on-path-on-danger-ss",
    "cluttered-2-on-danger-ss",
    "cluttered-3-on-danger-ss",
];

fn report_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("report_cli");
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn run_report(out: &Path) -> std::process::Output {
    let root = env!("CARGO_MANIFEST_DIR");
    let output = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .current_dir(root)
        .args([
            "report",
            "--duration",
            "1",
            "--physics",
            "none",
            "--jobs",
            "2",
        ])
        .arg("--scenes")
        .arg(Path::new(root).join("scenes"))
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "tpm report failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

#[test]
fn report_writes_every_figure_log_and_a_table_that_matches_the_logs() {
    let out = report_dir();
    let output = run_report(&out);
    let stderr = String::from_utf8_lossy(&output.stderr);
    // Progress: one line per finished run when stderr is not a terminal.
    assert_eq!(stderr.matches(" done in ").count(), RUNS.len(), "{stderr}");

    let quantities = [
        "joint-angles",
        "joint-rates",
        "distances",
        "ee-error",
        "elevation-error",
        "stack-order",
    ];
    for scene in ["far", "near", "on-path", "cluttered-2", "cluttered-3"] {
        let mut names: Vec<String> = quantities
            .iter()
            .map(|q| format!("{scene}-{q}.png"))
            .collect();
        if scene.starts_with("cluttered") {
            names.push(format!("{scene}-min-distance.png"));
        }
        names.push(format!("{scene}-ee-error-solvers.png"));
        for name in names {
            let bytes = std::fs::read(out.join(&name)).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(bytes.len() > 1000, "{name} is nearly empty");
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name} is not a PNG");
        }
    }

    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    let runs = table(&md, "## Runs");
    let points = table(&md, "## Control points");
    assert_eq!(runs.len(), RUNS.len());
    for label in RUNS {
        let log = out.join(format!("{label}.mcap"));
        let r = recompute(&log);
        assert_eq!(r.ticks, 1000, "{label}: 1 s at 1 ms");
        let row = runs
            .iter()
            .find(|row| row["run"] == label)
            .unwrap_or_else(|| panic!("no row for {label}"));
        let what = |c: &str| format!("{label}, {c}");
        assert_eq!(row["ticks"], r.ticks.to_string());
        assert_eq!(row["reorderings"], r.reorderings.to_string(), "{label}");
        assert_printed(&row["ee max [m]"], r.ee_max, &what("ee max"));
        assert_printed(&row["ee final [m]"], r.ee_final, &what("ee final"));
        assert_printed(
            &row["elevation max [rad]"],
            r.elevation_max,
            &what("elev max"),
        );
        assert_printed(
            &row["elevation final [rad]"],
            r.elevation_final,
            &what("elev final"),
        );
        assert_printed(&row["peak rate [rad/s]"], r.peak_rate, &what("peak rate"));
        assert_printed(
            &row["RMS norm q̇ [rad/s]"],
            r.rms_rate_norm,
            &what("rms rate"),
        );
        assert_printed(
            &row["time below d [s]"],
            r.time_below_d,
            &what("time below d"),
        );
        let overall = r.point_min.values().copied().fold(f64::INFINITY, f64::min);
        assert_printed(&row["min distance [m]"], overall, &what("min distance"));
        assert!(!r.point_min.is_empty(), "{label}: the log has distances");
        for (name, min) in &r.point_min {
            let prow = points
                .iter()
                .find(|p| p["run"] == label && &p["point"] == name)
                .unwrap_or_else(|| panic!("no row for {label} {name}"));
            assert_printed(&prow["min distance [m]"], *min, &what(name));
        }
        let mut in_regions = 0;
        for (name, (dangerous, critical)) in &r.point_regions {
            let prow = points
                .iter()
                .find(|p| p["run"] == label && &p["point"] == name)
                .unwrap_or_else(|| panic!("no row for {label} {name}"));
            let t = |n: usize| n as f64 * r.tick;
            assert_printed(&prow["dangerous [s]"], t(*dangerous), &what(name));
            assert_printed(&prow["critical [s]"], t(*critical), &what(name));
            in_regions += dangerous + critical;
        }
        if label.starts_with("near") || label.starts_with("on-path") {
            assert!(
                in_regions > 0,
                "{label}: some point is dangerous at some tick"
            );
        }
    }

    // The findings and the solver comparison are stated, each with a verdict.
    for section in ["§4.1", "§4.2", "§4.3"] {
        let line = md
            .lines()
            .find(|l| l.starts_with(&format!("- {section}")))
            .unwrap_or_else(|| panic!("no finding {section}"));
        assert!(
            line.contains("**held**") || line.contains("**did not hold**"),
            "{line}"
        );
    }
    assert_eq!(
        md.lines().filter(|l| l.starts_with("- §4.4")).count(),
        2,
        "one finding per cluttered scene"
    );
    // By default the runs switch at a reordering as the report does.
    assert!(
        md.contains("switches the stack at once, as in the report"),
        "results.md does not state the report's switch"
    );
    assert!(md.contains("Closed loop"));
    assert!(md.contains("Same state, undamped"));
}

#[test]
fn report_rejects_a_missing_scene_folder_with_exit_code_2() {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("report_cli_missing");
    let status = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .args([
            "report",
            "--duration",
            "1",
            "--scenes",
            "/nonexistent/scenes",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(status.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(stderr.contains("far.toml"), "{stderr}");
}

#[test]
fn report_rejects_zero_jobs_and_a_bad_duration_with_exit_code_2() {
    for (arg, message) in [
        ("--jobs=0", "--jobs must be at least 1"),
        ("--duration=-1", "--duration must be a positive number"),
        ("--duration=nan", "--duration must be a positive number"),
        (
            "--transition=soon",
            "expected `instant`, `scene` or a time >= 0",
        ),
        (
            "--transition=-0.1",
            "expected `instant`, `scene` or a time >= 0",
        ),
    ] {
        let output = Command::new(env!("CARGO_BIN_EXE_tpm"))
            .args(["report", arg])
            .output()
            .unwrap();
        assert_eq!(output.status.code(), Some(2), "{arg}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains(message), "{arg}: {stderr}");
    }
}

#[test]
fn printed_resolution_is_half_the_last_digit() {
    assert_eq!(resolution("0.12346"), 0.5e-5);
    assert!((resolution("5.7845e-5") - 0.5e-9).abs() < 1e-24);
    assert_eq!(resolution("12"), 0.5);
}

/// The stderr of a short `tpm report` into `out` (a name under the test's scratch folder) with
/// `TPM_FONT` set to `font`, which must succeed.
fn report_stderr_with_font(font: &Path, out: &str) -> String {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(out);
    let _ = std::fs::remove_dir_all(&out);
    let output = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .env("TPM_FONT", font)
        .args(["report", "--duration", "0.01", "--physics", "none"])
        .arg("--scenes")
        .arg(Path::new(root).join("scenes"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{stderr}");
    stderr
}

/// docs/report.md: the font is `TPM_FONT` if set. A `TPM_FONT` that names no readable file is
/// not used; `tpm report` says so (naming the path) instead of silently drawing with another
/// font, and goes on.
#[test]
fn report_warns_of_a_tpm_font_it_cannot_read() {
    let font = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("no-such-font.ttf");
    let stderr = report_stderr_with_font(&font, "report_cli_font");
    let warning = format!("warning: TPM_FONT={}: cannot read it", font.display());
    assert!(stderr.contains(&warning), "`{warning}` not in: {stderr}");
}

/// The same for a `TPM_FONT` that can be read but holds no font (here a text file): it is
/// passed over with its reason, where plotters would have drawn with another font without a
/// word.
#[test]
fn report_warns_of_a_tpm_font_that_is_not_a_font() {
    let font = Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md");
    let stderr = report_stderr_with_font(&font, "report_cli_not_a_font");
    let warning = format!(
        "warning: TPM_FONT={}: not a TrueType or OpenType font",
        font.display()
    );
    assert!(stderr.contains(&warning), "`{warning}` not in: {stderr}");
    assert!(!stderr.contains("cannot read it"), "{stderr}");
}
