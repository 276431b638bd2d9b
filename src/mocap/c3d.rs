//! C3D reader and writer.
//!
//! Our own code rather than the c3dio crate: c3dio 0.8.0 fails on ezc3d's Vicon.c3d
//! (InvalidParameterData), reads BTS.c3d as 100 % missing (51.6 % is right) and accepts the
//! malformed mocap36.c3d from BTKData.
//!
//! The reader takes Intel, DEC and SGI/MIPS files with integer or float storage. A sample is
//! missing when its residual word is negative (the C3D rule) or when all three coordinates are
//! exactly zero, which is how Vicon writes gaps. Without POINT:UNITS the unit is millimetres, the
//! C3D default. The writer emits Intel float files in millimetres.

#[path = "c3d_fills.rs"]
mod fills;
#[path = "c3d_params.rs"]
mod params;
#[path = "c3d_write.rs"]
mod write;

use super::{Take, Units};
use crate::error::{Error, Result};
use fills::read_long_fills;
use params::{Parameters, Processor};
use std::path::Path;
pub use write::{encode_c3d, write_c3d};

/// C3D's block: header, parameter section and data start on multiples of it.
const BLOCK: usize = 512;

/// Reads a C3D file into a take (positions in metres).
pub fn read_c3d(path: &Path) -> Result<Take> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_c3d(&bytes, path)
}

/// Parses C3D bytes; `path` only names the file in errors.
pub fn parse_c3d(bytes: &[u8], path: &Path) -> Result<Take> {
    if bytes.len() < BLOCK {
        return Err(Error::format(
            path,
            "header",
            format!(
                "file is {} bytes, shorter than the 512-byte header",
                bytes.len()
            ),
        ));
    }
    if bytes[1] != 0x50 {
        return Err(Error::format(
            path,
            "header byte 2",
            format!("key is 0x{:02x}, not 0x50: not a C3D file", bytes[1]),
        ));
    }
    if bytes[0] < 2 {
        return Err(Error::format(
            path,
            "header byte 1",
            format!("parameter section starts at block {}", bytes[0]),
        ));
    }
    let params = params::parse(bytes, (usize::from(bytes[0]) - 1) * BLOCK, path)?;
    let layout = Layout::new(bytes, &params, path)?;
    let labels = point_labels(&params, layout.points);
    let units = point_units(&params, path)?;
    let positions = layout.read_points(bytes, params.processor, units.to_metres());
    let mut take = Take::new(labels, layout.rate, positions)
        .map_err(|e| Error::format(path, "POINT", e.to_string()))?;
    take.first_frame = u32::from(layout.first_frame);
    take.source_units = units;
    take.warnings = layout.warnings;
    read_long_fills(&params, &mut take, path);
    Ok(take)
}

/// Where the samples are and how they are stored, from the parameters with the header as fallback.
struct Layout {
    points: usize,
    frames: usize,
    first_frame: u16,
    rate: f64,
    /// Positive: i16 coordinates times scale. Negative: f32 coordinates.
    scale: f64,
    data_offset: usize,
    /// Points and the analog samples that follow them.
    frame_bytes: usize,
    /// Disagreements read past, for `Take::warnings`.
    warnings: Vec<String>,
}

