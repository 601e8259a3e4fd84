//! The bad-input corpus: every kind of hostile input a user can give `tpm` (scene keys, sizes,
//! arrays, non-finite values and results, URDFs reached through a scene or given directly,
//! stack files, command-line values, unwritable outputs). Each case asserts the exit code, one
//! `error:` line naming the place at fault (file:line:column, or the argument) and no panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bad_inputs");
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn seed_scene() -> String {
    std::fs::read_to_string(format!("{ROOT}/scenes/near.toml"))
        .unwrap()
        .replace("../robots/lwr4.urdf", &format!("{ROOT}/robots/lwr4.urdf"))
}

fn seed_urdf() -> String {
    std::fs::read_to_string(format!("{ROOT}/robots/lwr4.urdf")).unwrap()
}

/// 1-based line of the first line of `text` holding `needle`, comments skipped.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| {
            let l = l.trim_start();
            !l.starts_with('#') && !l.starts_with("<!--") && l.contains(needle)
        })
        .unwrap_or_else(|| panic!("no `{needle}` in the text"))
        + 1
}

/// What a case gives `tpm`, and what it must answer.
struct Case {
    name: String,
    args: Vec<String>,
    /// Standard output goes to /dev/full.
    full_stdout: bool,
    code: i32,
    /// Every one must be in the error line (places, values, limits).
    needles: Vec<String>,
}

impl Case {
    fn check(&self) -> Result<(), String> {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_tpm"));
        cmd.args(&self.args).env("RUST_BACKTRACE", "0");
        if self.full_stdout {
            cmd.stdout(
                std::fs::OpenOptions::new()
                    .write(true)
                    .open("/dev/full")
                    .unwrap(),
            );
        } else {
            cmd.stdout(Stdio::null());
        }
        let out = cmd.stderr(Stdio::piped()).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let fail = |why: &str| Err(format!("{}: {why}\n  stderr: {stderr}", self.name));
        if stderr.contains("panicked") {
            return fail("panic");
        }
        if out.status.code() != Some(self.code) {
            return fail(&format!(
                "exit {:?}, expected {}",
                out.status.code(),
                self.code
            ));
        }
        let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error:")).collect();
        if errors.len() != 1 {
            return fail("not exactly one `error:` line");
        }
        for n in &self.needles {
            if !errors[0].contains(n.as_str()) {
                return fail(&format!("`{n}` is not in the error"));
            }
        }
        Ok(())
    }
}

/// Cases built on files written to the scratch folder.
struct Corpus {
    cases: Vec<Case>,
}

impl Corpus {
    fn write(&self, name: &str, ext: &str, bytes: &[u8]) -> PathBuf {
        let path = dir().join(format!("{name}.{ext}"));
        std::fs::write(&path, bytes).unwrap();
        path
    }

    fn push(&mut self, name: &str, args: Vec<String>, code: i32, needles: Vec<String>) {
        self.cases.push(Case {
            name: name.to_string(),
            args,
            full_stdout: false,
            code,
            needles,
        });
    }

    /// A scene run briefly without a log: exit `code`, the error at `line` of the scene.
    fn scene(&mut self, name: &str, text: &str, line: Option<usize>, expected: &str) {
        self.scene_code(name, text, 2, line, expected);
    }

    fn scene_code(
        &mut self,
        name: &str,
        text: &str,
        code: i32,
        line: Option<usize>,
        expected: &str,
    ) {
        let path = self.write(name, "toml", text.as_bytes());
        let place = match line {
            Some(l) => format!("{}:{l}:", path.display()),
            None => path.display().to_string(),
        };
        let args = run_args(&path, "0.02");
        self.push(name, args, code, vec![place, expected.to_string()]);
    }

    /// A scene refused with the error at byte `offset` of `text`: its line and column.
    fn scene_at(&mut self, name: &str, text: &str, offset: usize, expected: &str) {
        let before = &text[..offset];
        let line = before.matches('\n').count() + 1;
        let column = offset - before.rfind('\n').map_or(0, |i| i + 1) + 1;
        let path = self.write(name, "toml", text.as_bytes());
        let place = format!("{}:{line}:{column}:", path.display());
        self.push(
            name,
            run_args(&path, "0.02"),
            2,
            vec![place, expected.to_string()],
        );
    }

    /// A seed-scene edit `from` -> `to`, located at the line holding `at` (in the edited text).
    fn edit(&mut self, name: &str, from: &str, to: &str, at: &str, expected: &str) {
        let s = seed_scene();
        assert!(s.contains(from), "{name}: the seed has no `{from}`");
        let text = s.replacen(from, to, 1);
        let line = line_of(&text, at);
        self.scene(name, &text, Some(line), expected);
    }

