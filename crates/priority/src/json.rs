//! A stack read from JSON, `{"n": N, "tasks": [{"name": "...", "A": [[...], ...], "b": [...]},
//! ...]}` (tasks from the highest priority), with its sizes checked while it is parsed, before
//! the stack and the solver's m x m workspace are allocated.

use crate::Stack;
use serde::Deserialize;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use std::fmt;

/// Joints (`n`) a stack file may have.
pub const MAX_JOINTS: usize = 1024;
/// Rows of all tasks together (m): the solver keeps several m x m matrices.
pub const MAX_ROWS: usize = 1024;

/// A stack file that is not valid. `line` and `column` are 1-based (0 when unknown).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StackJsonError {
    /// Not the JSON of a stack, or a size over its limit, at a place in the text.
    #[error("line {line}, column {column}: {message}")]
    Json {
        /// Line where the parser stopped.
        line: usize,
        /// Column where the parser stopped.
        column: usize,
        /// What was wrong.
        message: String,
    },
    /// `n` is 0.
    #[error("n = 0: a stack needs at least one joint")]
    ZeroJoints,
    /// No task.
    #[error("\"tasks\" is empty")]
    NoTasks,
    /// A task whose rows do not fit the stack, at the task's place in the text (its `{`).
    #[error("{}{task}: {message}", place(*line, *column))]
    Task {
        /// Line of the task's object (0 when unknown).
        line: usize,
        /// Column of the task's object (0 when unknown).
        column: usize,
        /// `task K ("name")`.
        task: String,
        /// What was wrong.
        message: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StackFile {
    #[serde(deserialize_with = "joints")]
    n: usize,
    #[serde(deserialize_with = "tasks")]
    tasks: Vec<TaskFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskFile {
    #[serde(default)]
    name: Option<String>,
    #[serde(rename = "A")]
    a: Bounded<Bounded<f64, MAX_JOINTS>, MAX_ROWS>,
    b: Bounded<f64, MAX_ROWS>,
}

/// A list refused at its first entry past `MAX`, while it is parsed: a task of twenty million
/// empty rows takes no memory before it is refused.
struct Bounded<T, const MAX: usize>(Vec<T>);

impl<T, const MAX: usize> std::ops::Deref for Bounded<T, MAX> {
    type Target = Vec<T>;
    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<'de, T: Deserialize<'de>, const MAX: usize> Deserialize<'de> for Bounded<T, MAX> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct List<T, const MAX: usize>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>, const MAX: usize> Visitor<'de> for List<T, MAX> {
            type Value = Bounded<T, MAX>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "a list of at most {MAX} entries")
            }
            fn visit_seq<S: SeqAccess<'de>>(self, mut seq: S) -> Result<Self::Value, S::Error> {
                let mut list = Vec::new();
                while let Some(x) = seq.next_element::<T>()? {
                    if list.len() == MAX {
                        return Err(de::Error::custom(format!(
                            "a list of more than {MAX} entries, over the limit of {MAX}"
                        )));
                    }
                    list.push(x);
                }
                Ok(Bounded(list))
            }
        }
        d.deserialize_seq(List(std::marker::PhantomData))
    }
}

fn joints<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
    let n = u64::deserialize(d)?;
    if n > MAX_JOINTS as u64 {
        return Err(de::Error::custom(format!(
            "n = {n} joints, more than the limit of {MAX_JOINTS}"
        )));
    }
    Ok(n as usize)
}

/// The tasks, refused as soon as their rows together pass [`MAX_ROWS`].
fn tasks<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<TaskFile>, D::Error> {
    struct Tasks;
    impl<'de> Visitor<'de> for Tasks {
        type Value = Vec<TaskFile>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a list of tasks")
        }
        fn visit_seq<S: SeqAccess<'de>>(self, mut seq: S) -> Result<Self::Value, S::Error> {
            let mut tasks = Vec::new();
            let mut rows = 0usize;
            while let Some(task) = seq.next_element::<TaskFile>()? {
                rows += task.a.len();
                if rows > MAX_ROWS {
                    return Err(de::Error::custom(format!(
                        "task {} brings the stack to {rows} rows, more than the limit of {MAX_ROWS}",
                        tasks.len()
                    )));
                }
                tasks.push(task);
            }
            Ok(tasks)
        }
    }
    d.deserialize_seq(Tasks)
}

/// A stack file's tasks: the stack and each task's name.
pub struct StackJson {
    /// The tasks, highest priority first.
    pub stack: Stack,
    /// Each task's name, if the file gives one.
    pub names: Vec<Option<String>>,
}

impl StackJson {
    /// `task 3 ("name")`, or `task 3` for a task without a name.
    pub fn label(&self, k: usize) -> String {
        label(&self.names, k)
    }
}

/// `line L, column C: `, or nothing when the place is unknown (line 0).
fn place(line: usize, column: usize) -> String {
    if line > 0 {
        format!("line {line}, column {column}: ")
    } else {
        String::new()
    }
}

/// Where task `k`'s object starts in `text`, 1-based line and column (in characters); (0, 0)
/// when it cannot be found. Read again only for an error: the stack's own parse keeps no places.
fn task_place(text: &str, k: usize) -> (usize, usize) {
    #[derive(Deserialize)]
    struct Tasks<'a> {
        #[serde(borrow)]
        tasks: Vec<&'a serde_json::value::RawValue>,
    }
    let Ok(file) = serde_json::from_str::<Tasks>(text) else {
        return (0, 0);
    };
    let Some(offset) = file.tasks.get(k).and_then(|raw| {
        let at = (raw.get().as_ptr() as usize).checked_sub(text.as_ptr() as usize)?;
        (at <= text.len() && text.is_char_boundary(at)).then_some(at)
    }) else {
        return (0, 0);
    };
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

