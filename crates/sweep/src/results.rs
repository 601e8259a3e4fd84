//! One row per run: `results.parquet` (every figure that depends only on the inputs, so two
//! runs of a sweep give the same bytes) and `timing.csv` (wall-clock figures, which do not).

use parquet::basic::{Compression, Encoding};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterVersion};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::RowAccessor;
use parquet::schema::parser::parse_message_type;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
/// Why `results.parquet` or `timing.csv` could not be written or read.
pub enum ResultsError {
    #[error("{path}: {source}")]
    /// The file could not be read or written.
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    /// The Parquet library rejected the file.
    Parquet {
        /// The file.
        path: PathBuf,
        /// The underlying Parquet error.
        source: parquet::errors::ParquetError,
    },
    #[error("{path}: column {column}: {message}")]
    /// A column is missing or has an unexpected type.
    Column {
        /// The file.
        path: PathBuf,
        /// The column (or line of `timing.csv`), empty when no single column is at fault.
        column: String,
        /// What was expected.
        message: String,
    },
}

/// A value of one cell.
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    /// A 64-bit integer.
    Int(i64),
    /// A 64-bit float.
    Float(f64),
    /// A boolean.
    Bool(bool),
    /// A UTF-8 string.
    Text(String),
}

/// One run: scene `index` under one setting.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Index of the scene.
    pub index: i64,
    /// Position of the setting in the grid (rows are sorted by index, then this).
    pub setting_index: i64,
    /// Label of the setting (e.g. `always-tpm`).
    pub setting: String,
    /// Task-priority policy the setting ran (e.g. `always-tpm`).
    pub policy: String,
    /// Solver the setting ran.
    pub solver: String,
    /// Shape of the end-effector path: `linear` or `circle`.
    pub path: String,
    /// Number of obstacles in the scene.
    pub obstacles: i64,
    /// How many of those obstacles move.
    pub moving_obstacles: i64,
    /// Draws of this scene thrown away: obstacle on the arm at t = 0; path out of reach.
    pub redraws_intersecting: i64,
    /// Draws of this scene thrown away because the path was out of reach.
    pub redraws_unreachable: i64,
    /// `ok`, or the error that ended the run.
    pub status: String,
    /// No contact and no error.
    pub collision_free: bool,
    /// Arm-obstacle contacts (with `--physics none`, ticks with a watched point inside an obstacle).
    pub contacts: i64,
    /// Smallest signed distance of any watched point to any obstacle, m (NaN without one).
    pub min_distance: f64,
    /// Smallest signed distance of the end-effector to any obstacle, m (NaN without one).
    pub min_distance_ee: f64,
    /// Time the smallest distance was below D (critical) and below d (dangerous), s.
    pub time_below_critical: f64,
    /// Time the smallest distance was below d (dangerous), s.
    pub time_below_dangerous: f64,
    /// Largest end-effector task error over the run, m.
    pub ee_error_max: f64,
    /// RMS end-effector task error over the run, m.
    pub ee_error_rms: f64,
    /// End-effector task error at the last tick, m.
    pub ee_error_final: f64,
    /// Largest elevation task error over the run, rad (NaN without the task).
    pub elevation_error_max: f64,
    /// RMS elevation task error over the run, rad (NaN without the task).
    pub elevation_error_rms: f64,
    /// Elevation task error at the last tick, rad (NaN without the task).
    pub elevation_error_final: f64,
    /// Ticks at which the stack order changed.
    pub reorderings: i64,
    /// max_j max_t |q_dot_cmd_j|, rad/s, and the largest ratio to the joint's limit.
    pub peak_joint_rate: f64,
    /// Largest ratio of a commanded joint rate to that joint's velocity limit.
    pub peak_joint_rate_ratio: f64,
    /// max_j max_t |q_dot_cmd_j(t) - q_dot_cmd_j(t - T)| / T, rad/s².
    pub peak_joint_acceleration: f64,
    /// Smallest factor the velocity limits scaled the command by.
    pub min_velocity_scale: f64,
    /// Ticks at which the velocity limits scaled the command down.
    pub velocity_limited_ticks: i64,
    /// Ticks at which a joint was held back from its position limit.
    pub position_limited_ticks: i64,
    /// max_j max_t |q_ref_j - q_j|: how far the physics arm fell behind its integrated
    /// command, rad (NaN with `physics = "none"`).
    pub physics_lag_max: f64,
    /// Controller ticks run.
    pub ticks: i64,
    /// Simulated time reached, s.
    pub simulated_time: f64,
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Int,
    Float,
    Bool,
    Text,
}