    /// A URDF edit reached through the seed scene: the scene's `robot` line, then the URDF's own
    /// line (the one holding `at`).
    fn urdf(&mut self, name: &str, from: &str, to: &str, at: &str, expected: &str) {
        let u = seed_urdf();
        assert!(u.contains(from), "{name}: the URDF has no `{from}`");
        let urdf = u.replacen(from, to, 1);
        let urdf_path = self.write(name, "urdf", urdf.as_bytes());
        let scene = seed_scene().replace(
            &format!("{ROOT}/robots/lwr4.urdf"),
            urdf_path.to_str().unwrap(),
        );
        let scene_path = self.write(&format!("{name}-scene"), "toml", scene.as_bytes());
        let needles = vec![
            format!("{}:{}:", scene_path.display(), line_of(&scene, "robot =")),
            format!("{}:{}:", urdf_path.display(), line_of(&urdf, at)),
            expected.to_string(),
        ];
        self.push(name, run_args(&scene_path, "0.02"), 2, needles);
        // The same URDF given directly to `tpm kinematics`: its own line.
        let args = vec![
            "kinematics".into(),
            urdf_path.display().to_string(),
            "--q".into(),
            "0,0,0,0,0,0,0".into(),
        ];
        let needles = vec![
            format!("{}:{}:", urdf_path.display(), line_of(&urdf, at)),
            expected.to_string(),
        ];
        // Masses and inertias are the physics arm's: `tpm kinematics` does not read them.
        if !expected.contains("no positive mass") && !expected.contains("negative principal") {
            self.push(&format!("{name} (kinematics)"), args, 2, needles);
        }
    }

    /// A stack file for `tpm solve`, refused with `needles`.
    fn stack(&mut self, name: &str, text: &str, needles: &[&str]) {
        let path = self.write(name, "json", text.as_bytes());
        let mut all = vec![path.display().to_string()];
        all.extend(needles.iter().map(|s| s.to_string()));
        self.push(
            name,
            vec!["solve".into(), path.display().to_string()],
            2,
            all,
        );
    }
}

fn run_args(scene: &Path, duration: &str) -> Vec<String> {
    [
        "run",
        scene.to_str().unwrap(),
        "--no-log",
        "--physics",
        "none",
        "--duration",
        duration,
    ]
    .map(String::from)
    .to_vec()
}