impl Layout {
    fn new(bytes: &[u8], params: &Parameters, path: &Path) -> Result<Layout> {
        let proc = params.processor;
        // Header words are 1-based in the C3D manual.
        let word = |n: usize| proc.u16(&bytes[2 * (n - 1)..2 * n]);
        let float = |n: usize| f64::from(proc.f32(&bytes[2 * (n - 1)..2 * n + 2]));
        let mut warnings = Vec::new();
        let used = params.number("POINT", "USED", true);
        let points = used.unwrap_or(f64::from(word(2))) as usize;
        if used.is_some() && points != usize::from(word(2)) {
            warnings.push(format!(
                "{}: the header counts {} points but POINT:USED is {points}; read {points}",
                path.display(),
                word(2)
            ));
        }
        if points == 0 {
            return Err(Error::format(path, "POINT:USED", "file holds no 3D points"));
        }
        let scale = params.number("POINT", "SCALE", false).unwrap_or(float(7));
        if !(scale.is_finite() && scale != 0.0) {
            return Err(Error::format(
                path,
                "POINT:SCALE",
                format!("scale {scale} is not a non-zero number"),
            ));
        }
        let rate = params.number("POINT", "RATE", false).unwrap_or(float(11));
        // The rate is stored as f32: take the decimal it was written from (59.94, not 59.9399986).
        let rate = (rate as f32).to_string().parse::<f64>().unwrap_or(rate);
        if !(rate.is_finite() && rate > 0.0) {
            return Err(Error::format(
                path,
                "POINT:RATE",
                format!("frame rate {rate} Hz is not positive"),
            ));
        }
        // read_NOTworking2.c3d stores DATA_START 0: fall back to the header's block number.
        let after_params = |b: &usize| *b > usize::from(bytes[0]);
        let data_start = params
            .number("POINT", "DATA_START", true)
            .map(|b| b as usize)
            .filter(after_params);
        let data_start = data_start.unwrap_or(usize::from(word(9)));
        if !after_params(&data_start) {
            return Err(Error::format(
                path,
                "header word 9",
                format!(
                    "data block {data_start} is not after the parameter block {}",
                    bytes[0]
                ),
            ));
        }
        let analog_words = analog_words(params, rate).unwrap_or(usize::from(word(3)));
        let word_bytes = if scale < 0.0 { 4 } else { 2 };
        let frame_bytes = analog_words
            .checked_add(points * 4)
            .and_then(|w| w.checked_mul(word_bytes))
            .ok_or_else(|| {
                Error::format(path, "ANALOG:RATE", "analog samples per frame overflow")
            })?;
        let data_offset = (data_start - 1) * BLOCK;
        let fits = |frames: usize| {
            frames
                .checked_mul(frame_bytes)
                .and_then(|n| n.checked_add(data_offset))
                .is_some_and(|end| end <= bytes.len())
        };
        let (first, last) = (word(4), word(5));
        let header_frames = if last >= first {
            usize::from(last - first) + 1
        } else {
            0
        };
        let mut frames = params
            .number("POINT", "FRAMES", true)
            .map_or(header_frames, |f| f.max(0.0) as usize);
        // Some writers store a FRAMES that disagrees with the header; trust the longer count
        // only when the file really holds it.
        if header_frames != frames && last < u16::MAX {
            warnings.push(format!(
                "{}: the header spans {header_frames} frames but POINT:FRAMES is {frames}",
                path.display()
            ));
        }
        if header_frames > frames && fits(header_frames) {
            frames = header_frames;
        }
        if !fits(frames) {
            // Optotrak.c3d declares 1149 frames and holds 29: a file that ends exactly on a
            // frame boundary is read as far as it goes (as ezc3d does); a cut mid-frame is an error.
            let held = bytes.len().saturating_sub(data_offset);
            if frame_bytes == 0
                || data_offset > bytes.len()
                || !held.is_multiple_of(frame_bytes)
                || held == 0
            {
                return Err(Error::format(
                    path,
                    "POINT:FRAMES",
                    format!(
                        "{frames} frames of {frame_bytes} bytes from byte {data_offset} do not fit in the file's {} bytes",
                        bytes.len()
                    ),
                ));
            }
            warnings.push(format!(
                "{}: {frames} frames declared but the file holds {}; read those",
                path.display(),
                held / frame_bytes
            ));
            frames = held / frame_bytes;
        }
        Ok(Layout {
            points,
            frames,
            first_frame: first,
            rate,
            scale,
            data_offset,
            frame_bytes,
            warnings,
        })
    }

