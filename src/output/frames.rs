//! The frames of a run, written as they come: the trajectory CSV of
//! docs/SCENES.md (always), and on request extended XYZ (one file, for OVITO)
//! and legacy VTK polydata (a file per frame, for ParaView). Appended files
//! receive every frame in one unbuffered write, so a stopped run keeps every
//! finished frame, and can be cut back to a checkpoint's length on resume.

use crate::dynamics::simulation::Frame;
use crate::error::Error;
use crate::particles::Particles;
use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Header of `DIR/trajectory.csv` (docs/SCENES.md; fixed).
pub const TRAJECTORY_HEADER: &str = "t,id,x,y,z,vx,vy,vz,wx,wy,wz";

/// The optional frame formats of `sediment run --format`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameFormat {
    /// `DIR/trajectory.xyz`, extended XYZ (OVITO, ASE).
    Xyz,
    /// `DIR/vtk/frame_NNNNNN.vtk`, legacy VTK polydata (ParaView).
    Vtk,
}

/// A file that frames are appended to, with its length after the last
/// complete frame. Each frame goes to the file in one `write` of its whole
/// text, so a process killed between frames leaves only whole frames.
pub struct AppendFile {
    path: PathBuf,
    out: File,
    length: u64,
}

impl AppendFile {
    /// Creates (or empties) `path` and writes `header`.
    pub fn create(path: &Path, header: &str) -> Result<Self, Error> {
        let file = File::create(path).map_err(Error::io(path))?;
        let mut f = Self {
            path: path.to_path_buf(),
            out: file,
            length: 0,
        };
        if !header.is_empty() {
            f.append(|out| writeln!(out, "{header}"))?;
        }
        Ok(f)
    }

    /// Reopens `path`, cut back to `length` bytes (what a checkpoint saw).
    pub fn reopen(path: &Path, length: u64) -> Result<Self, Error> {
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(Error::io(path))?;
        let actual = file.metadata().map_err(Error::io(path))?.len();
        let refuse = |why: String| Error::Resume {
            path: path.to_path_buf(),
            why: format!("{why}: the file was changed since; start the run again with --force"),
        };
        if actual < length {
            return Err(refuse(format!(
                "holds {actual} bytes but the checkpoint expects at least {length}"
            )));
        }
        // A frame ends with a line end: a length that cuts a line would
        // leave a torn row under the resumed frames.
        if length > 0 {
            let mut last = [0u8];
            file.seek(SeekFrom::Start(length - 1))
                .and_then(|_| std::io::Read::read_exact(&mut file, &mut last))
                .map_err(Error::io(path))?;
            if last[0] != b'\n' {
                return Err(refuse(format!(
                    "the checkpoint's length {length} does not fall on the end of a line"
                )));
            }
        }
        file.set_len(length).map_err(Error::io(path))?;
        file.seek(SeekFrom::End(0)).map_err(Error::io(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            out: file,
            length,
        })
    }

    /// Length after the last complete frame, bytes.
    pub fn len(&self) -> u64 {
        self.length
    }

    /// Whether nothing has been written.
    pub fn is_empty(&self) -> bool {
        self.length == 0
    }

    /// Forces every frame written so far to the disk, so that a checkpoint
    /// naming this length never outlives the bytes it counts.
    pub fn sync(&self) -> Result<(), Error> {
        self.out.sync_data().map_err(Error::io(&self.path))
    }

    /// Writes what `write` produces in one write and counts it. A write that
    /// fails part-way (a full disk, a file size limit) is cut back to the
    /// last whole frame before the error is returned, so the file never
    /// holds a torn row.
    pub(crate) fn append(
        &mut self,
        write: impl FnOnce(&mut Vec<u8>) -> std::io::Result<()>,
    ) -> Result<(), Error> {
        let mut bytes = Vec::new();
        write(&mut bytes).expect("writing to memory cannot fail");
        if let Err(e) = self.out.write_all(&bytes) {
            let _ = self.out.set_len(self.length);
            let _ = self.out.seek(SeekFrom::Start(self.length));
            return Err(Error::io(&self.path)(e));
        }
        self.length += bytes.len() as u64;
        Ok(())
    }
}

