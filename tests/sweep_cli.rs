//! `tpm sweep` end to end on tiny sweeps (few scenes, short runs, `physics = "none"`): the same
//! sweep twice gives the same bytes; three shards merged give the bytes of one run, also when
//! the shard comes from the scheduler's variables; draws thrown away are counted; bad sweep
//! files get located errors and exit code 2; Ctrl-C keeps the finished runs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tpm-sweep-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn tpm(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tpm"));
    c.args(args).env_remove("SLURM_ARRAY_TASK_ID");
    c.env_remove("JOB_COMPLETION_INDEX");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout {}\nstderr {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A sweep of `scenes` scenes on cluttered-3's arm and controller, runs of `duration` s.
fn spec_text(scenes: u32, duration: f64, obstacles: &str) -> String {
    format!(
        r#"name = "tiny"
base = "{}"
scenes = {scenes}
seed = 11
duration = {duration}
physics = "none"

[q0]
spread = 0.2

[path]
types = ["linear", "circle"]
length = [0.1, 0.3]
radius = [0.05, 0.1]
duration = [0.3, 0.4]

[obstacles]
{obstacles}

[grid]
policy = ["always", "on-danger"]
solver = ["tpm", "ss"]
"#,
        root().join("scenes/cluttered-3.toml").display()
    )
}

const NEAR_PATH: &str = r#"count = [1, 4]
shapes = ["ball", "capsule"]
radius = [0.03, 0.06]
half_height = 0.05
near_path = [0.0, 0.15]
moving = 0.3
speed = [0.0, 0.1]"#;

fn write_spec(name: &str, text: &str) -> PathBuf {
    let path = tmp(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn sweep(spec: &Path, out: &Path, extra: &[&str], env: &[(&str, &str)]) -> Output {
    let _ = std::fs::remove_dir_all(out);
    let mut args = vec![
        "sweep",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    tpm(&args, env)
}

fn bytes(dir: &Path, file: &str) -> Vec<u8> {
    std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}/{file}: {e}", dir.display()))
}

#[test]
fn the_same_sweep_twice_gives_the_same_bytes() {
    let spec = write_spec("twice.toml", &spec_text(4, 0.4, NEAR_PATH));
    let (a, b) = (tmp("twice-a"), tmp("twice-b"));
    ok(&sweep(&spec, &a, &["--jobs", "2", "--logs", "none"], &[]));
    ok(&sweep(&spec, &b, &["--jobs", "1", "--logs", "none"], &[]));
    for file in ["results.parquet", "summary.md", "ee-error-rms.png"] {
        assert!(bytes(&a, file) == bytes(&b, file), "{file} differs");
    }
    let rows = sweep::results::read_parquet(&a.join("results.parquet")).unwrap();
    assert_eq!(rows.len(), 4 * 4);
    // Every scene's runs share its obstacles: same count, same draw, for all four settings.
    for scene in rows.chunks(4) {
        assert!(scene.iter().all(|r| r.index == scene[0].index
            && r.obstacles == scene[0].obstacles
            && r.path == scene[0].path));
        let settings: Vec<&str> = scene.iter().map(|r| r.setting.as_str()).collect();
        assert_eq!(
            settings,
            ["always-tpm", "always-ss", "on-danger-tpm", "on-danger-ss"]
        );
    }
    // The timing file has one line per run and is the only place wall time goes.
    let timing = std::fs::read_to_string(a.join("timing.csv")).unwrap();
    assert_eq!(timing.lines().count(), 1 + rows.len());
}

/// Every scene file reruns alone with `tpm run` and gives the row's figures.
#[test]
fn a_scene_file_reruns_alone_with_the_same_figures() {
    let spec = write_spec("rerun.toml", &spec_text(2, 0.4, NEAR_PATH));
    let out = tmp("rerun");
    ok(&sweep(&spec, &out, &["--logs", "none"], &[]));
    let rows = sweep::results::read_parquet(&out.join("results.parquet")).unwrap();
    let row = rows
        .iter()
        .find(|r| r.index == 1 && r.setting == "always-ss")
        .unwrap();
    let json = tmp("rerun.json");
    let scene = out.join("scenes/1.toml");
    ok(&tpm(
        &[
            "run",
            scene.to_str().unwrap(),
            "--policy",
            "always",
            "--solver",
            "ss",
            "--no-log",
            "--summary-json",
            json.to_str().unwrap(),
        ],
        &[],
    ));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let find = |task: &str| -> f64 {
        summary["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["name"] == task)
            .unwrap_or_else(|| panic!("no task {task} in {summary}"))["error"]["rms"]
            .as_f64()
            .unwrap()
    };
    // serde_json's default parser may be one ulp off the printed value.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-9);
    assert!(close(find("end_effector"), row.ee_error_rms));
    assert!(close(find("elevation"), row.elevation_error_rms));
}

#[test]
fn three_shards_merged_equal_one_run_byte_for_byte() {
    let spec = write_spec("shards.toml", &spec_text(7, 0.3, NEAR_PATH));
    let whole = tmp("whole");
    ok(&sweep(&spec, &whole, &["--jobs", "2"], &[]));
    let mut dirs = Vec::new();
    for i in 0..3 {
        let dir = tmp(&format!("shard-{i}"));
        let shard = format!("{i}/3");
        ok(&sweep(
            &spec,
            &dir,
            &["--jobs", "1", "--shard", &shard],
            &[],
        ));
        dirs.push(dir);
    }
    // Shard 1 again, from Slurm's variables and from a Kubernetes Indexed Job's.
    let slurm = tmp("shard-slurm");
    ok(&sweep(
        &spec,
        &slurm,
        &["--shard", "auto"],
        &[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ],
    ));
    let k8s = tmp("shard-k8s");
    ok(&sweep(
        &spec,
        &k8s,
        &["--shard", "auto"],
        &[("JOB_COMPLETION_INDEX", "1"), ("TPM_SHARD_COUNT", "3")],
    ));
    for auto in [&slurm, &k8s] {
        assert!(bytes(auto, "results.parquet") == bytes(&dirs[1], "results.parquet"));
        assert!(bytes(auto, "manifest.toml") == bytes(&dirs[1], "manifest.toml"));
    }

    let merged = tmp("merged");
    let _ = std::fs::remove_dir_all(&merged);
    let mut args = vec!["sweep", "merge"];
    // Out of order on purpose.
    let order = [&dirs[2], &dirs[0], &dirs[1]];
    args.extend(order.iter().map(|d| d.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    ok(&tpm(&args, &[]));
    for file in ["results.parquet", "summary.md"] {
        assert!(
            bytes(&whole, file) == bytes(&merged, file),
            "{file}: merged shards differ from the unsharded run"
        );
    }
    let rows = sweep::results::read_parquet(&merged.join("results.parquet")).unwrap();
    assert_eq!(rows.len(), 7 * 4);
    assert_eq!(std::fs::read_dir(merged.join("scenes")).unwrap().count(), 7);
    // Each merged scene file is the unsharded run's, its rerun commands naming the merged copy
    // (not the shard's file, which may not travel with the merged folder).
    for i in 0..7 {
        let file = format!("{i}.toml");
        let read = |dir: &Path| std::fs::read_to_string(dir.join("scenes").join(&file)).unwrap();
        let name = |dir: &Path| dir.join("scenes").join(&file).display().to_string();
        assert_eq!(
            read(&merged),
            read(&whole).replace(&name(&whole), &name(&merged)),
            "scenes/{file}"
        );
        assert!(read(&merged).contains(&format!("tpm run {} --policy", name(&merged))));
    }

    // A shard missing, or given twice: refused, exit 2.
    let out = tpm(
        &[
            "sweep",
            "merge",
            dirs[0].to_str().unwrap(),
            dirs[1].to_str().unwrap(),
            "--out",
            tmp("merged-bad").to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("shard 2/3 is missing"));
    let out = tpm(
        &[
            "sweep",
            "merge",
            dirs[0].to_str().unwrap(),
            dirs[1].to_str().unwrap(),
            slurm.to_str().unwrap(),
            "--out",
            tmp("merged-bad").to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("both hold shard 1/3"));
}

#[test]
fn shard_auto_without_scheduler_variables_is_an_input_error() {
    let spec = write_spec("auto.toml", &spec_text(2, 0.3, NEAR_PATH));
    let out = sweep(&spec, &tmp("auto"), &["--shard", "auto"], &[]);
    assert_eq!(out.status.code(), Some(2));
    let out = sweep(
        &spec,
        &tmp("auto"),
        &["--shard", "auto"],
        &[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("3/3"));
}

/// Obstacles drawn in a box that the upper arm crosses: some draws touch the arm at t = 0
/// and are drawn again; the count is in the results, the scene file and summary.md, and the
/// scene kept touches nothing (`tpm run` checks it).
#[test]
fn a_redrawn_scene_is_counted() {
    // The LWR4's shoulder is at z = 0.31 on the base axis; cluttered-3's q0 carries the upper
    // arm through this box.
    let boxed = r#"count = 3
shapes = ["ball"]
radius = 0.08
region = { min = [-0.2, -0.2, 0.2], max = [0.2, 0.2, 0.6] }"#;
    let spec = write_spec("redraw.toml", &spec_text(3, 0.3, boxed));
    let out = tmp("redraw");
    ok(&sweep(&spec, &out, &["--logs", "none"], &[]));
    let rows = sweep::results::read_parquet(&out.join("results.parquet")).unwrap();
    let redrawn: i64 = rows
        .iter()
        .filter(|r| r.setting_index == 0)
        .map(|r| r.redraws_intersecting)
        .sum();
    assert!(
        redrawn > 0,
        "no draw touched the arm: the test box misses it"
    );
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains(&format!("{redrawn} with an obstacle on the arm at t = 0")),
        "{summary}"
    );
    for r in rows.iter().filter(|r| r.setting_index == 0) {
        let scene = out.join(format!("scenes/{}.toml", r.index));
        let text = std::fs::read_to_string(&scene).unwrap();
        assert!(text.contains(&format!(
            "drawn again {} time(s) because an obstacle",
            r.redraws_intersecting
        )));
        ok(&tpm(
            &[
                "run",
                scene.to_str().unwrap(),
                "--no-log",
                "--duration",
                "0.01",
            ],
            &[],
        ));
    }

    // A box inside the base link: every draw touches the arm, so the scene cannot be drawn,
    // and all MAX_DRAWS draws are counted as such.
    let inside = r#"count = 1
shapes = ["ball"]
radius = 0.05
region = { min = [0.0, 0.0, 0.05], max = [0.0, 0.0, 0.05] }"#;
    let short = spec_text(1, 0.3, inside)
        .replace("types = [\"linear\", \"circle\"]", "types = [\"linear\"]")
        .replace("length = [0.1, 0.3]", "length = 0.01");
    let spec = write_spec("redraw-all.toml", &short);
    let out = sweep(&spec, &tmp("redraw-all"), &[], &[]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no valid scene in 1000 draws (1000 touched the arm at t = 0, 0 had a path out of reach)"),
        "{stderr}"
    );

    // A path far longer than the arm: every draw is out of reach.
    let far = spec_text(1, 0.3, NEAR_PATH)
        .replace("types = [\"linear\", \"circle\"]", "types = [\"linear\"]")
        .replace("length = [0.1, 0.3]", "length = 3.0");
    let spec = write_spec("redraw-far.toml", &far);
    let out = sweep(&spec, &tmp("redraw-far"), &[], &[]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("(0 touched the arm at t = 0, 1000 had a path out of reach)"),
        "{stderr}"
    );
}

#[test]
fn bad_sweep_files_get_located_errors_and_exit_2() {
    let good = spec_text(2, 0.3, NEAR_PATH);
    let line_of = |text: &str, needle: &str| {
        text.lines()
            .position(|l| l.contains(needle))
            .map(|i| i + 1)
            .unwrap()
    };
    let cases: Vec<(&str, String, &str, &str)> = vec![
        (
            "unknown key",
            good.replace("seed = 11", "seed = 11\nseeds = 3"),
            "seeds = 3",
            "unknown field",
        ),
        (
            "bad interval",
            good.replace("radius = [0.03, 0.06]", "radius = [0.06, 0.03]"),
            "radius = [0.06, 0.03]",
            "min <= max",
        ),
        (
            "grid value the scene refuses",
            good.replace(
                "policy = [\"always\", \"on-danger\"]",
                "policy = [\"always\", \"sometimes\"]",
            ),
            "policy = [",
            "sometimes",
        ),
        (
            "zero scenes",
            good.replace("scenes = 2", "scenes = 0"),
            "scenes = 0",
            "at least 1",
        ),
        (
            "moving without speed",
            good.replace("speed = [0.0, 0.1]\n", ""),
            "moving = 0.3",
            "speed",
        ),
        (
            "missing base scene",
            good.replace("cluttered-3.toml", "no-such-scene.toml"),
            "base = ",
            "no-such-scene.toml",
        ),
    ];
    for (what, text, needle, says) in cases {
        let spec = write_spec("bad.toml", &text);
        let out = sweep(&spec, &tmp("bad"), &[], &[]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{what}: {stderr}");
        let place = format!("bad.toml:{}:", line_of(&text, needle));
        assert!(
            stderr.contains(&place) && stderr.contains(says),
            "{what}: expected {place} and `{says}` in: {stderr}"
        );
    }
}

/// SIGINT while runs are under way: exit 130, and the runs that finished are in
/// results.parquet and summary.md (the manifest says the sweep was interrupted).
#[test]
fn ctrl_c_keeps_every_finished_run() {
    let spec = write_spec("stop.toml", &spec_text(6, 20.0, NEAR_PATH));
    let out = tmp("stop");
    let _ = std::fs::remove_dir_all(&out);
    let mut child = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .args(["sweep", spec.to_str().unwrap(), "--jobs", "1", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Without a terminal the sweep prints a line every 2 of its 24 runs: stop it after the first.
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufRead::lines(std::io::BufReader::new(stderr)) {
            let line = line.unwrap_or_default();
            if line == "2/24 runs" {
                let _ = tx.send(());
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let started = Instant::now();
    assert!(
        rx.recv_timeout(Duration::from_secs(600)).is_ok(),
        "no run finished"
    );
    assert!(started.elapsed() < Duration::from_secs(600));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let output = child.wait_with_output().unwrap();
    let stderr = reader.join().unwrap();
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    let manifest: sweep::Manifest =
        toml::from_str(&std::fs::read_to_string(out.join("manifest.toml")).unwrap()).unwrap();
    assert!(manifest.interrupted);
    let rows = sweep::results::read_parquet(&out.join("results.parquet")).unwrap();
    assert_eq!(rows.len() as u64, manifest.runs_finished);
    assert!(!rows.is_empty() && rows.len() < 24, "{} rows", rows.len());
    assert!(
        rows.iter()
            .all(|r| r.status == "ok" && r.simulated_time > 3.9)
    );
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("INTERRUPTED"));
}

/// One big ball on each path: some runs touch it. With the default `--logs failures` exactly
/// those runs keep an MCAP log, and the independent validator accepts it (when installed).
#[test]
fn failures_keep_their_log() {
    let on_path = r#"count = 1
shapes = ["ball"]
radius = 0.1
near_path = 0.0"#;
    let spec = write_spec("hit.toml", &spec_text(3, 0.4, on_path));
    let out = tmp("hit");
    ok(&sweep(&spec, &out, &[], &[]));
    let rows = sweep::results::read_parquet(&out.join("results.parquet")).unwrap();
    let mut failed: Vec<String> = rows
        .iter()
        .filter(|r| !r.collision_free)
        .map(|r| format!("{}-{}.mcap", r.index, r.setting))
        .collect();
    assert!(!failed.is_empty(), "no run touched the ball on its path");
    assert!(failed.len() < rows.len() || rows.iter().all(|r| r.contacts > 0));
    let mut logs: Vec<String> = std::fs::read_dir(out.join("logs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    failed.sort();
    logs.sort();
    assert_eq!(logs, failed);
    let validator = [
        "../shared/tools/mcap-check/validate_mcap.py",
        "/work/shared/tools/mcap-check/validate_mcap.py",
    ]
    .iter()
    .map(|p| root().join(p))
    .find(|p| p.exists());
    let has_deps = Command::new("python3")
        .args(["-c", "import mcap, google.protobuf, jsonschema"])
        .status()
        .is_ok_and(|s| s.success());
    if let (Some(validator), true) = (validator, has_deps) {
        let check = Command::new("python3")
            .arg(&validator)
            .arg(out.join("logs").join(&logs[0]))
            .args(["--strict", "--quiet"])
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&check.stdout);
        assert!(
            said.lines().last().unwrap_or("").starts_with("OK"),
            "{said}"
        );
    }
}

/// The shipped Panda scene names its meshes' package folder relative to itself
/// (`package_dirs = ["../robots"]`); the drawn scenes' files live under the output folder, so the
/// sweep writes the base scene's folders as absolute paths (it already did so for `robot`).
/// Before, every run of a mesh arm failed to find its meshes.
#[test]
fn a_mesh_robot_with_relative_package_dirs_sweeps() {
    let text = spec_text(
        2,
        0.2,
        "count = 1\nshapes = [\"ball\"]\nradius = 0.03\nnear_path = 0.3",
    )
    .replace(
        &root().join("scenes/cluttered-3.toml").display().to_string(),
        &root().join("scenes/panda.toml").display().to_string(),
    )
    .replace("solver = [\"tpm\", \"ss\"]\n", "");
    let spec = write_spec("panda.toml", &text);
    let out = tmp("panda");
    let run = sweep(&spec, &out, &["--jobs", "1"], &[]);
    ok(&run);
    let rows = sweep::results::read_parquet(&out.join("results.parquet")).unwrap();
    assert_eq!(rows.len(), 4);
    for r in &rows {
        assert_eq!(r.status, "ok", "scene {} {}", r.index, r.setting);
        assert!(r.ticks > 0);
    }
    let scene = std::fs::read_to_string(out.join("scenes/0.toml")).unwrap();
    let table: toml::Table = scene.parse().unwrap();
    let dirs = table["package_dirs"].as_array().unwrap();
    let dir = Path::new(dirs[0].as_str().unwrap());
    assert!(
        dir.is_absolute() && dir.join("panda_description").is_dir(),
        "{dir:?}"
    );
    assert!(!String::from_utf8_lossy(&run.stderr).contains("warning"));
}

/// A grid value every drawn scene refuses (a link not on the chain) fails every run: the sweep
/// still writes its results (each run's error in `status`), says on standard error how many
/// failed and why the first did, and exits 1 instead of 0 with a table of NaN.
#[test]
fn a_sweep_whose_every_run_fails_says_why_and_exits_1() {
    let text = spec_text(
        2,
        0.2,
        "count = 1\nshapes = [\"ball\"]\nradius = 0.03\nnear_path = 0.3",
    )
    .replace(
        "solver = [\"tpm\", \"ss\"]\n",
        "ee_link = [\"no_such_link\"]\n",
    )
    .replace("policy = [\"always\", \"on-danger\"]\n", "");
    let spec = write_spec("every-run-fails.toml", &text);
    let out = tmp("every-run-fails");
    let run = sweep(&spec, &out, &["--jobs", "1"], &[]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("warning: 2 of 2 runs failed") && stderr.contains("no_such_link"),
        "{stderr}"
    );
    assert!(
        stderr.contains("error: every one of the 2 runs failed"),
        "{stderr}"
    );
    let rows = sweep::results::read_parquet(&out.join("results.parquet")).unwrap();
    assert_eq!(rows.len(), 2);
    assert!(rows.iter().all(|r| r.status.contains("not on the chain")));
}

/// `tpm sweep` draws figures like `tpm report` and says the same of a `TPM_FONT` it passes
/// over, once, before the runs.
#[test]
fn a_sweep_warns_of_a_tpm_font_it_cannot_use() {
    let spec = write_spec("font.toml", &spec_text(1, 0.2, NEAR_PATH));
    let out = tmp("font");
    let font = tmp("no-such-font.ttf");
    let font = font.to_str().unwrap();
    let output = sweep(&spec, &out, &["--logs", "none"], &[("TPM_FONT", font)]);
    ok(&output);
    let stderr = String::from_utf8_lossy(&output.stderr);
    let warning = format!("warning: TPM_FONT={font}: cannot read it");
    assert_eq!(stderr.matches(&warning).count(), 1, "{stderr}");
}
