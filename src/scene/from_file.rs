//! `[[from_file]]`: spheres read from a CSV file (docs/SCENES.md,
//! `[[from_file]]`), so that a measured or generated configuration can be
//! simulated. The file has a header row naming its columns — `x,y,z`
//! required; `radius`, `density_ratio`, `vx,vy,vz` and `wx,wy,wz` optional,
//! in any order — and one sphere per row. Every value is checked as the same
//! key of an inline `[[particle]]` is, and an error names the CSV file, its
//! line and column, and the key.

use super::error::SceneError;
use std::path::{Path, PathBuf};

/// One sphere of a row.
pub struct Row {
    /// 1-based line of the row in the file.
    pub line: usize,
    pub centre: [f64; 3],
    pub radius: f64,
    pub density_ratio: f64,
    pub velocity: [f64; 3],
    pub angular_velocity: [f64; 3],
}

/// The longest row considered, for the bound on how much of a file is read.
const MAX_ROW_BYTES: u64 = 1024;

/// The columns a file may have.
const COLUMNS: [&str; 12] = [
    "x",
    "y",
    "z",
    "radius",
    "density_ratio",
    "vx",
    "vy",
    "vz",
    "wx",
    "wy",
    "wz",
    "id",
];

/// Reads the spheres of `path` (already resolved against the scene's
/// directory); `key` is the table's key (`from_file[0]`) for errors,
/// `density_ratio` the default of a file without that column, and
/// `max_rows` the most rows the scene has room for.
pub fn read(
    path: &Path,
    key: &str,
    density_ratio: f64,
    max_rows: u64,
) -> Result<Vec<Row>, SceneError> {
    let error = |line: usize, column: usize, what: &str, message: String| SceneError {
        path: path.to_path_buf(),
        position: Some((line, column)),
        key: Some(format!("{key}.{what}")),
        message,
    };
    let unreadable = |message: String| SceneError {
        path: path.to_path_buf(),
        position: None,
        key: Some(format!("{key}.path")),
        message,
    };
    // A row is at least six bytes ("0,0,0\n"): a file longer than the rows
    // there is room for, times a generous row length, is refused unread.
    let limit = max_rows.saturating_mul(MAX_ROW_BYTES);
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(
        &mut std::io::Read::take(
            std::fs::File::open(path)
                .map_err(|e| unreadable(format!("cannot read the sphere file: {e}")))?,
            limit.saturating_add(1),
        ),
        &mut bytes,
    )
    .map_err(|e| unreadable(format!("cannot read the sphere file: {e}")))?;
    if bytes.len() as u64 > limit {
        return Err(unreadable(format!(
            "the file is longer than {limit} bytes, more than the {max_rows} spheres the scene \
             has room for"
        )));
    }
    let text = String::from_utf8(bytes)
        .map_err(|e| unreadable(format!("the sphere file is not UTF-8 text: {e}")))?;
    let mut lines = text.lines().enumerate().map(|(k, l)| (k + 1, l));
    let Some((_, header)) = lines.next() else {
        return Err(error(
            1,
            1,
            "path",
            "the file is empty: expected a header row `x,y,z[,radius,…]`".into(),
        ));
    };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let mut column_of = [None; COLUMNS.len()];
    let mut at = 1;
    for (c, name) in names.iter().enumerate() {
        match COLUMNS.iter().position(|known| known == name) {
            Some(k) if column_of[k].is_some() => {
                return Err(error(1, at, name, format!("column `{name}` appears twice")));
            }
            Some(k) => column_of[k] = Some(c),
            None => {
                return Err(error(
                    1,
                    at,
                    name,
                    format!(
                        "unknown column `{name}`; the columns are {}",
                        COLUMNS.join(", ")
                    ),
                ));
            }
        }
        at += name.chars().count() + 1;
    }
    for required in ["x", "y", "z"] {
        let k = COLUMNS
            .iter()
            .position(|c| *c == required)
            .expect("a known column");
        if column_of[k].is_none() {
            return Err(error(
                1,
                1,
                required,
                format!("the header has no `{required}` column"),
            ));
        }
    }
    let mut rows = Vec::new();
    for (line, text) in lines {
        if text.trim().is_empty() {
            continue;
        }
        if rows.len() as u64 >= max_rows {
            return Err(error(
                line,
                1,
                "path",
                format!("more rows than the {max_rows} spheres the scene has room for"),
            ));
        }
        let fields: Vec<&str> = text.split(',').collect();
        if fields.len() != names.len() {
            return Err(error(
                line,
                1,
                "path",
                format!(
                    "{} values in a row, the header names {}",
                    fields.len(),
                    names.len()
                ),
            ));
        }
        let starts: Vec<usize> = fields
            .iter()
            .scan(1, |start, f| {
                let s = *start;
                *start += f.chars().count() + 1;
                Some(s)
            })
            .collect();
        let value = |name: &str, default: f64| -> Result<f64, SceneError> {
            let k = COLUMNS
                .iter()
                .position(|c| *c == name)
                .expect("a known column");
            let Some(c) = column_of[k] else {
                return Ok(default);
            };
            let raw = fields[c].trim();
            let v: f64 = raw.parse().map_err(|_| {
                error(
                    line,
                    starts[c],
                    name,
                    format!("expected a number, found `{raw}`"),
                )
            })?;
            if !v.is_finite() {
                return Err(error(
                    line,
                    starts[c],
                    name,
                    format!("expected a finite number, found {v}"),
                ));
            }
            let positive = matches!(name, "radius" | "density_ratio");
            if positive && v <= 0.0 {
                return Err(error(
                    line,
                    starts[c],
                    name,
                    format!("expected a number > 0, found {v}"),
                ));
            }
            Ok(v)
        };
        let triple = |names: [&str; 3]| -> Result<[f64; 3], SceneError> {
            Ok([
                value(names[0], 0.0)?,
                value(names[1], 0.0)?,
                value(names[2], 0.0)?,
            ])
        };
        rows.push(Row {
            line,
            centre: triple(["x", "y", "z"])?,
            radius: value("radius", 1.0)?,
            density_ratio: value("density_ratio", density_ratio)?,
            velocity: triple(["vx", "vy", "vz"])?,
            angular_velocity: triple(["wx", "wy", "wz"])?,
        });
    }
    if rows.is_empty() {
        return Err(error(
            2,
            1,
            "path",
            "the file has a header but no spheres".into(),
        ));
    }
    Ok(rows)
}

/// `relative` against the directory of the scene file `scene`.
pub fn resolve(scene: &Path, relative: &str) -> PathBuf {
    let dir = scene.parent().unwrap_or_else(|| Path::new(""));
    dir.join(relative)
}