/// One row per sphere: `t,id,x,y,z,vx,vy,vz,wx,wy,wz`, shortest round-trip
/// numbers.
pub fn write_csv_frame(file: &mut AppendFile, frame: &Frame) -> Result<(), Error> {
    file.append(|out| {
        for k in 0..frame.x.len() / 3 {
            write!(out, "{:?},{k}", frame.t)?;
            for v in [frame.x, frame.v, frame.w] {
                write!(out, ",{:?},{:?},{:?}", v[3 * k], v[3 * k + 1], v[3 * k + 2])?;
            }
            writeln!(out)?;
        }
        Ok(())
    })
}

/// One extended-XYZ frame: the count, a comment line declaring the columns
/// (`Properties=…`, with the sphere's `id`, which OVITO tracks particles
/// by) and the time, then a line per sphere.
pub fn write_xyz_frame(file: &mut AppendFile, frame: &Frame, radius: &[f64]) -> Result<(), Error> {
    file.append(|out| {
        writeln!(out, "{}", radius.len())?;
        writeln!(
            out,
            "Properties=species:S:1:id:I:1:pos:R:3:radius:R:1:velocity:R:3:angular_velocity:R:3 \
             Time={:?} pbc=\"F F F\"",
            frame.t
        )?;
        for (k, a) in radius.iter().enumerate() {
            write!(out, "S {k}")?;
            for (v, with_radius) in [(frame.x, true), (frame.v, false), (frame.w, false)] {
                write!(out, " {:?} {:?} {:?}", v[3 * k], v[3 * k + 1], v[3 * k + 2])?;
                if with_radius {
                    write!(out, " {a:?}")?;
                }
            }
            writeln!(out)?;
        }
        Ok(())
    })
}

/// The VTK frames of a run, `DIR/vtk/frame_NNNNNN.vtk`, with their index
/// `DIR/vtk/frames.vtk.series` (ParaView's file-series JSON: every frame's
/// file and physical time), rewritten atomically after every frame so that
/// ParaView plays the run with its own clock.
pub struct VtkSeries {
    dir: PathBuf,
    /// `(file name, time)` of every frame written.
    entries: Vec<(String, f64)>,
}

/// The series index's file name inside `DIR/vtk`.
pub const VTK_SERIES: &str = "frames.vtk.series";

/// The floor's file name inside `DIR/vtk`, written beside the frames of a
/// run above a floor.
pub const VTK_FLOOR: &str = "floor.vtk";

impl VtkSeries {
    /// Opens the series of the run in `run_dir`, keeping the entries of its
    /// first `frames` frames (those a resumed run has already written; 0
    /// for a new run).
    pub fn create(run_dir: &Path, frames: u64) -> Result<Self, Error> {
        let dir = run_dir.join("vtk");
        std::fs::create_dir_all(&dir).map_err(Error::io(&dir))?;
        let mut entries = Vec::new();
        if frames > 0 {
            let path = dir.join(VTK_SERIES);
            let text = std::fs::read_to_string(&path).map_err(Error::io(&path))?;
            let series: serde_json::Value =
                serde_json::from_str(&text).map_err(|e| Error::Resume {
                    path: path.clone(),
                    why: format!("not a VTK series index ({e})"),
                })?;
            for file in series["files"].as_array().into_iter().flatten() {
                if let (Some(name), Some(time)) = (file["name"].as_str(), file["time"].as_f64()) {
                    entries.push((name.to_owned(), time));
                }
            }
            if (entries.len() as u64) < frames {
                return Err(Error::Resume {
                    path,
                    why: format!(
                        "lists {} frames but the checkpoint has written {frames}: start the run \
                         again without --resume",
                        entries.len()
                    ),
                });
            }
            entries.truncate(frames as usize);
        }
        Ok(Self { dir, entries })
    }

    /// Removes the VTK frames and index of a run in `run_dir` (a run being
    /// replaced), leaving any other file there alone.
    pub fn remove(run_dir: &Path) -> Result<(), Error> {
        let dir = run_dir.join("vtk");
        let Ok(entries) = std::fs::read_dir(&dir) else {
            return Ok(());
        };
        for entry in entries.flatten() {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            let ours = name == VTK_SERIES
                || name == VTK_FLOOR
                || (name.starts_with("frame_") && name.ends_with(".vtk"));
            if ours {
                std::fs::remove_file(entry.path()).map_err(Error::io(&entry.path()))?;
            }
        }
        Ok(())
    }