fn scene_cases(c: &mut Corpus) {
    // Sizes: ticks, obstacles, the file itself.
    c.edit(
        "huge duration",
        "duration = 9.0",
        "duration = 1e9",
        "duration =",
        "limit of 1e9",
    );
    c.edit(
        "tiny dt",
        "dt = 0.001",
        "dt = 1e-12",
        "duration =",
        "1e-12 s",
    );
    let mut many = seed_scene();
    for i in 0..1001 {
        many.push_str(&format!(
            "\n[[obstacles]]\nname = \"b{i}\"\nshape = {{ type = \"ball\", radius = 0.01 }}\nposition = [5.0, {i}.0, 0.0]\n"
        ));
    }
    let line = line_of(&many, "name = \"b999\"") - 1;
    c.scene("1002 obstacles", &many, Some(line), "limit of 1000");
    let big = format!("{}\n# {}\n", seed_scene(), "x".repeat(17 << 20));
    c.scene("17 MiB scene", &big, None, "limit of 16777216 bytes");

    // Keys inside [trajectory] at the key; keys the user never wrote are not blamed.
    for (key, from, to, expected) in [
        (
            "period",
            "period = 8.0",
            "period = -8.0",
            "period must be a positive",
        ),
        (
            "period",
            "period = 8.0",
            "period = 0.0",
            "period must be a positive",
        ),
        (
            "radius",
            "radius = 0.15",
            "radius = -0.15",
            "radius must be a positive",
        ),
        (
            "radius",
            "radius = 0.15",
            "radius = inf",
            "radius must be a positive",
        ),
        (
            "normal",
            "normal = [1.0, 0.0, 0.0]",
            "normal = [0.0, 0.0, 0.0]",
            "normal must be non-zero",
        ),
        (
            "normal",
            "normal = [1.0, 0.0, 0.0]",
            "normal = [inf, 0.0, 0.0]",
            "finite",
        ),
        (
            "start_direction",
            "start_direction = [0.0, -0.7071, 0.7071]",
            "start_direction = [1.0, 0.0, 0.0]",
            "parallel",
        ),
        (
            "start_direction",
            "start_direction = [0.0, -0.7071, 0.7071]",
            "start_direction = [nan, 0.0, 1.0]",
            "finite",
        ),
    ] {
        c.edit(
            &format!("trajectory {key} {to}"),
            from,
            to,
            &format!("{key} ="),
            expected,
        );
    }
    c.edit(
        "control_divider 2^32-1",
        "dt = 0.001",
        "dt = 0.001\ncontrol_divider = 4294967295",
        "control_divider",
        "control_divider = 4294967295",
    );
    c.edit(
        "control_divider 0",
        "dt = 0.001",
        "dt = 0.001\ncontrol_divider = 0",
        "control_divider",
        "at least 1",
    );
    c.edit(
        "control_divider 2^32",
        "dt = 0.001",
        "dt = 0.001\ncontrol_divider = 4294967296",
        "control_divider",
        "invalid value",
    );
    c.edit(
        "control_divider -1",
        "dt = 0.001",
        "dt = 0.001\ncontrol_divider = -1",
        "control_divider",
        "invalid value",
    );
    c.edit(
        "control_divider makes the default limit_gain invalid",
        "dt = 0.001",
        "dt = 0.001\ncontrol_divider = 200",
        "control_divider",
        "limit_gain",
    );
    c.edit(
        "limit_gain written",
        "kp_ee = 4.0",
        "kp_ee = 4.0\nlimit_gain = -1.0",
        "limit_gain",
        "limit_gain",
    );
    c.edit(
        "kp_ee negative",
        "kp_ee = 4.0",
        "kp_ee = -4.0",
        "kp_ee",
        "kp_ee",
    );
    c.edit(
        "critical negative",
        "critical = 0.1",
        "critical = -0.1",
        "critical =",
        "critical",
    );
    c.edit(
        "dangerous below critical",
        "dangerous = 0.2",
        "dangerous = 0.05",
        "dangerous =",
        "dangerous",
    );
    c.edit(
        "hysteresis negative",
        "hysteresis = 0.01",
        "hysteresis = -0.01",
        "hysteresis",
        "hysteresis",
    );
    c.edit(
        "damping negative",
        "lambda_max = 0.07",
        "lambda_max = -0.07",
        "damping =",
        "damping.lambda_max",
    );
    c.edit(
        "repulsion rho zero",
        "repulsion_cp = { v_max = 0.5, rho = 0.25",
        "repulsion_cp = { v_max = 0.5, rho = 0.0",
        "repulsion_cp",
        "repulsion_cp.rho",
    );

    // Arrays of the wrong length, everywhere.
    let arrays = [
        (
            "obstacle position",
            "position = [0.3825, -0.0238, 0.4664]",
            "position = [0.3825, -0.0238, 0.4664, 1.0]",
            "found 4",
        ),
        (
            "obstacle position short",
            "position = [0.3825, -0.0238, 0.4664]",
            "position = [0.3825, -0.0238]",
            "found 2",
        ),
        (
            "obstacle rpy",
            "position = [0.3825, -0.0238, 0.4664]",
            "position = [0.3825, -0.0238, 0.4664]\nrpy = [0.0, 0.0, 0.0, 0.0]",
            "found 4",
        ),
        (
            "obstacle rpy empty",
            "position = [0.3825, -0.0238, 0.4664]",
            "position = [0.3825, -0.0238, 0.4664]\nrpy = []",
            "found 0",
        ),
        (
            "circle normal",
            "normal = [1.0, 0.0, 0.0]",
            "normal = [1.0, 0.0, 0.0, 0.0]",
            "found 4",
        ),
        (
            "circle start_direction",
            "start_direction = [0.0, -0.7071, 0.7071]",
            "start_direction = [0.0, -0.7071]",
            "found 2",
        ),
        (
            "cuboid half_extents",
            "shape = { type = \"ball\", radius = 0.04 }",
            "shape = { type = \"cuboid\", half_extents = [0.1, 0.1] }",
            "found 2",
        ),
        (
            "motion velocity",
            "position = [0.3825, -0.0238, 0.4664]",
            "position = [0.3825, -0.0238, 0.4664]\nmotion = { type = \"linear\", velocity = [0.1, 0.0, 0.0, 0.0] }",
            "found 4",
        ),
        (
            "motion amplitude",
            "position = [0.3825, -0.0238, 0.4664]",
            "position = [0.3825, -0.0238, 0.4664]\nmotion = { type = \"sine\", amplitude = [0.1], period = 1.0 }",
            "found 1",
        ),
        (
            "control point offset",
            "{ name = \"elbow\", link = \"link_4\", offset = [0.0, 0.0, 0.0] }",
            "{ name = \"elbow\", link = \"link_4\", offset = [0.0, 0.0, 0.0, 0.0] }",
            "found 4",
        ),
        (
            "control point to",
            "to = [0.0, 0.0, 0.39] }",
            "to = [0.0] }",
            "found 1",
        ),
    ];
    for (name, from, to, expected) in arrays {
        let key = to.lines().last().unwrap();
        c.edit(&format!("array {name}"), from, to, key, expected);
    }
    c.edit(
        "q0 short",
        "q0 = [0.2, -0.7,",
        "q0 = [-0.7,",
        "q0",
        "q0 has 6 values",
    );
    c.edit(
        "q0 long",
        "q0 = [0.2, -0.7,",
        "q0 = [0.0, 0.2, -0.7,",
        "q0",
        "q0 has 8 values",
    );
    c.edit(
        "q0 empty",
        "q0 = [0.2, -0.7, 0.1, -0.85, 1.5, 1.0, 0.0]",
        "q0 = []",
        "q0",
        "q0 is empty",
    );

    // Non-finite values in the file.
    for (name, from, to, at) in [
        ("q0 nan", "q0 = [0.2, -0.7,", "q0 = [0.2, nan,", "q0"),
        ("q0 inf", "q0 = [0.2, -0.7,", "q0 = [0.2, -inf,", "q0"),
        (
            "duration inf",
            "duration = 9.0",
            "duration = inf",
            "duration =",
        ),
        ("dt nan", "dt = 0.001", "dt = nan", "dt ="),
        ("kp_ee nan", "kp_ee = 4.0", "kp_ee = nan", "kp_ee"),
        (
            "kp_elevation inf",
            "kp_elevation = 2.0",
            "kp_elevation = inf",
            "kp_elevation",
        ),
        (
            "obstacle radius nan",
            "radius = 0.04",
            "radius = nan",
            "[[obstacles]]",
        ),
        (
            "obstacle position inf",
            "position = [0.3825,",
            "position = [inf,",
            "[[obstacles]]",
        ),
        ("period inf", "period = 8.0", "period = inf", "period"),
    ] {
        c.edit(&format!("non-finite {name}"), from, to, at, "");
    }

    // Results that are not finite: exit 1 naming what diverged, never `inf` in a summary.
    let s = seed_scene().replace("radius = 0.15", "radius = 1e300");
    c.scene_code("circle radius 1e300", &s, 1, None, "end_effector");
    let s = seed_scene();
    let (a, b) = (
        s.find("[trajectory]").unwrap(),
        s.find("[controller]").unwrap(),
    );
    let line = format!(
        "{}[trajectory]\ntype = \"linear\"\nto = [1e308, 0.0, 0.5]\nduration = 5.0\n\n{}",
        &s[..a],
        &s[b..]
    );
    c.scene_code("line to 1e308", &line, 1, None, "diverged");

    // Types, unknown and missing keys, names.
    c.edit(
        "duration string",
        "duration = 9.0",
        "duration = \"long\"",
        "duration",
        "invalid type",
    );
    c.edit(
        "policy unknown",
        "policy = \"on-danger\"",
        "policy = \"sometimes\"",
        "policy",
        "unknown variant",
    );
    c.edit(
        "solver unknown",
        "solver = \"tpm\"",
        "solver = \"magic\"",
        "solver",
        "unknown variant",
    );
    c.edit(
        "physics unknown",
        "physics = \"rapier\"",
        "physics = \"bullet\"",
        "physics =",
        "unknown variant",
    );
    c.edit(
        "unknown top key",
        "dt = 0.001",
        "dt = 0.001\nspeed = 3",
        "speed",
        "unknown field `speed`",
    );
    c.edit(
        "unknown trajectory key",
        "period = 8.0",
        "period = 8.0\nlaps = 2",
        "laps",
        "unknown field `laps`",
    );
    c.edit(
        "unknown obstacle key",
        "radius = 0.04 }",
        "radius = 0.04 }\ncolor = \"red\"",
        "color",
        "unknown field `color`",
    );
    c.edit(
        "unknown shape",
        "type = \"ball\"",
        "type = \"torus\"",
        "torus",
        "unknown variant",
    );
    let s = seed_scene();
    let a = s.find("control_points = [").unwrap();
    let b = a + s[a..].find("\n]\n").unwrap() + 3;
    let preset = format!("{}control_points = \"all\"\n{}", &s[..a], &s[b..]);
    let line = line_of(&preset, "control_points");
    c.scene(
        "unknown control_points preset",
        &preset,
        Some(line),
        "control_points = \"all\"",
    );
    c.edit(
        "control point on no link",
        "link = \"link_4\"",
        "link = \"link_9\"",
        "control_points",
        "link_9",
    );
    c.edit(
        "base_link unknown",
        "dt = 0.001",
        "dt = 0.001\nbase_link = \"nope\"",
        "base_link",
        "unknown link `nope`",
    );
    c.edit(
        "tip_link unknown",
        "dt = 0.001",
        "dt = 0.001\ntip_link = \"nope\"",
        "tip_link",
        "unknown link `nope`",
    );
    c.edit(
        "tip_link above base",
        "dt = 0.001",
        "dt = 0.001\nbase_link = \"link_4\"\ntip_link = \"link_2\"",
        "tip_link",
        "link_2",
    );
    c.edit(
        "robot missing",
        "lwr4.urdf",
        "lwr5.urdf",
        "robot =",
        "lwr5.urdf",
    );
    c.edit(
        "obstacle name empty",
        "name = \"ball\"",
        "name = \"\"",
        "[[obstacles]]",
        "non-empty name",
    );
    c.edit(
        "two obstacles one name",
        "position = [0.3825, -0.0238, 0.4664]",
        "position = [0.3825, -0.0238, 0.4664]\n\n[[obstacles]]\nname = \"ball\" # again\nshape = { type = \"ball\", radius = 0.04 }\nposition = [2.0, 0.0, 0.0]",
        "# again",
        "two obstacles are named",
    );
    c.edit(
        "dt longer than duration",
        "dt = 0.001",
        "dt = 10.0",
        "dt =",
        "longer than the duration",
    );
    // Every scene-level key but these two has a default (tests/minimal_scene.rs).
    let s = seed_scene().replace(&format!("robot = \"{ROOT}/robots/lwr4.urdf\"\n"), "");
    c.scene("missing robot", &s, Some(1), "missing field `robot`");
    let s = seed_scene();
    let s = &s[..s.find("[trajectory]").unwrap()];
    c.scene(
        "missing trajectory",
        s,
        Some(1),
        "missing field `trajectory`",
    );
    c.scene("not toml", "this is not toml = = =", Some(1), "");
    c.scene("empty file", "", Some(1), "missing field");
    let mut bytes = seed_scene().into_bytes();
    let at = seed_scene().find("near\"").unwrap() + 2;
    bytes.insert(at, 0xff);
    let path = c.write("invalid utf-8", "toml", &bytes);
    let line = line_of(&seed_scene(), "name = \"near\"");
    c.push(
        "invalid utf-8 scene",
        run_args(&path, "0.02"),
        2,
        vec![
            format!("{}:{line}:11:", path.display()),
            "invalid UTF-8".into(),
        ],
    );
}