fn label(names: &[Option<String>], k: usize) -> String {
    match names.get(k).and_then(Option::as_deref) {
        Some(name) => format!("task {k} ({name:?})"),
        None => format!("task {k}"),
    }
}

/// Parses and checks a stack file's text.
pub fn parse_stack_json(text: &str) -> Result<StackJson, StackJsonError> {
    let parsed: StackFile = serde_json::from_str(text).map_err(|e| {
        let message = e.to_string();
        // serde_json appends " at line L column C"; the place goes first instead.
        let message = match message.rfind(" at line ") {
            Some(i) if e.line() > 0 => message[..i].to_string(),
            _ => message,
        };
        StackJsonError::Json {
            line: e.line(),
            column: e.column(),
            message,
        }
    })?;
    let n = parsed.n;
    if n == 0 {
        return Err(StackJsonError::ZeroJoints);
    }
    if parsed.tasks.is_empty() {
        return Err(StackJsonError::NoTasks);
    }
    let names: Vec<Option<String>> = parsed.tasks.iter().map(|t| t.name.clone()).collect();
    let m: usize = parsed.tasks.iter().map(|t| t.a.len()).sum();
    let mut stack = Stack::new(n, m, parsed.tasks.len());
    for (k, task) in parsed.tasks.iter().enumerate() {
        let at = |message: String| {
            let (line, column) = task_place(text, k);
            StackJsonError::Task {
                line,
                column,
                task: label(&names, k),
                message,
            }
        };
        if task.a.is_empty() {
            return Err(at("\"A\" has no rows".into()));
        }
        if task.b.len() != task.a.len() {
            return Err(at(format!(
                "\"A\" has {} rows but \"b\" has {} entries",
                task.a.len(),
                task.b.len()
            )));
        }
        for (row, values) in task.a.iter().enumerate() {
            if values.len() != n {
                return Err(at(format!(
                    "row {row} of \"A\" has {} entries, expected n = {n}",
                    values.len()
                )));
            }
        }
        let (mut a, mut b) = stack
            .push_rows(task.a.len())
            .map_err(|e| at(e.to_string()))?;
        for (row, values) in task.a.iter().enumerate() {
            for (col, &v) in values.iter().enumerate() {
                a[(row, col)] = v;
            }
        }
        b.copy_from_slice(&task.b);
    }
    Ok(StackJson { stack, names })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_over_the_limits_are_refused_where_they_are_written() {
        let e = parse_stack_json("{\"n\": 1000000000000000000, \"tasks\": []}")
            .err()
            .unwrap();
        assert!(
            matches!(&e, StackJsonError::Json { line: 1, message, .. } if message.contains("limit of 1024")),
            "{e}"
        );
        let row = format!("[{}]", ["0.5"; 7].join(","));
        let rows = vec![row.as_str(); MAX_ROWS + 1].join(",");
        let text = format!(
            "{{\"n\": 7,\n \"tasks\": [{{\"A\": [{rows}], \"b\": [{}]}}]}}",
            vec!["0"; MAX_ROWS + 1].join(",")
        );
        let e = parse_stack_json(&text).err().unwrap();
        assert!(
            matches!(&e, StackJsonError::Json { line: 2, message, .. } if message.contains("more than 1024 entries")),
            "{e}"
        );
        // Two tasks under the limit each, over it together.
        let rows = vec![row.as_str(); 600].join(",");
        let b = vec!["0"; 600].join(",");
        let task = format!("{{\"A\": [{rows}], \"b\": [{b}]}}");
        let text = format!("{{\"n\": 7,\n \"tasks\": [{task},\n{task}]}}");
        let e = parse_stack_json(&text).err().unwrap();
        assert!(
            matches!(&e, StackJsonError::Json { line: 3, message, .. } if message.contains("1200 rows")),
            "{e}"
        );
    }

    /// A task of many empty rows, or a row of many entries, is refused at the first entry
    /// past the limit while it is parsed (twenty million empty rows used to be read whole
    /// first: 557 MB and 5 s), where that entry is.
    #[test]
    fn a_list_past_its_limit_is_refused_while_it_is_read() {
        let rows = vec!["[]"; 20_000].join(",\n");
        let text = format!("{{\"n\": 7, \"tasks\": [{{\"A\": [\n{rows}], \"b\": []}}]}}");
        let e = parse_stack_json(&text).err().unwrap();
        assert!(
            // Row k is on line k + 1: the parser stops just after the 1,025th.
            matches!(&e, StackJsonError::Json { line: 1026..=1027, message, .. } if message.contains("more than 1024 entries")),
            "{e}"
        );
        let row = vec!["1"; MAX_JOINTS + 5].join(",");
        let text = format!("{{\"n\": 7, \"tasks\": [{{\"A\": [[{row}]], \"b\": [0]}}]}}");
        let e = parse_stack_json(&text).err().unwrap();
        assert!(
            matches!(&e, StackJsonError::Json { message, .. } if message.contains("more than 1024 entries")),
            "{e}"
        );
    }

    #[test]
    fn a_valid_file_gives_its_stack() {
        let s = parse_stack_json(
            r#"{"n": 2, "tasks": [{"name": "x", "A": [[1, 0]], "b": [1]}, {"A": [[0, 1]], "b": [2]}]}"#,
        )
        .unwrap();
        assert_eq!((s.stack.n(), s.stack.rows(), s.stack.len()), (2, 2, 2));
        assert_eq!(
            (s.label(0).as_str(), s.label(1).as_str()),
            ("task 0 (\"x\")", "task 1")
        );
    }
}
