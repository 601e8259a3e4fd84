//! `tpm solve` through the binary: the report's rank-1 case by hand, the three solvers on one
//! file, the text output, and exit code 2 with a message naming file, task and row for bad input.

use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};

fn solve(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tpm"))
        .arg("solve")
        .args(args)
        .output()
        .expect("run tpm")
}

/// Writes `text` to a scratch file named `name` and returns its path.
fn scratch(name: &str, text: &str) -> String {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

fn json(args: &[&str]) -> Value {
    let out = solve(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn assert_input_error(args: &[&str], needles: &[&str]) {
    let out = solve(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: stderr {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "{args:?}: `{needle}` not in: {stderr}"
        );
    }
}

const A1: [f64; 3] = [1.0, -2.0, 0.5];
const D: f64 = 2.0;
const B: [f64; 2] = [0.7, -1.3];

/// The rank-1 case in a file of its own per test (tests run in parallel).
fn rank_one_file(name: &str) -> String {
    let a2: Vec<f64> = A1.iter().map(|v| v * D).collect();
    scratch(
        name,
        &format!(
            r#"{{"n": 3, "tasks": [{{"name": "first", "A": [{A1:?}], "b": [{}]}},
                {{"name": "twice", "A": [{a2:?}], "b": [{}]}}]}}"#,
            B[0], B[1]
        ),
    )
}

#[test]
fn rank_one_case_prints_the_reports_f_and_x() {
    let file = rank_one_file("rank_one_f_x.json");
    let out = json(&[&file, "--json", "--damping", "0"]);
    // x = a1^# b1 = a1^T b1 / |a1|^2
    let n2: f64 = A1.iter().map(|v| v * v).sum();
    let x = floats(&out["x"]);
    for (xi, ai) in x.iter().zip(A1) {
        assert!((xi - ai * B[0] / n2).abs() < 1e-12);
    }
    let f: Vec<Vec<f64>> = out["F"].as_array().unwrap().iter().map(floats).collect();
    let expected = [[1.0, 0.0], [D, 0.0]];
    for (row, erow) in f.iter().zip(expected) {
        for (v, e) in row.iter().zip(erow) {
            assert!((v - e).abs() < 1e-12, "F = {f:?}");
        }
    }
    assert_eq!(
        out["states"],
        serde_json::json!(["independent", "dependent"])
    );
    // Residuals recomputed from the file's rows and the printed x.
    let r = floats(&out["residuals"]);
    let ax: f64 = A1.iter().zip(&x).map(|(a, x)| a * x).sum();
    assert!((r[0] - (ax - B[0]).abs()).abs() < 1e-12);
    assert!((r[1] - (D * ax - B[1]).abs()).abs() < 1e-12);
}

#[test]
fn ss_and_pinv_print_null_f_and_their_own_x() {
    let file = rank_one_file("rank_one_solvers.json");
    let tpm = json(&[&file, "--json", "--damping", "0", "--solver", "tpm"]);
    let ss = json(&[&file, "--json", "--damping", "0", "--solver", "ss"]);
    assert_eq!(ss["F"], Value::Null);
    for (a, b) in floats(&tpm["x"]).iter().zip(floats(&ss["x"])) {
        assert!((a - b).abs() < 1e-12);
    }
    // The unprioritized solution weighs both tasks: (b1 + d b2) / (1 + d^2) a1^#.
    let pinv = json(&[&file, "--json", "--damping", "0", "--solver", "pinv"]);
    assert_eq!(pinv["F"], Value::Null);
    let n2: f64 = A1.iter().map(|v| v * v).sum();
    let w = (B[0] + D * B[1]) / (1.0 + D * D);
    for (xi, ai) in floats(&pinv["x"]).iter().zip(A1) {
        assert!((xi - ai * w / n2).abs() < 1e-12);
    }
}

#[test]
fn damping_flag_changes_only_near_singular_solutions() {
    // One task with singular values 1 and 0.01: damped (threshold 0.05) must shrink the
    // response along the weak direction; `--damping 0` gives the exact 1 / 0.01.
    let file = scratch(
        "weak.json",
        r#"{"n": 2, "tasks": [{"name": "weak", "A": [[1, 0], [0, 0.01]], "b": [1, 1]}]}"#,
    );
    let exact = floats(&json(&[&file, "--json", "--damping", "0"])["x"]);
    assert!((exact[1] - 100.0).abs() < 1e-9);
    let damped = floats(&json(&[&file, "--json"])["x"]);
    // Default: lambda^2 = lambda_max^2 (1 - (0.01/0.05)^2), x_2 = s / (s^2 + lambda^2).
    let l2 = 0.5 * 0.05f64.powi(2) * (1.0 - 0.04);
    assert!((damped[1] - 0.01 / (1e-4 + l2)).abs() < 1e-9, "{damped:?}");
    assert!((damped[0] - 1.0 / (1.0 + l2)).abs() < 1e-12);
    let explicit = floats(&json(&[&file, "--json", "--damping", "0.1,0.2"])["x"]);
    let l2 = 0.01 * (1.0 - (0.01f64 / 0.2).powi(2));
    assert!((explicit[1] - 0.01 / (1e-4 + l2)).abs() < 1e-9);
}

