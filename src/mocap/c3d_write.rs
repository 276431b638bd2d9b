//! The C3D writer: Intel float files in millimetres, one POINT and one (empty) ANALOG group,
//! and the long fills' MARKERSKIN group.

use super::fills::long_fill_runs;
use super::BLOCK;
use crate::error::{Error, Result};
use crate::mocap::{Provenance, Take};
use std::path::Path;

/// Writes `take` as an Intel float C3D in millimetres (atomically).
pub fn write_c3d(take: &Take, path: &Path) -> Result<()> {
    let bytes = encode(take).map_err(|m| Error::format(path, "POINT:USED", m))?;
    crate::io::write_atomic(path, &bytes)
}

/// Encodes `take` as an Intel float C3D file (POINT:SCALE -1, millimetres, residual -1 for
/// missing samples, an empty ANALOG group). Frame numbers past 65535 are clamped in the header.
/// Fails for a take with no markers or more than POINT:USED can count (65535), naming the field.
pub fn encode_c3d(take: &Take) -> Result<Vec<u8>> {
    encode(take).map_err(|m| Error::invalid_field("the take for C3D", "POINT:USED", m))
}

/// `encode_c3d`, with what is wrong as a message for the caller to place.
fn encode(take: &Take) -> std::result::Result<Vec<u8>, String> {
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
        let missing = *provenance == Provenance::Missing || !sample.iter().all(|v| v.is_finite());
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