macro_rules! columns {
    ($($name:ident: $kind:ident),* $(,)?) => {
        /// Column names and types, in file order.
        const COLUMNS: &[(&str, Kind)] = &[$((stringify!($name), Kind::$kind)),*];

        impl Row {
            fn cells(&self) -> Vec<Cell> {
                vec![$(columns!(@cell self.$name, $kind)),*]
            }

            fn from_cells(cells: Vec<Cell>) -> Option<Row> {
                let mut it = cells.into_iter();
                Some(Row { $($name: columns!(@get it, $kind)),* })
            }
        }
    };
    (@cell $e:expr, Int) => { Cell::Int($e) };
    (@cell $e:expr, Float) => { Cell::Float($e) };
    (@cell $e:expr, Bool) => { Cell::Bool($e) };
    (@cell $e:expr, Text) => { Cell::Text($e.clone()) };
    (@get $it:ident, Int) => { match $it.next()? { Cell::Int(v) => v, _ => return None } };
    (@get $it:ident, Float) => { match $it.next()? { Cell::Float(v) => v, _ => return None } };
    (@get $it:ident, Bool) => { match $it.next()? { Cell::Bool(v) => v, _ => return None } };
    (@get $it:ident, Text) => { match $it.next()? { Cell::Text(v) => v, _ => return None } };
}

columns! {
    index: Int,
    setting_index: Int,
    setting: Text,
    policy: Text,
    solver: Text,
    path: Text,
    obstacles: Int,
    moving_obstacles: Int,
    redraws_intersecting: Int,
    redraws_unreachable: Int,
    status: Text,
    collision_free: Bool,
    contacts: Int,
    min_distance: Float,
    min_distance_ee: Float,
    time_below_critical: Float,
    time_below_dangerous: Float,
    ee_error_max: Float,
    ee_error_rms: Float,
    ee_error_final: Float,
    elevation_error_max: Float,
    elevation_error_rms: Float,
    elevation_error_final: Float,
    reorderings: Int,
    peak_joint_rate: Float,
    peak_joint_rate_ratio: Float,
    peak_joint_acceleration: Float,
    min_velocity_scale: Float,
    velocity_limited_ticks: Int,
    position_limited_ticks: Int,
    physics_lag_max: Float,
    ticks: Int,
    simulated_time: Float,
}

/// The names of the columns of `results.parquet`, in order.
pub fn column_names() -> Vec<&'static str> {
    COLUMNS.iter().map(|c| c.0).collect()
}

fn schema() -> String {
    let mut s = String::from("message sweep_run {\n");
    for (name, kind) in COLUMNS {
        let t = match kind {
            Kind::Int => "INT64",
            Kind::Float => "DOUBLE",
            Kind::Bool => "BOOLEAN",
            Kind::Text => "BINARY",
        };
        let annotation = if *kind == Kind::Text { " (UTF8)" } else { "" };
        s.push_str(&format!("  REQUIRED {t} {name}{annotation};\n"));
    }
    s.push('}');
    s
}