#[test]
fn text_output_lists_x_tasks_states_and_f() {
    let file = rank_one_file("rank_one_text.json");
    let out = solve(&[&file, "--damping", "0"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "solver: tpm",
        "damping: none",
        "x = [",
        "first",
        "twice",
        "independent",
        "dependent",
        "F (2 x 2",
    ] {
        assert!(text.contains(needle), "`{needle}` not in:\n{text}");
    }
    let out = solve(&[&file, "--solver", "ss"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("solver: ss") && !text.contains("F ("),
        "{text}"
    );
}

#[test]
fn bad_files_and_arguments_exit_2_with_the_place_of_the_fault() {
    let missing = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("no_such_stack.json");
    let missing = missing.to_string_lossy().into_owned();
    assert_input_error(&[&missing], &["no_such_stack.json", "cannot read"]);

    let syntax = scratch(
        "syntax.json",
        "{\"n\": 3,\n \"tasks\": [\n  {\"A\": [[1, 2, 3]] \"b\": [1]}\n]}",
    );
    assert_input_error(&[&syntax], &["syntax.json:3:"]);

    let short = scratch(
        "short_row.json",
        r#"{"n": 3, "tasks": [{"name": "ee", "A": [[1, 2, 3]], "b": [1]},
            {"name": "elbow", "A": [[1, 0, 0], [1, 2]], "b": [0, 1]}]}"#,
    );
    assert_input_error(
        &[&short],
        &[
            // The task's object: line 2, after 12 spaces.
            "short_row.json:2:13: task 1 (\"elbow\")",
            "row 1",
            "2 entries",
            "n = 3",
        ],
    );

    let b_len = scratch(
        "b_len.json",
        r#"{"n": 2, "tasks": [{"A": [[1, 2]], "b": [1, 2]}]}"#,
    );
    assert_input_error(
        &[&b_len],
        &["b_len.json:1:20: task 0", "1 rows", "2 entries"],
    );

    let empty = scratch("empty.json", r#"{"n": 2, "tasks": []}"#);
    assert_input_error(&[&empty], &["empty.json", "empty"]);

    let zero = scratch(
        "zero_n.json",
        r#"{"n": 0, "tasks": [{"A": [[]], "b": [1]}]}"#,
    );
    assert_input_error(&[&zero], &["zero_n.json", "n = 0"]);

    let no_rows = scratch(
        "no_rows.json",
        r#"{"n": 2, "tasks": [{"name": "t", "A": [], "b": []}]}"#,
    );
    assert_input_error(&[&no_rows], &["no_rows.json", "task 0 (\"t\")", "no rows"]);

    let unknown = scratch(
        "unknown.json",
        r#"{"n": 2, "tasks": [{"A": [[1, 2]], "b": [1], "c": 3}]}"#,
    );
    assert_input_error(&[&unknown], &["unknown.json", "unknown field `c`"]);

    // JSON has no NaN; an out-of-range number is a syntax error with its place.
    let huge = scratch(
        "huge.json",
        r#"{"n": 2, "tasks": [{"A": [[1e999, 2]], "b": [1]}]}"#,
    );
    assert_input_error(&[&huge], &["huge.json:1:", "out of range"]);

    let overflow = scratch(
        "overflow.json",
        r#"{"n": 2, "tasks": [{"name": "big", "A": [[1e300, 1e300]], "b": [1]}]}"#,
    );
    assert_input_error(
        &[&overflow],
        &["overflow.json", "task 0 (\"big\")", "row 0"],
    );

    // Finite rows and targets whose exact solution overflows (a target of 1e308 against a row
    // of 5e-4): an error, not `inf` (which `--json` would print as null).
    let overflowing = scratch(
        "overflowing.json",
        r#"{"n": 2, "tasks": [{"A": [[10, 1]], "b": [5]}, {"A": [[0, 5e-4]], "b": [-1e308]}]}"#,
    );
    for solver in ["tpm", "ss", "pinv"] {
        assert_input_error(
            &[&overflowing, "--damping", "0", "--solver", solver],
            &["overflowing.json", "x[0] of the solution is not finite"],
        );
    }

    let good = rank_one_file("rank_one_args.json");
    for bad in ["x", "-1", "0.1,0.2,0.3", "inf", "0.1,"] {
        assert_input_error(&[&good, "--damping", bad], &["--damping"]);
    }
    assert_input_error(&[&good, "--solver", "qp"], &["qp"]);
}

/// The stack of the first tick at which `tpm report`'s undamped same-state check finds the
/// two algorithms apart (docs/report.md): five near-singular tasks, then the joint-centring
/// rest (identity rows). Undamped, the TPM keeps every higher task's residual at rounding
/// level, while Siciliano–Slotine's projector `P_k` carries round-off above the rank cut,
/// which the identity rows invert: its command is about 1e13 rad/s and no task is met.
/// Without the rest the two agree.
#[test]
fn undamped_siciliano_slotine_loses_the_priority_where_the_tpm_keeps_it() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/undamped-ss-loses-priority.json"
    );
    let undamped =
        |file: &str, solver: &str| json(&[file, "--solver", solver, "--damping", "0", "--json"]);
    let (tpm, ss) = (undamped(file, "tpm"), undamped(file, "ss"));
    let (r_tpm, r_ss) = (floats(&tpm["residuals"]), floats(&ss["residuals"]));
    assert_eq!(r_tpm.len(), 6);
    for k in 0..5 {
        assert!(r_tpm[k] < 1e-9, "TPM task {k}: residual {}", r_tpm[k]);
        assert!(
            r_ss[k] > 1e6,
            "Siciliano–Slotine task {k}: residual {}",
            r_ss[k]
        );
    }

    let mut stack: Value = serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
    stack["tasks"].as_array_mut().unwrap().pop();
    let no_rest = scratch("undamped-without-rest.json", &stack.to_string());
    let x_tpm = floats(&undamped(&no_rest, "tpm")["x"]);
    let x_ss = floats(&undamped(&no_rest, "ss")["x"]);
    let size = x_tpm.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
    for (a, b) in x_tpm.iter().zip(&x_ss) {
        assert!(
            (a - b).abs() / size < 1e-8,
            "without the rest: {x_tpm:?} against {x_ss:?}"
        );
    }
}