/// Errors inside `[[tasks]]` and the path tables (ellipse, waypoints, a task's orientation
/// path) point at the key or value at fault, line and column, not at the table's header.
fn task_and_path_cases(c: &mut Corpus) {
    // (name, what is appended to the seed scene, the text the error must point at, message).
    let tasks = [
        (
            "task unknown key",
            "[[tasks]]\ntype = \"pose\"\nkp = 4.0\nkpp = 3.0\n",
            "kpp",
            "unknown field `kpp`",
        ),
        (
            "task gain a string",
            "[[tasks]]\ntype = \"pose\"\nkp = \"fast\"\n",
            "kp = \"fast\"",
            "invalid type",
        ),
        (
            "task offset of two",
            "[[tasks]]\ntype = \"position\"\noffset = [0.0, 0.1]\n",
            "offset",
            "array of length 3",
        ),
        (
            "task offset nan",
            "[[tasks]]\ntype = \"position\"\noffset = [0.0, nan, 0.1]\n",
            "offset",
            "finite",
        ),
        (
            "task gain negative",
            "[[tasks]]\ntype = \"position\"\nname = \"a\"\nkp = -1.0\n",
            "kp = -1.0",
            "kp must be a number >= 0",
        ),
        (
            "second task's kp_orientation negative",
            "[[tasks]]\ntype = \"position\"\n\n[[tasks]]\ntype = \"pose\"\nkp = 1.0\nkp_orientation = -2.0\n",
            "kp_orientation",
            "kp_orientation must be a number >= 0",
        ),
        (
            "orientation path unknown key",
            "[[tasks]]\ntype = \"pose\"\norientation = { rpy = [[0.0, 0.0, 0.0]], durationz = [] }\n",
            "durationz",
            "unknown field `durationz`",
        ),
        (
            "orientation path without rpy, second task",
            "[[tasks]]\ntype = \"position\"\n\n[[tasks]]\ntype = \"pose\"\norientation = { durations = [1.0] }\n",
            "orientation",
            "missing field `rpy`",
        ),
        (
            "orientation path durations",
            "[[tasks]]\ntype = \"orientation\"\norientation = { rpy = [[0.0, 0.0, 0.0], [0.1, 0.2, 0.3]], durations = [] }\n",
            "durations = []",
            "need 1 positive durations",
        ),
        (
            "posture q nan",
            "[[tasks]]\ntype = \"posture\"\nq = [0.1, nan, 0, 0, 0, 0, 0]\n",
            "nan",
            "q[1] must be a finite number",
        ),
        (
            "two tasks named alike",
            "[[tasks]]\ntype = \"position\"\nname = \"a\"\n\n[[tasks]]\ntype = \"elevation\"\nname = \"a\"\n",
            "name = \"a\"\n\n",
            "two tasks are named `a`",
        ),
        (
            "task link not on the chain",
            "[[tasks]]\ntype = \"pose\"\nlink = \"nope\"\n",
            "link = \"nope\"",
            "link `nope` is not on the chain",
        ),
        (
            "elevation from not on the chain",
            "[[tasks]]\ntype = \"position\"\n\n[[tasks]]\ntype = \"elevation\"\nfrom = \"nope\"\n",
            "from = \"nope\"",
            "tasks[1].from",
        ),
        (
            "posture joint not on the chain",
            "[[tasks]]\ntype = \"posture\"\njoints = [\"joint_1\", \"joint_x\"]\n",
            "\"joint_x\"",
            "joint `joint_x` is not on the chain",
        ),
        (
            "posture q of the wrong length",
            "[[tasks]]\ntype = \"posture\"\njoints = [\"joint_1\"]\nq = [0.1, 0.2]\n",
            "q = [0.1, 0.2]",
            "2 values for the task's 1 joints",
        ),
    ];
    let seed = seed_scene();
    for (name, tasks, at, expected) in tasks {
        let text = format!("{seed}\n{tasks}");
        // The last occurrence: the needle may also be in the seed's comments (`name`).
        let mut offset = seed.len() + 1 + tasks.find(at).unwrap();
        if name == "two tasks named alike" {
            offset = seed.len() + 1 + tasks.rfind("name = \"a\"").unwrap();
        }
        c.scene_at(name, &text, offset, expected);
    }

    let ellipse = std::fs::read_to_string(format!("{ROOT}/scenes/ellipse.toml"))
        .unwrap()
        .replace("../robots/lwr4.urdf", &format!("{ROOT}/robots/lwr4.urdf"));
    let start = ellipse.find("[trajectory]").unwrap();
    let end = ellipse.find("[[obstacles]]").unwrap();
    let waypoints = format!(
        "{}[trajectory]\ntype = \"waypoints\"\npoints = [[0.3, 0.0, 0.9], [0.3, 0.2, 1.0], [0.2, 0.1, 0.8]]\ndurations = [3.0, 2.5]\n\n{}",
        &ellipse[..start],
        &ellipse[end..]
    );
    // (name, base, from -> to, the text the error must point at, message).
    let paths = [
        (
            "ellipse centre nan",
            &ellipse,
            "centre = [0.21, 0.0, 0.92]",
            "centre = [0.21, nan, 0.92]",
            "centre = [",
            "centre must be finite",
        ),
        (
            "ellipse v parallel to u",
            &ellipse,
            "v = [0.0, 0.12, 0.03]",
            "v = [0.0, -0.12, 0.24]",
            "v = [0.0, -0.12",
            "not parallel",
        ),
        (
            "ellipse period negative",
            &ellipse,
            "period = 12.0",
            "period = -1.0",
            "period = -1.0",
            "period must be a positive",
        ),
        (
            "ellipse laps negative",
            &ellipse,
            "laps = 2",
            "laps = -2",
            "laps = -2",
            "laps must be positive",
        ),
        (
            "ellipse unknown key",
            &ellipse,
            "laps = 2",
            "laps = 2\nlapz = 3",
            "lapz",
            "unknown field `lapz`",
        ),
        (
            "ellipse without period: at the table",
            &ellipse,
            "period = 12.0",
            "",
            "[trajectory]",
            "missing field `period`",
        ),
        (
            "waypoint durations one short",
            &waypoints,
            "durations = [3.0, 2.5]",
            "durations = [3.0]",
            "durations = [3.0]",
            "3 points need 2 positive segment durations",
        ),
        (
            "waypoint duration negative",
            &waypoints,
            "durations = [3.0, 2.5]",
            "durations = [3.0, -2.5]",
            "-2.5",
            "positive segment durations",
        ),
        (
            "waypoint point nan",
            &waypoints,
            "[0.2, 0.1, 0.8]]",
            "[0.2, nan, 0.8]]",
            "[0.2, nan",
            "points[2] must be finite",
        ),
        (
            "waypoint point of two",
            &waypoints,
            "[0.2, 0.1, 0.8]]",
            "[0.2, 0.1]]",
            "points = ",
            "array of length 3",
        ),
    ];
    for (name, base, from, to, at, expected) in paths {
        assert!(base.contains(from), "{name}: no `{from}`");
        let text = base.replacen(from, to, 1);
        c.scene_at(name, &text, text.find(at).unwrap(), expected);
    }
}