    /// Frame-major positions in metres, NaN where missing.
    fn read_points(&self, bytes: &[u8], proc: Processor, metres_per_unit: f64) -> Vec<[f64; 3]> {
        let float = self.scale < 0.0;
        let word_bytes = if float { 4 } else { 2 };
        let frame_bytes = self.frame_bytes;
        let mut out = Vec::with_capacity(self.frames * self.points);
        for frame in 0..self.frames {
            let start = self.data_offset + frame * frame_bytes;
            for record in
                bytes[start..start + self.points * 4 * word_bytes].chunks_exact(4 * word_bytes)
            {
                let w = |i: usize| &record[i * word_bytes..(i + 1) * word_bytes];
                let (xyz, residual) = if float {
                    (
                        [0, 1, 2].map(|i| f64::from(proc.f32(w(i)))),
                        f64::from(proc.f32(w(3))),
                    )
                } else {
                    (
                        [0, 1, 2].map(|i| f64::from(proc.i16(w(i))) * self.scale),
                        f64::from(proc.i16(w(3))),
                    )
                };
                let missing = residual.is_nan() || residual < 0.0 || xyz == [0.0; 3];
                out.push(if missing {
                    [f64::NAN; 3]
                } else {
                    xyz.map(|v| v * metres_per_unit)
                });
            }
        }
        out
    }
}

/// Analog words per frame from ANALOG:USED and ANALOG:RATE, when both make sense.
fn analog_words(params: &Parameters, point_rate: f64) -> Option<usize> {
    let used = params.number("ANALOG", "USED", true)?;
    if used == 0.0 {
        return Some(0);
    }
    let per_frame = params.number("ANALOG", "RATE", false)? / point_rate;
    let whole = per_frame.round();
    ((per_frame - whole).abs() < 1e-6 && whole >= 1.0).then_some((used * whole) as usize)
}

/// POINT:UNITS, millimetres when absent or blank (the C3D default). Optotrak writes one unit
/// per point: they must agree.
fn point_units(params: &Parameters, path: &Path) -> Result<Units> {
    let mut texts = params.strings("POINT", "UNITS").unwrap_or_default();
    texts.retain(|t| !t.is_empty());
    texts.dedup();
    match texts.as_slice() {
        [] => Ok(Units::Millimetres),
        [text] => Units::parse(text).ok_or_else(|| {
            Error::format(
                path,
                "POINT:UNITS",
                format!("unknown unit {text:?} (expected mm, cm or m)"),
            )
        }),
        _ => Err(Error::format(
            path,
            "POINT:UNITS",
            format!("points have different units {texts:?}"),
        )),
    }
}

