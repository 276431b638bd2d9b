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

use super::{Take, Units};
use crate::error::{Error, Result};
use fills::{long_fill_runs, read_long_fills};
use params::{Parameters, Processor};
use std::path::Path;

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

/// Writes `take` as an Intel float C3D in millimetres (atomically).
pub fn write_c3d(take: &Take, path: &Path) -> Result<()> {
    let bytes = encode_c3d(take).map_err(|m| Error::format(path, "POINT:USED", m))?;
    crate::io::write_atomic(path, &bytes)
}

/// Encodes `take` as an Intel float C3D file (POINT:SCALE -1, millimetres, residual -1 for
/// missing samples, an empty ANALOG group). Frame numbers past 65535 are clamped in the header.
/// Fails for a take with no markers or more than POINT:USED can count (65535).
pub fn encode_c3d(take: &Take) -> std::result::Result<Vec<u8>, String> {
    let markers = take.markers();
    if markers == 0 {
        return Err("take has no markers to write".into());
    }
    if markers > usize::from(u16::MAX) {
        return Err(format!("{markers} markers exceed C3D's 65535"));
    }
    let frames = take.frames();
    let first = take.first_frame.min(u32::from(u16::MAX)) as u16;
    let last = (u64::from(first) + frames.max(1) as u64 - 1).min(u64::from(u16::MAX)) as u16;
    let rate = take.rate_hz as f32;
    // The parameter section's size does not depend on DATA_START's value: size it first.
    let data_start = 2 + encode_parameters(take, 0).len().div_ceil(BLOCK);
    let parameters = encode_parameters(take, data_start as u16);

    let mut out = vec![0u8; BLOCK];
    let mut put_word = |n: usize, v: u16| out[2 * (n - 1)..2 * n].copy_from_slice(&v.to_le_bytes());
    put_word(2, markers as u16);
    put_word(4, first);
    put_word(5, last);
    put_word(9, data_start as u16);
    put_word(10, 1); // one analog sample per frame, of no channels: ANALOG:RATE is the frame rate
    put_word(150, 12345); // key: event labels are 4 characters (none are written)
    out[0] = 2;
    out[1] = 0x50;
    out[12..16].copy_from_slice(&(-1.0f32).to_le_bytes());
    out[20..24].copy_from_slice(&rate.to_le_bytes());
    out.extend_from_slice(&parameters);
    out.resize((data_start - 1) * BLOCK, 0);
    out.reserve(frames * markers * 16);
    for (sample, provenance) in take.samples().iter().zip(take.provenances()) {
        let missing =
            *provenance == super::Provenance::Missing || !sample.iter().all(|v| v.is_finite());
        let (xyz, residual) = if missing {
            ([0.0; 3], -1.0f32)
        } else {
            (sample.map(|v| (v * 1000.0) as f32), 0.0)
        };
        for v in xyz.into_iter().chain([residual]) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out.resize(out.len().div_ceil(BLOCK) * BLOCK, 0);
    Ok(out)
}

/// The parameter section: its 4-byte header, the POINT and ANALOG groups and their parameters.
fn encode_parameters(take: &Take, data_start: u16) -> Vec<u8> {
    let (point, analog) = (1i8, 2i8);
    let mut records: Vec<Vec<u8>> = vec![
        group(point, "POINT", "3-D point parameters"),
        group(analog, "ANALOG", "Analog data"),
    ];
    let mut add = |id: i8, name: &str, data: Data| records.push(parameter(id, name, data));
    add(point, "USED", Data::Int(vec![take.markers() as u16]));
    add(point, "SCALE", Data::Float(vec![-1.0]));
    add(point, "RATE", Data::Float(vec![take.rate_hz as f32]));
    add(point, "DATA_START", Data::Int(vec![data_start]));
    match u16::try_from(take.frames()) {
        Ok(f) => add(point, "FRAMES", Data::Int(vec![f])),
        Err(_) => add(point, "FRAMES", Data::Float(vec![take.frames() as f32])),
    }
    add(point, "UNITS", Data::Chars(vec!["mm".into()]));
    // Character dimensions are bytes, so labels go at most 255 to a parameter (LABELS, LABELS2,
    // and a record's size must fit its 16-bit next-record offset.
    let width = take
        .labels
        .iter()
        .map(|l| l.len().clamp(1, 255))
        .max()
        .unwrap_or(1);
    let labels: Vec<&[String]> = take.labels.chunks((30_000 / width).min(255)).collect();
    for (i, chunk) in labels.iter().enumerate() {
        let suffix = if i == 0 {
            String::new()
        } else {
            (i + 1).to_string()
        };
        add(
            point,
            &format!("LABELS{suffix}"),
            Data::Chars(chunk.to_vec()),
        );
        add(
            point,
            &format!("DESCRIPTIONS{suffix}"),
            Data::Chars(vec![String::new(); chunk.len()]),
        );
    }
    // Gaps filled past `long_gap_s` (C3D's residual 0 marks every sample that was not measured,
    // short fills and filtering alike): (point, first frame, last frame) triples, 0-based
    // frames of the take, 255 to a parameter as C3D dimensions are bytes.
    let long = long_fill_runs(take);
    if !long.is_empty() {
        records.push(group(MARKERSKIN_GROUP, "MARKERSKIN", "markerskin cleaning"));
        for (i, chunk) in long.chunks(255).enumerate() {
            let suffix = if i == 0 {
                String::new()
            } else {
                (i + 1).to_string()
            };
            records.push(parameter(
                MARKERSKIN_GROUP,
                &format!("LONG_FILLS{suffix}"),
                Data::Triples(chunk.to_vec()),
            ));
        }
    }
    let mut add = |id: i8, name: &str, data: Data| records.push(parameter(id, name, data));
    add(analog, "USED", Data::Int(vec![0]));
    add(analog, "RATE", Data::Float(vec![take.rate_hz as f32]));
    add(analog, "GEN_SCALE", Data::Float(vec![1.0]));
    let mut out = vec![1, 0x50, 0, 84];
    let count = records.len();
    for (i, mut r) in records.into_iter().enumerate() {
        if i + 1 == count {
            let offset_at = usize::from(r[0]) + 2;
            r[offset_at..offset_at + 2].copy_from_slice(&0i16.to_le_bytes()); // marks the last record
        }
        out.extend_from_slice(&r);
    }
    out[2] = out.len().div_ceil(BLOCK).min(255) as u8;
    out
}

enum Data {
    Int(Vec<u16>),
    Float(Vec<f32>),
    /// A 3 × n float table.
    Triples(Vec<[f32; 3]>),
    /// One string per element; all padded with blanks to the longest (at most 255 bytes).
    Chars(Vec<String>),
}

fn group(id: i8, name: &str, description: &str) -> Vec<u8> {
    record(-id, name, &[], description)
}

fn parameter(id: i8, name: &str, data: Data) -> Vec<u8> {
    let mut body = Vec::new();
    match data {
        Data::Int(v) => {
            body.extend_from_slice(&[2, 0]);
            v.iter()
                .for_each(|x| body.extend_from_slice(&x.to_le_bytes()));
        }
        Data::Float(v) => {
            body.extend_from_slice(&[4, 0]);
            v.iter()
                .for_each(|x| body.extend_from_slice(&x.to_le_bytes()));
        }
        Data::Triples(v) => {
            body.extend_from_slice(&[4, 2, 3, v.len() as u8]);
            v.iter()
                .flatten()
                .for_each(|x| body.extend_from_slice(&x.to_le_bytes()));
        }
        Data::Chars(v) => {
            let width = v.iter().map(|s| s.len().min(255)).max().unwrap_or(0).max(1);
            body.push(-1i8 as u8);
            if v.len() == 1 {
                body.extend_from_slice(&[1, width as u8]);
            } else {
                body.extend_from_slice(&[2, width as u8, v.len() as u8]);
            }
            for s in &v {
                let b = &s.as_bytes()[..s.len().min(255)];
                body.extend_from_slice(b);
                body.resize(body.len() + width - b.len(), b' ');
            }
        }
    }
    record(id, name, &body, "")
}

/// Group id of the long-fill ranges (after POINT 1 and ANALOG 2).
const MARKERSKIN_GROUP: i8 = 3;

/// A record whose next-record offset points just past its own end.
fn record(id: i8, name: &str, body: &[u8], description: &str) -> Vec<u8> {
    let description = &description.as_bytes()[..description.len().min(255)];
    let offset = (2 + body.len() + 1 + description.len()) as i16;
    let mut r = vec![name.len() as u8, id as u8];
    r.extend_from_slice(name.as_bytes());
    r.extend_from_slice(&offset.to_le_bytes());
    r.extend_from_slice(body);
    r.push(description.len() as u8);
    r.extend_from_slice(description);
    r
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