fn urdf_cases(c: &mut Corpus) {
    let v = "velocity=\"1.9198621771937625\"";
    // velocity="0" is no limit (kinematics: a_zero_velocity_limit_is_no_limit).
    c.urdf(
        "urdf velocity -1",
        v,
        "velocity=\"-1\"",
        "velocity=\"-1\"",
        "non-negative `velocity`",
    );
    c.urdf(
        "urdf velocity nan",
        v,
        "velocity=\"nan\"",
        "velocity=\"nan\"",
        "finite number",
    );
    c.urdf(
        "urdf lower above upper",
        "lower=\"-2.9670597283903604\"",
        "lower=\"2.99\"",
        "lower=\"2.99\"",
        "lower <= upper",
    );
    c.urdf(
        "urdf effort negative",
        "effort=\"176.0\"",
        "effort=\"-1\"",
        "effort=\"-1\"",
        "effort",
    );
    c.urdf(
        "urdf mass negative",
        "<mass value=\"2.6\"/>",
        "<mass value=\"-2.6\"/>",
        "-2.6",
        "non-negative mass",
    );
    c.urdf(
        "urdf inertia not positive definite",
        "ixx=\"0.0114129\"",
        "ixx=\"-0.0114129\"",
        "-0.0114129",
        "negative principal moment",
    );
    c.urdf(
        "urdf inertia off-diagonal too large",
        "ixx=\"0.0114129\" ixy=\"0\"",
        "ixx=\"0.0114129\" ixy=\"0.5\"",
        "ixy=\"0.5\"",
        "negative principal moment",
    );
    c.urdf(
        "urdf zero mass on a moving link",
        "<mass value=\"2.6\"/>\n      <inertia ixx=\"0.0114129\" ixy=\"0\" ixz=\"0\" iyy=\"0.0114129\" iyz=\"0\" izz=\"0.0054925\"/>",
        "<mass value=\"0\"/>\n      <inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" izz=\"0\"/>",
        "<link name=\"link_1\"",
        "no positive mass",
    );
    c.urdf(
        "urdf axis zero",
        "<axis xyz=\"0 0 1\"/>",
        "<axis xyz=\"0 0 0\"/>",
        "<axis xyz=\"0 0 0\"/>",
        "non-zero axis",
    );
    c.urdf(
        "urdf axis two numbers",
        "<axis xyz=\"0 0 1\"/>",
        "<axis xyz=\"0 1\"/>",
        "<axis xyz=\"0 1\"/>",
        "three finite numbers",
    );
    c.urdf(
        "urdf axis four numbers",
        "<axis xyz=\"0 0 1\"/>",
        "<axis xyz=\"0 0 1 0\"/>",
        "<axis xyz=\"0 0 1 0\"/>",
        "three finite numbers",
    );
    c.urdf(
        "urdf origin four numbers",
        "<origin xyz=\"0 0 0.05\"",
        "<origin xyz=\"0 0 0.05 1\"",
        "0.05 1",
        "three finite numbers",
    );
    c.urdf(
        "urdf joint type",
        "type=\"revolute\"",
        "type=\"floating\"",
        "type=\"floating\"",
        "not supported",
    );
    c.urdf(
        "urdf joint type unknown",
        "type=\"revolute\"",
        "type=\"hinge\"",
        "type=\"hinge\"",
        "hinge",
    );
    c.urdf(
        "urdf unknown child",
        "<child link=\"link_1\"/>",
        "<child link=\"link_99\"/>",
        "link_99",
        "link_99",
    );
    // roxmltree notices the unclosed tag at the next line's first name.
    c.urdf(
        "urdf malformed xml",
        "<inertial>",
        "<inertial",
        "<origin xyz=\"0 0 0.05\"",
        "malformed XML",
    );
    c.urdf(
        "urdf negative radius",
        "radius=\"",
        "radius=\"-",
        "radius=\"-",
        "positive `radius`",
    );
    c.urdf(
        "urdf two roots",
        "</robot>",
        "  <link name=\"orphan\"/>\n</robot>",
        "orphan",
        "root link",
    );
}