    /// Writes the floor of `particles`, if they have one, as a square
    /// `DIR/vtk/floor.vtk` (one quad at the floor's height) under the
    /// spheres: centred below their centroid, wide enough for a cloud
    /// spreading to several times its horizontal extent.
    pub fn write_floor(&self, particles: &Particles) -> Result<(), Error> {
        let Some(z) = particles.domain.floor() else {
            return Ok(());
        };
        let n = particles.len().max(1) as f64;
        let cx = particles.x.iter().sum::<f64>() / n;
        let cy = particles.y.iter().sum::<f64>() / n;
        let extent = (0..particles.len())
            .map(|k| (particles.x[k] - cx).abs().max((particles.y[k] - cy).abs()))
            .fold(0.0, f64::max);
        let half = 3.0 * extent + 10.0 * particles.max_radius();
        let path = self.dir.join(VTK_FLOOR);
        let mut text = format!(
            "# vtk DataFile Version 3.0\nsediment floor at z = {z:?}\nASCII\nDATASET POLYDATA\n\
             POINTS 4 double\n"
        );
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            text += &format!("{:?} {:?} {z:?}\n", cx + sx * half, cy + sy * half);
        }
        text += "POLYGONS 1 5\n4 0 1 2 3\n";
        std::fs::write(&path, text).map_err(Error::io(&path))
    }

    /// Writes `frame` and adds it to the index.
    pub fn write(&mut self, frame: &Frame, radius: &[f64]) -> Result<(), Error> {
        let name = write_vtk_frame(&self.dir, frame, radius)?;
        self.entries.push((name, frame.t));
        let files: Vec<serde_json::Value> = self
            .entries
            .iter()
            .map(|(name, time)| serde_json::json!({ "name": name, "time": time }))
            .collect();
        let series = serde_json::json!({ "file-series-version": "1.0", "files": files });
        let path = self.dir.join(VTK_SERIES);
        let temporary = self
            .dir
            .join(format!("{VTK_SERIES}.{}.tmp", std::process::id()));
        std::fs::write(&temporary, series.to_string())
            .and_then(|()| std::fs::rename(&temporary, &path))
            .map_err(Error::io(&path))
    }
}

/// `DIR/vtk/frame_NNNNNN.vtk`: legacy ASCII VTK polydata, one vertex per
/// sphere, with point fields `id`, `radius`, `velocity` and
/// `angular_velocity`; returns the file's name.
fn write_vtk_frame(dir: &Path, frame: &Frame, radius: &[f64]) -> Result<String, Error> {
    let name = format!("frame_{:06}.vtk", frame.index);
    let path = dir.join(&name);
    let n = radius.len();
    let mut out = Vec::new();
    let write = |out: &mut Vec<u8>| -> std::io::Result<()> {
        writeln!(out, "# vtk DataFile Version 3.0")?;
        writeln!(out, "sediment frame {} t = {:?}", frame.index, frame.t)?;
        writeln!(out, "ASCII\nDATASET POLYDATA\nPOINTS {n} double")?;
        for p in frame.x.chunks_exact(3) {
            writeln!(out, "{:?} {:?} {:?}", p[0], p[1], p[2])?;
        }
        writeln!(out, "VERTICES {n} {}", 2 * n)?;
        for k in 0..n {
            writeln!(out, "1 {k}")?;
        }
        writeln!(
            out,
            "POINT_DATA {n}\nSCALARS id int 1\nLOOKUP_TABLE default"
        )?;
        for k in 0..n {
            writeln!(out, "{k}")?;
        }
        writeln!(out, "SCALARS radius double 1\nLOOKUP_TABLE default")?;
        for a in radius {
            writeln!(out, "{a:?}")?;
        }
        for (name, v) in [("velocity", frame.v), ("angular_velocity", frame.w)] {
            writeln!(out, "VECTORS {name} double")?;
            for c in v.chunks_exact(3) {
                writeln!(out, "{:?} {:?} {:?}", c[0], c[1], c[2])?;
            }
        }
        Ok(())
    };
    write(&mut out).expect("writing to memory cannot fail");
    std::fs::write(&path, out).map_err(Error::io(&path))?;
    Ok(name)
}
