//! Loads from a file (`sediment solve --loads FILE`, docs/SCENES.md): the
//! forces (and torques) on the fluid of every sphere, in place of weights
//! and contacts, so that any operator can be checked on arbitrary loads.
//! The file is CSV with the header `id,fx,fy,fz` or `id,fx,fy,fz,tx,ty,tz`
//! and one row per sphere, every id once, in any order.

use crate::scene::SceneError;
use std::path::Path;

/// Forces (3N) and, when the file has them, torques (3N), by sphere id.
#[derive(Clone, Debug, PartialEq)]
pub struct Loads {
    /// Forces on the fluid, `[F_0, F_1, …]`.
    pub forces: Vec<f64>,
    /// Torques on the fluid, when the file has the columns `tx,ty,tz`.
    pub torques: Option<Vec<f64>>,
}

impl Loads {
    /// The generalised load of `3N` entries (forces) or `6N` (forces, then
    /// torques, zero where the file has none).
    pub fn generalised(&self, rotation: bool) -> Vec<f64> {
        let mut v = self.forces.clone();
        if rotation {
            match &self.torques {
                Some(t) => v.extend(t),
                None => v.resize(2 * self.forces.len(), 0.0),
            }
        }
        v
    }
}

/// Reads the loads of `n` spheres from `path`; an error names the file, its
/// line and column, and the column's name.
pub fn read_loads(path: &Path, n: usize) -> Result<Loads, SceneError> {
    let error = |line: usize, column: usize, key: &str, message: String| SceneError {
        path: path.to_path_buf(),
        position: Some((line, column)),
        key: Some(key.to_owned()),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| SceneError {
        path: path.to_path_buf(),
        position: None,
        key: None,
        message: format!("cannot read the loads file: {e}"),
    })?;
    let mut lines = text.lines().enumerate().map(|(k, l)| (k + 1, l));
    let header = lines.next().map(|(_, h)| h.trim()).unwrap_or("");
    let torques = match header {
        "id,fx,fy,fz" => false,
        "id,fx,fy,fz,tx,ty,tz" => true,
        other => {
            return Err(error(
                1,
                1,
                "header",
                format!("expected `id,fx,fy,fz` or `id,fx,fy,fz,tx,ty,tz`, found `{other}`"),
            ));
        }
    };
    let names: Vec<&str> = header.split(',').collect();
    let mut forces = vec![0.0; 3 * n];
    let mut moments = vec![0.0; if torques { 3 * n } else { 0 }];
    let mut seen = vec![false; n];
    for (line, row) in lines {
        if row.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = row.split(',').collect();
        if fields.len() != names.len() {
            return Err(error(
                line,
                1,
                "row",
                format!("{} values, the header names {}", fields.len(), names.len()),
            ));
        }
        let mut column = 1;
        let mut values = Vec::with_capacity(fields.len());
        for (name, field) in names.iter().zip(&fields) {
            let v: f64 = field.trim().parse().map_err(|_| {
                error(
                    line,
                    column,
                    name,
                    format!("expected a number, found `{}`", field.trim()),
                )
            })?;
            if !v.is_finite() {
                return Err(error(
                    line,
                    column,
                    name,
                    format!("expected a finite number, found {v}"),
                ));
            }
            values.push(v);
            column += field.chars().count() + 1;
        }
        let id = values[0];
        if !(id >= 0.0 && id.fract() == 0.0 && (id as usize) < n) {
            return Err(error(
                line,
                1,
                "id",
                format!(
                    "expected a sphere id from 0 to {}, found {id}",
                    n.saturating_sub(1)
                ),
            ));
        }
        let k = id as usize;
        if std::mem::replace(&mut seen[k], true) {
            return Err(error(line, 1, "id", format!("sphere {k} appears twice")));
        }
        forces[3 * k..3 * k + 3].copy_from_slice(&values[1..4]);
        if torques {
            moments[3 * k..3 * k + 3].copy_from_slice(&values[4..7]);
        }
    }
    if let Some(k) = seen.iter().position(|s| !s) {
        return Err(SceneError {
            path: path.to_path_buf(),
            position: None,
            key: Some("id".into()),
            message: format!("sphere {k} has no row: every one of the {n} spheres needs one"),
        });
    }
    Ok(Loads {
        forces,
        torques: torques.then_some(moments),
    })
}