fn stack_cases(c: &mut Corpus) {
    let row = "[1, 0, 0, 0, 0, 0, 0]";
    c.stack(
        "stack n 1e18",
        "{\"n\": 1000000000000000000, \"tasks\": []}",
        &[":1:", "limit of 1024"],
    );
    c.stack(
        "stack n 1e18 float",
        "{\"n\": 1e18, \"tasks\": []}",
        &[":1:", "invalid type"],
    );
    c.stack(
        "stack n negative",
        "{\"n\": -7, \"tasks\": []}",
        &[":1:", "invalid value"],
    );
    c.stack(
        "stack n 2000",
        "{\"n\": 2000, \"tasks\": []}",
        &[":1:", "limit of 1024"],
    );
    let rows = vec![row; 100_000].join(",");
    let b = vec!["0"; 100_000].join(",");
    c.stack(
        "stack 100000 rows",
        &format!("{{\"n\": 7, \"tasks\": [{{\"A\": [{rows}], \"b\": [{b}]}}]}}"),
        &[":1:", "100000 rows", "limit of 1024"],
    );
    let task = format!(
        "{{\"A\": [{}], \"b\": [{}]}}",
        vec![row; 600].join(","),
        vec!["0"; 600].join(",")
    );
    c.stack(
        "stack 1200 rows over two tasks",
        &format!("{{\"n\": 7,\n\"tasks\": [{task},\n{task}]}}"),
        &[":3:", "task 1", "1200 rows"],
    );
    c.stack(
        "stack n 0",
        "{\"n\": 0, \"tasks\": [{\"A\": [[]], \"b\": [0]}]}",
        &["n = 0"],
    );
    c.stack(
        "stack no tasks",
        "{\"n\": 7, \"tasks\": []}",
        &["\"tasks\" is empty"],
    );
    c.stack(
        "stack row length",
        "{\"n\": 7, \"tasks\": [{\"A\": [[1, 2]], \"b\": [0]}]}",
        &["task 0", "row 0", "expected n = 7"],
    );
    c.stack(
        "stack b length",
        &format!("{{\"n\": 7, \"tasks\": [{{\"A\": [{row}], \"b\": [0, 1]}}]}}"),
        &["task 0", "\"b\" has 2"],
    );
    c.stack(
        "stack no rows",
        "{\"n\": 7, \"tasks\": [{\"A\": [], \"b\": []}]}",
        &["task 0", "no rows"],
    );
    c.stack(
        "stack unknown field",
        "{\"n\": 7, \"tasks\": [], \"x\": 1}",
        &[":1:", "unknown field `x`"],
    );
    c.stack(
        "stack truncated",
        "{\"n\": 7, \"tasks\": [",
        &[":1:", "EOF"],
    );
    c.stack("stack not json", "n = 7", &[":1:", "expected"]);
    c.stack("stack empty", "", &[":1:", "EOF"]);
    c.stack(
        "stack nan",
        &format!("{{\"n\": 7, \"tasks\": [{{\"name\": \"t\", \"A\": [{row}], \"b\": [NaN]}}]}}"),
        &[":1:"],
    );
    c.stack(
        "stack 1e400",
        &format!("{{\"n\": 7, \"tasks\": [{{\"name\": \"t\", \"A\": [{row}], \"b\": [1e400]}}]}}"),
        &[":1:", "out of range"],
    );
    c.stack(
        "stack huge entries",
        "{\"n\": 1, \"tasks\": [{\"name\": \"big\", \"A\": [[1e300]], \"b\": [1e300]}]}",
        &["task 0 (\"big\")", "row 0"],
    );
    let path = c.write(
        "stack invalid utf-8",
        "json",
        b"{\"n\": 7,\n \"tasks\": [\xff]}",
    );
    c.push(
        "stack invalid utf-8",
        vec!["solve".into(), path.display().to_string()],
        2,
        vec![format!("{}:2:12:", path.display()), "invalid UTF-8".into()],
    );
    let path = c.write("stack big file", "json", &vec![b' '; (64 << 20) + 1]);
    c.push(
        "stack 64 MiB file",
        vec!["solve".into(), path.display().to_string()],
        2,
        vec![path.display().to_string(), "limit of 67108864 bytes".into()],
    );
    c.push(
        "stack missing file",
        vec!["solve".into(), "no/such/stack.json".into()],
        2,
        vec!["no/such/stack.json".into()],
    );
    c.push(
        "stack is a directory",
        vec!["solve".into(), dir().display().to_string()],
        2,
        vec![dir().display().to_string()],
    );
}

