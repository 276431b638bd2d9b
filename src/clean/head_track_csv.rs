//! The head track as CSV (one row per frame: quaternion, eq. 7.11 Euler angles, translation),
//! written and read back exactly, for tools that take the head motion on its own.

use super::rigid::{euler_angles, HeadTrack, RigidTransform};
use crate::error::{Error, Result};
use glam::{DQuat, DVec3};
use std::fmt::Write as _;
use std::path::Path;

/// Header line of the head track CSV (`write_head_track_csv`, `read_head_track_csv`).
pub const HEAD_TRACK_HEADER: &str = "frame,time,qw,qx,qy,qz,rx,ry,rz,tx,ty,tz";
const COLUMNS: [&str; 12] = [
    "frame", "time", "qw", "qx", "qy", "qz", "rx", "ry", "rz", "tx", "ty", "tz",
];

/// Writes the track as CSV (`HEAD_TRACK_HEADER`; time = frame / rate seconds, rx..rz the eq. 7.11
/// Euler angles in radians, t in metres; empty fields where a frame has no transform). Values are
/// written at full precision, so a read gives back the same transforms. Residuals are not
/// written (the header is fixed).
pub fn write_head_track_csv(track: &HeadTrack, path: &Path) -> Result<()> {
    let mut s = String::with_capacity(64 * (track.frames.len() + 1));
    s.push_str(HEAD_TRACK_HEADER);
    s.push('\n');
    for (f, t) in track.frames.iter().enumerate() {
        let time = f as f64 / track.rate_hz;
        let _ = write!(s, "{f},{time}");
        match t {
            Some(t) => {
                let q = t.rotation;
                let [rx, ry, rz] = euler_angles(q);
                let v = t.translation;
                let _ = write!(
                    s,
                    ",{},{},{},{},{rx},{ry},{rz},{},{},{}",
                    q.w, q.x, q.y, q.z, v.x, v.y, v.z
                );
            }
            None => s.push_str(",,,,,,,,,,"),
        }
        s.push('\n');
    }
    crate::io::write_atomic(path, s.as_bytes())
}

/// Reads a track written by [`write_head_track_csv`]. The quaternion is authoritative (the Euler
/// columns must be numbers but are not used). The rate comes from the time column, the reference
/// frame is the first frame with an exact identity transform (0 if none); residuals are unknown
/// (None). Needs at least two frames to know the rate.
pub fn read_head_track_csv(path: &Path) -> Result<HeadTrack> {
    let text = crate::io::read_text(path)?;
    let mut lines = text.lines().map(|l| l.trim_end_matches('\r'));
    if lines.next() != Some(HEAD_TRACK_HEADER) {
        return Err(Error::format(
            path,
            "line 1",
            format!("expected the header '{HEAD_TRACK_HEADER}'"),
        ));
    }
    let at =
        |line: usize, col: usize| format!("line {line}, column {} ({})", col + 1, COLUMNS[col]);
    let mut frames = Vec::new();
    let mut times = Vec::new();
    for (i, row) in lines.enumerate() {
        let line = i + 2;
        if row.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if fields.len() != COLUMNS.len() {
            return Err(Error::format(
                path,
                format!("line {line}"),
                format!("expected {} fields, found {}", COLUMNS.len(), fields.len()),
            ));
        }
        let frame: usize = fields[0]
            .parse()
            .map_err(|_| Error::format(path, at(line, 0), "not a frame number"))?;
        if frame != frames.len() {
            return Err(Error::format(
                path,
                at(line, 0),
                format!("expected frame {}, found {frame}", frames.len()),
            ));
        }
        let num = |col: usize| -> Result<f64> {
            match fields[col].parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(Error::format(
                    path,
                    at(line, col),
                    format!("'{}' is not a finite number", fields[col]),
                )),
            }
        };
        times.push((line, num(1)?));
        let empty = fields[2..].iter().filter(|f| f.is_empty()).count();
        if empty == COLUMNS.len() - 2 {
            frames.push(None);
            continue;
        }
        let v: Vec<f64> = (2..COLUMNS.len()).map(num).collect::<Result<_>>()?;
        let mut q = DQuat::from_xyzw(v[1], v[2], v[3], v[0]);
        let norm = q.length();
        if (norm - 1.0).abs() > 1e-6 {
            return Err(Error::format(
                path,
                at(line, 2),
                format!("quaternion has length {norm}, expected 1"),
            ));
        }
        // Only renormalise what needs it, so a written track reads back bit for bit.
        if (norm - 1.0).abs() > 1e-12 {
            q = q.normalize();
        }
        frames.push(Some(RigidTransform {
            rotation: q,
            translation: DVec3::new(v[7], v[8], v[9]),
        }));
    }
    let &(last_line, last_time) = times
        .last()
        .ok_or_else(|| Error::format(path, "line 2", "no frames"))?;
    let last = frames.len() - 1;
    if last == 0 || last_time <= 0.0 {
        return Err(Error::format(
            path,
            at(last_line, 1),
            "cannot infer the frame rate (needs two frames and increasing time)",
        ));
    }
    let mut rate_hz = last as f64 / last_time;
    // Undo the rounding of printed times (60.00000000000001 -> 60).
    let rounded = (rate_hz * 1e6).round() / 1e6;
    if (rounded - rate_hz).abs() <= 1e-9 * rate_hz {
        rate_hz = rounded;
    }
    for (f, &(line, t)) in times.iter().enumerate() {
        if (t * rate_hz - f as f64).abs() > 1e-6 {
            return Err(Error::format(
                path,
                at(line, 1),
                format!("time {t} s does not match frame {f} at {rate_hz} Hz"),
            ));
        }
    }
    let reference_frame = frames
        .iter()
        .position(|t| *t == Some(RigidTransform::IDENTITY))
        .unwrap_or(0);
    let residual_m = vec![None; frames.len()];
    Ok(HeadTrack {
        rate_hz,
        reference_frame,
        frames,
        residual_m,
    })
}