/// The first `points` labels of POINT:LABELS, LABELS2, ...; blank or absent ones become "M###".
fn point_labels(params: &Parameters, points: usize) -> Vec<String> {
    let mut all = params.strings("POINT", "LABELS").unwrap_or_default();
    for n in 2.. {
        match params.strings("POINT", &format!("LABELS{n}")) {
            Some(more) if all.len() < points => all.extend(more),
            _ => break,
        }
    }
    (0..points)
        .map(|i| match all.get(i) {
            Some(l) if !l.is_empty() => l.clone(),
            _ => format!("M{:03}", i + 1),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn take(markers: usize, frames: usize) -> Take {
        let labels = (0..markers).map(|i| format!("Marker_{i}")).collect();
        let positions = (0..frames * markers)
            .map(|i| {
                if i % 7 == 3 {
                    [f64::NAN; 3]
                } else {
                    [i as f64 * 1e-3 + 0.1, -0.25, 1.5 - i as f64 * 1e-4]
                }
            })
            .collect();
        let mut t = Take::new(labels, 59.94, positions).unwrap();
        t.first_frame = 17;
        t
    }

    fn assert_same(a: &Take, b: &Take) {
        assert_eq!(a.labels, b.labels);
        assert_eq!(a.rate_hz, b.rate_hz);
        assert_eq!(a.first_frame, b.first_frame);
        assert_eq!(a.frames(), b.frames());
        assert_eq!(b.source_units, Units::Millimetres);
        for (i, (p, q)) in a.samples().iter().zip(b.samples()).enumerate() {
            assert_eq!(
                a.provenances()[i] == super::super::Provenance::Missing,
                b.provenances()[i] == super::super::Provenance::Missing
            );
            if p[0].is_finite() {
                assert!(
                    (0..3).all(|k| (p[k] - q[k]).abs() < 1e-6),
                    "sample {i}: {p:?} vs {q:?}"
                );
            }
        }
    }

    #[test]
    fn roundtrip_keeps_labels_rate_frames_and_gaps() {
        let t = take(5, 40);
        let back = parse_c3d(&encode_c3d(&t).unwrap(), Path::new("mem.c3d")).unwrap();
        assert_same(&t, &back);
    }

    #[test]
    fn roundtrip_past_255_markers_uses_labels2() {
        let t = take(600, 3);
        let bytes = encode_c3d(&t).unwrap();
        assert!(bytes.windows(7).any(|w| w == b"LABELS3"));
        assert_same(&t, &parse_c3d(&bytes, Path::new("mem.c3d")).unwrap());
    }

    #[test]
    fn long_labels_split_to_fit_the_record_offset() {
        let mut t = take(300, 2);
        t.labels = (0..300).map(|i| format!("{i:0>200}")).collect();
        assert_same(
            &t,
            &parse_c3d(&encode_c3d(&t).unwrap(), Path::new("mem.c3d")).unwrap(),
        );
    }

    #[test]
    fn write_then_read_file() {
        let dir = std::env::temp_dir().join(format!("markerskin-c3d-{}", std::process::id()));
        let path = dir.join("t.c3d");
        let t = take(3, 10);
        write_c3d(&t, &path).unwrap();
        assert_same(&t, &read_c3d(&path).unwrap());
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn truncated_and_corrupted_writes_are_errors_not_panics() {
        let t = take(4, 32); // 64-byte frames, data ends on a block: no padding
        let bytes = encode_c3d(&t).unwrap();
        let path = Path::new("bad.c3d");
        let data_start = bytes.len() - 32 * 64;
        for len in (0..bytes.len()).step_by(13) {
            match parse_c3d(&bytes[..len], path) {
                // A cut on a frame boundary reads as the frames before it.
                Ok(cut) => {
                    assert!(
                        len > data_start && (len - data_start).is_multiple_of(64),
                        "length {len}"
                    );
                    assert_eq!(cut.provenances(), &t.provenances()[..cut.frames() * 4]);
                }
                Err(e) => assert!(e.to_string().starts_with("bad.c3d: "), "{e}"),
            }
        }
        for i in 0..bytes.len().min(2048) {
            let mut b = bytes.clone();
            b[i] ^= 0xff;
            let _ = parse_c3d(&b, path); // may succeed (data bytes), must not panic
        }
    }

    #[test]
    fn huge_header_counts_are_rejected_before_allocating() {
        let mut bytes = encode_c3d(&take(2, 2)).unwrap();
        let path = Path::new("huge.c3d");
        // POINT:USED and POINT:FRAMES set to 65535 in the parameter records.
        for name in [&b"USED"[..], b"FRAMES"] {
            let at = bytes[BLOCK..]
                .windows(name.len())
                .position(|w| w == name)
                .unwrap()
                + BLOCK;
            let data = at + name.len() + 4;
            bytes[data..data + 2].copy_from_slice(&u16::MAX.to_le_bytes());
        }
        let err = parse_c3d(&bytes, path).unwrap_err().to_string();
        assert!(err.contains("POINT:FRAMES"), "{err}");
    }

    #[test]
    fn dec_floats_convert() {
        // 1.0 in VAX F-float is 0x4080 0x0000 (words little-endian).
        assert_eq!(Processor::Dec.f32(&[0x80, 0x40, 0, 0]), 1.0);
        assert_eq!(Processor::Dec.f32(&[0x80, 0xc0, 0, 0]), -1.0);
        assert_eq!(Processor::Dec.f32(&[0, 0, 0x12, 0x34]), 0.0);
    }
}