fn argument_cases(c: &mut Corpus) {
    let seed = c.write("seed", "toml", seed_scene().as_bytes());
    for (value, expected) in [
        ("1e300", "--duration 1e300"),
        ("1e7", "limit of 1e9"),
        ("0", "--duration must be a positive"),
        ("-1", "--duration must be a positive"),
        ("nan", "--duration must be a positive"),
        ("inf", "--duration must be a positive"),
    ] {
        c.push(
            &format!("--duration {value}"),
            run_args(&seed, value),
            2,
            vec![expected.into()],
        );
    }
    c.push(
        "--duration not a number",
        run_args(&seed, "soon"),
        2,
        vec!["--duration".into()],
    );
    c.push(
        "--policy unknown",
        vec![
            "run".into(),
            seed.display().to_string(),
            "--policy".into(),
            "never".into(),
        ],
        2,
        vec!["--policy".into()],
    );
    c.push(
        "no scene",
        vec!["run".into()],
        2,
        vec!["required arguments".into()],
    );
    c.push(
        "scene missing",
        vec!["run".into(), "no/such/scene.toml".into()],
        2,
        vec!["no/such/scene.toml".into()],
    );
    c.push(
        "scene is a directory",
        vec!["run".into(), dir().display().to_string()],
        2,
        vec![dir().display().to_string()],
    );
    let urdf = format!("{ROOT}/robots/lwr4.urdf");
    for (q, expected) in [
        ("1,2", "--q"),
        ("a,b,c,d,e,f,g", "--q"),
        ("0,0,0,0,0,0,nan", "--q"),
    ] {
        c.push(
            &format!("kinematics --q {q}"),
            vec!["kinematics".into(), urdf.clone(), "--q".into(), q.into()],
            2,
            vec![expected.into()],
        );
    }
    c.push(
        "kinematics --point unknown link",
        vec![
            "kinematics".into(),
            urdf.clone(),
            "--q".into(),
            "0,0,0,0,0,0,0".into(),
            "--point".into(),
            "link_9:0,0,0".into(),
        ],
        2,
        vec!["link_9".into()],
    );
    c.push(
        "kinematics --base unknown",
        vec![
            "kinematics".into(),
            urdf.clone(),
            "--q".into(),
            "0,0,0,0,0,0,0".into(),
            "--base".into(),
            "nope".into(),
        ],
        2,
        vec!["nope".into()],
    );
    let stack = c.write(
        "good stack",
        "json",
        b"{\"n\": 2, \"tasks\": [{\"A\": [[1, 0]], \"b\": [1]}]}",
    );
    for damping in ["-1", "nan", "1,2,3", "x"] {
        c.push(
            &format!("solve --damping {damping}"),
            vec![
                "solve".into(),
                stack.display().to_string(),
                format!("--damping={damping}"),
            ],
            2,
            vec!["--damping".into()],
        );
    }
    c.push(
        "report --jobs 0",
        vec!["report".into(), "--jobs".into(), "0".into()],
        2,
        vec!["--jobs".into()],
    );
    c.push(
        "report --duration 1e9",
        vec!["report".into(), "--duration".into(), "1e9".into()],
        2,
        vec!["--duration".into(), "limit".into()],
    );
    c.push(
        "run --out into a missing folder's file",
        vec![
            "run".into(),
            seed.display().to_string(),
            "--physics".into(),
            "none".into(),
            "--duration".into(),
            "0.02".into(),
            "--out".into(),
            "/proc/no/such.mcap".into(),
        ],
        1,
        vec!["/proc/no".into()],
    );
    c.push(
        "run --out a device",
        vec![
            "run".into(),
            seed.display().to_string(),
            "--physics".into(),
            "none".into(),
            "--duration".into(),
            "0.02".into(),
            "--out".into(),
            "/dev/null".into(),
        ],
        1,
        vec!["/dev/null".into(), "not a regular file".into()],
    );
    c.push(
        "run --summary-json into a directory",
        vec![
            "run".into(),
            seed.display().to_string(),
            "--no-log".into(),
            "--physics".into(),
            "none".into(),
            "--duration".into(),
            "0.02".into(),
            "--summary-json".into(),
            dir().display().to_string(),
        ],
        1,
        vec![dir().display().to_string()],
    );
}