/// Writes the rows (already in order) as one row group. No statistics, no compression and a
/// fixed `created_by`: the bytes depend on the rows alone.
pub fn write_parquet(path: &Path, rows: &[Row]) -> Result<(), ResultsError> {
    let pq = |source| ResultsError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let schema = Arc::new(parse_message_type(&schema()).map_err(pq)?);
    let props = Arc::new(
        WriterProperties::builder()
            .set_writer_version(WriterVersion::PARQUET_1_0)
            .set_compression(Compression::UNCOMPRESSED)
            .set_dictionary_enabled(false)
            .set_encoding(Encoding::PLAIN)
            .set_statistics_enabled(EnabledStatistics::None)
            .set_created_by(format!("tpm sweep {}", env!("CARGO_PKG_VERSION")))
            .build(),
    );
    let mut buffer = Vec::new();
    let mut writer = SerializedFileWriter::new(&mut buffer, schema, props).map_err(pq)?;
    let mut group = writer.next_row_group().map_err(pq)?;
    let cells: Vec<Vec<Cell>> = rows.iter().map(Row::cells).collect();
    let mut c = 0;
    while let Some(mut column) = group.next_column().map_err(pq)? {
        let values = cells.iter().map(|r| &r[c]);
        match COLUMNS[c].1 {
            Kind::Int => {
                let v: Vec<i64> = values
                    .map(|x| if let Cell::Int(i) = x { *i } else { 0 })
                    .collect();
                column.typed::<Int64Type>().write_batch(&v, None, None)
            }
            Kind::Float => {
                let v: Vec<f64> = values
                    .map(|x| if let Cell::Float(f) = x { *f } else { 0.0 })
                    .collect();
                column.typed::<DoubleType>().write_batch(&v, None, None)
            }
            Kind::Bool => {
                let v: Vec<bool> = values.map(|x| matches!(x, Cell::Bool(true))).collect();
                column.typed::<BoolType>().write_batch(&v, None, None)
            }
            Kind::Text => {
                let v: Vec<ByteArray> = values
                    .map(|x| match x {
                        Cell::Text(s) => ByteArray::from(s.as_str()),
                        _ => ByteArray::from(""),
                    })
                    .collect();
                column.typed::<ByteArrayType>().write_batch(&v, None, None)
            }
        }
        .map_err(pq)?;
        column.close().map_err(pq)?;
        c += 1;
    }
    group.close().map_err(pq)?;
    writer.close().map_err(pq)?;
    write_file(path, &buffer)
}

/// Reads a `results.parquet` written by [`write_parquet`].
pub fn read_parquet(path: &Path) -> Result<Vec<Row>, ResultsError> {
    let pq = |source| ResultsError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(|source| ResultsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let reader = SerializedFileReader::new(file).map_err(pq)?;
    let fields = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .to_vec();
    let names: Vec<&str> = fields.iter().map(|c| c.name()).collect();
    if names != column_names() {
        return Err(ResultsError::Column {
            path: path.to_path_buf(),
            column: names.join(","),
            message: "not the columns of a tpm sweep's results".into(),
        });
    }
    let mut rows = Vec::new();
    for row in reader.get_row_iter(None).map_err(pq)? {
        let row = row.map_err(pq)?;
        let mut cells = Vec::with_capacity(COLUMNS.len());
        for (i, (name, kind)) in COLUMNS.iter().enumerate() {
            let cell = match kind {
                Kind::Int => row.get_long(i).map(Cell::Int),
                Kind::Float => row.get_double(i).map(Cell::Float),
                Kind::Bool => row.get_bool(i).map(Cell::Bool),
                Kind::Text => row.get_string(i).map(|s| Cell::Text(s.clone())),
            }
            .map_err(|e| ResultsError::Column {
                path: path.to_path_buf(),
                column: name.to_string(),
                message: e.to_string(),
            })?;
            cells.push(cell);
        }
        rows.push(Row::from_cells(cells).ok_or_else(|| ResultsError::Column {
            path: path.to_path_buf(),
            column: String::new(),
            message: "a row does not have the expected types".into(),
        })?);
    }
    Ok(rows)
}

/// Wall-clock figures of one run (`timing.csv`): they differ from one run of a sweep to the
/// next, so they stay out of `results.parquet`.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    /// Index of the scene.
    pub index: i64,
    /// Label of the setting.
    pub setting: String,
    /// The whole run: preparing the scene, simulating, closing the log, s.
    pub wall_time: f64,
    /// Median controller step, µs.
    pub controller_step_median_us: f64,
}