fn output_cases(c: &mut Corpus) {
    let seed = c.write("seed-out", "toml", seed_scene().as_bytes());
    let stack = c.write(
        "good stack out",
        "json",
        b"{\"n\": 2, \"tasks\": [{\"A\": [[1, 0]], \"b\": [1]}]}",
    );
    let urdf = format!("{ROOT}/robots/lwr4.urdf");
    for (name, args) in [
        ("run > /dev/full", run_args(&seed, "0.02")),
        (
            "solve > /dev/full",
            vec!["solve".into(), stack.display().to_string()],
        ),
        (
            "solve --json > /dev/full",
            vec!["solve".into(), stack.display().to_string(), "--json".into()],
        ),
        (
            "kinematics > /dev/full",
            vec![
                "kinematics".into(),
                urdf.clone(),
                "--q".into(),
                "0,0,0,0,0,0,0".into(),
            ],
        ),
        (
            "kinematics --json > /dev/full",
            vec![
                "kinematics".into(),
                urdf.clone(),
                "--q".into(),
                "0,0,0,0,0,0,0".into(),
                "--json".into(),
            ],
        ),
    ] {
        c.cases.push(Case {
            name: name.into(),
            args,
            full_stdout: true,
            code: 1,
            needles: vec!["no space left on device".into()],
        });
    }
}

#[test]
fn every_bad_input_is_refused_with_a_located_error_and_no_panic() {
    let mut c = Corpus { cases: Vec::new() };
    scene_cases(&mut c);
    task_and_path_cases(&mut c);
    urdf_cases(&mut c);
    stack_cases(&mut c);
    argument_cases(&mut c);
    output_cases(&mut c);
    assert!(c.cases.len() >= 100, "only {} cases", c.cases.len());
    // Alone first: a child spawned meanwhile by another thread would hold the pipe open.
    a_closed_stdout_pipe_is_one_error_line_not_a_panic();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let failures: Vec<String> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..2)
            .map(|_| {
                s.spawn(|| {
                    let mut failed = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(case) = c.cases.get(i) else { break };
                        if let Err(e) = case.check() {
                            failed.push(e);
                        }
                    }
                    failed
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap())
            .collect()
    });
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        c.cases.len(),
        failures.join("\n")
    );
}

fn a_closed_stdout_pipe_is_one_error_line_not_a_panic() {
    let path = dir().join("pipe.toml");
    std::fs::write(&path, seed_scene()).unwrap();
    // The read end is closed before the child starts: no race with a loaded machine.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_tpm"))
        .args(run_args(&path, "0.05"))
        .env("RUST_BACKTRACE", "0")
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("broken pipe"), "{stderr}");
}