/// First line of `timing.csv`: its column names.
pub const TIMING_HEADER: &str = "index,setting,wall_time_s,controller_step_median_us";

/// Writes `timing.csv`, header first, one line per run.
pub fn write_timing(path: &Path, timings: &[Timing]) -> Result<(), ResultsError> {
    let mut s = format!("{TIMING_HEADER}\n");
    for t in timings {
        s.push_str(&format!(
            "{},{},{:.6},{:.3}\n",
            t.index, t.setting, t.wall_time, t.controller_step_median_us
        ));
    }
    write_file(path, s.as_bytes())
}

/// Reads `timing.csv` as written by `write_timing`.
pub fn read_timing(path: &Path) -> Result<Vec<Timing>, ResultsError> {
    let text = std::fs::read_to_string(path).map_err(|source| ResultsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |line: usize| ResultsError::Column {
        path: path.to_path_buf(),
        column: format!("line {line}"),
        message: format!("expected {TIMING_HEADER}"),
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let [index, setting, wall, step] = f[..] else {
            return Err(bad(i + 1));
        };
        out.push(Timing {
            index: index.parse().map_err(|_| bad(i + 1))?,
            setting: setting.to_string(),
            wall_time: wall.parse().map_err(|_| bad(i + 1))?,
            controller_step_median_us: step.parse().map_err(|_| bad(i + 1))?,
        });
    }
    Ok(out)
}

/// Writes through a `.part` file and a rename, so a reader never sees half a file.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ResultsError> {
    let part = path.with_extension(format!(
        "{}.part",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    let io = |source| ResultsError::Io {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&part, bytes).map_err(io)?;
    std::fs::rename(&part, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(index: i64) -> Row {
        Row {
            index,
            setting_index: 1,
            setting: "always-ss".into(),
            policy: "always".into(),
            solver: "ss".into(),
            path: "circle".into(),
            obstacles: 3,
            moving_obstacles: 1,
            redraws_intersecting: 2,
            redraws_unreachable: 0,
            status: "ok".into(),
            collision_free: index % 2 == 0,
            contacts: index % 2,
            min_distance: f64::NAN,
            min_distance_ee: 0.125,
            time_below_critical: 0.0,
            time_below_dangerous: 1.5,
            ee_error_max: 1e-3,
            ee_error_rms: 2e-4,
            ee_error_final: 1e-5,
            elevation_error_max: 0.1,
            elevation_error_rms: 0.01,
            elevation_error_final: 0.0,
            reorderings: 4,
            peak_joint_rate: 1.2,
            peak_joint_rate_ratio: 0.6,
            peak_joint_acceleration: 30.0,
            min_velocity_scale: 1.0,
            velocity_limited_ticks: 0,
            position_limited_ticks: 7,
            physics_lag_max: 2.5e-4,
            ticks: 9000,
            simulated_time: 9.0,
        }
    }

    #[test]
    fn rows_survive_a_round_trip() {
        let dir = std::env::temp_dir().join(format!("tpm-sweep-rt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.parquet");
        let rows = vec![row(0), row(1)];
        write_parquet(&path, &rows).unwrap();
        let back = read_parquet(&path).unwrap();
        assert_eq!(back.len(), 2);
        assert!(back[0].min_distance.is_nan());
        let fix = |mut r: Row| {
            r.min_distance = 0.0;
            r
        };
        assert_eq!(
            back.into_iter().map(fix).collect::<Vec<_>>(),
            rows.into_iter().map(fix).collect::<Vec<_>>()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
