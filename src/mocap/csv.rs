//! Plain CSV takes: a header row `time,<label>_x,<label>_y,<label>_z,...` (also `<label>.x`,
//! `<label>:X` or `<label> X`), then one row per frame. Coordinates are metres unless a first
//! comment line says otherwise (`# units: mm`). The rate comes from the time column, which must
//! be evenly spaced (gaps are empty fields, not missing rows).

use super::warnings::{read_sample, Damage};
use super::{ReadOptions, Take, Units};
use crate::error::{Error, Result};
use std::path::Path;

/// Reads a CSV file into a take in metres.
pub fn read_csv(path: &Path) -> Result<Take> {
    read_csv_with(path, &ReadOptions::default())
}

/// `read_csv` with explicit options.
pub fn read_csv_with(path: &Path, opts: &ReadOptions) -> Result<Take> {
    parse_csv_with(&crate::io::read_text(path)?, path, opts)
}

/// Splits `Name_x` / `Name.x` / `Name:X` / `Name X` into ("Name", axis 0..3).
fn split_axis(column: &str) -> Option<(&str, usize)> {
    let c = column.trim();
    // Split before the last character, not the last byte: a label may end in any letter
    // (found by fuzzing: "NoSe.\u{fffd}" panicked).
    let (last, _) = c.char_indices().last()?;
    let (stem, axis) = c.split_at(last);
    let axis = match axis {
        "x" | "X" => 0,
        "y" | "Y" => 1,
        "z" | "Z" => 2,
        _ => return None,
    };
    let stem = stem.strip_suffix(['_', '.', ':', ' '])?;
    (!stem.is_empty()).then_some((stem, axis))
}

/// Parses CSV text; `path` names the file in errors.
pub fn parse_csv(text: &str, path: &Path) -> Result<Take> {
    parse_csv_with(text, path, &ReadOptions::default())
}

/// Parses CSV text with explicit options; bad or infinite fields and zeros become missing
/// samples with one warning per kind in `Take::warnings`.
pub fn parse_csv_with(text: &str, path: &Path, opts: &ReadOptions) -> Result<Take> {
    let mut units = Units::Metres;
    let mut rows = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .peekable();
    while let Some((i, l)) = rows.peek().copied() {
        let Some(comment) = l.trim().strip_prefix('#') else {
            break;
        };
        if let Some(u) = comment
            .trim()
            .strip_prefix("units:")
            .or_else(|| comment.trim().strip_prefix("units="))
        {
            units = Units::parse(u).ok_or_else(|| {
                Error::format(
                    path,
                    format!("line {}", i + 1),
                    format!("unknown unit '{}'", u.trim()),
                )
            })?;
        }
        rows.next();
    }
    let (hi, header) = rows
        .next()
        .ok_or_else(|| Error::format(path, "line 1", "no header row"))?;
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    if !matches!(
        columns[0].to_ascii_lowercase().as_str(),
        "time" | "t" | "time_s" | "seconds"
    ) {
        return Err(Error::format(
            path,
            format!("line {}, column 1", hi + 1),
            format!("expected a time column, found '{}'", columns[0]),
        ));
    }
    if !(columns.len() - 1).is_multiple_of(3) || columns.len() == 1 {
        return Err(Error::format(
            path,
            format!("line {}", hi + 1),
            "columns after time must come in x, y, z triples",
        ));
    }
    let mut labels = Vec::new();
    for (m, triple) in columns[1..].chunks(3).enumerate() {
        let parts: Vec<_> = triple.iter().map(|c| split_axis(c)).collect();
        match (parts[0], parts[1], parts[2]) {
            (Some((a, 0)), Some((b, 1)), Some((c, 2))) if a == b && b == c => {
                labels.push(a.to_string())
            }
            _ => {
                return Err(Error::format(
                    path,
                    format!("line {}, columns {}-{}", hi + 1, 2 + 3 * m, 4 + 3 * m),
                    format!(
                        "expected <label>_x,<label>_y,<label>_z, found {}",
                        triple.join(",")
                    ),
                ))
            }
        }
    }
    if let Some((label, a, b)) = super::take::duplicate_label(&labels) {
        return Err(Error::format(
            path,
            format!("line {}", hi + 1),
            format!("'{label}' labels markers {} and {}", a + 1, b + 1),
        ));
    }
    let scale = units.to_metres();
    let mut times = Vec::new();
    let mut lines = Vec::new();
    let mut positions = Vec::new();
    let mut damage = Damage::default();
    for (i, row) in rows {
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if fields.len() != columns.len() {
            return Err(Error::format(
                path,
                format!("line {}", i + 1),
                format!("{} fields, expected {}", fields.len(), columns.len()),
            ));
        }
        let number = |col: usize| -> Result<f64> {
            fields[col].parse::<f64>().map_err(|_| {
                Error::format(
                    path,
                    format!("line {}, column {}", i + 1, col + 1),
                    format!("'{}' is not a number", fields[col]),
                )
            })
        };
        times.push(number(0)?);
        lines.push(i + 1);
        for m in 0..labels.len() {
            let col = 1 + 3 * m;
            positions.push(read_sample(
                [fields[col], fields[col + 1], fields[col + 2]],
                scale,
                opts.keep_zeros,
                false,
                &mut damage,
                |k| format!("line {}, column {} ({})", i + 1, col + k + 1, labels[m]),
            ));
        }
    }
    let (rate_hz, frame_of) =
        frames_of_times(&times, &lines).map_err(|(at, m)| Error::format(path, at, m))?;
    // Rows the file left out (a step of several frames) are frames with every sample missing.
    let m = labels.len();
    let frames = frame_of.last().map_or(0, |f| f + 1);
    if frames > times.len() {
        let mut placed = vec![[f64::NAN; 3]; frames * m];
        for (row, &f) in frame_of.iter().enumerate() {
            placed[f * m..(f + 1) * m].copy_from_slice(&positions[row * m..(row + 1) * m]);
        }
        for (w, l) in frame_of.windows(2).zip(&lines[1..]) {
            if w[1] > w[0] + 1 {
                damage.note(
                    "frames left out of the time column, read as missing samples",
                    || format!("line {l}: frames {}–{} absent", w[0] + 1, w[1] - 1),
                );
            }
        }
        positions = placed;
    }
    let mut take = Take::new(labels, rate_hz, positions)
        .map_err(|e| Error::format(path, "data", e.to_string()))?;
    take.source_units = units;
    take.first_frame = 1;
    take.warnings = damage.lines(path);
    Ok(take)
}

/// The sampling rate of a time column (`lines`: each row's line) and each row's frame. Every
/// step is a whole number of frames (rows a file left out are missing frames) and every time
/// within a fifth of a frame of its frame, so times rounded when printed keep their frames (to
/// the millisecond up to 240 Hz, to the hundredth of a second at 30 Hz).
fn frames_of_times(
    times: &[f64],
    lines: &[usize],
) -> std::result::Result<(f64, Vec<usize>), (String, String)> {
    if times.len() < 2 {
        return Err((
            "time column".into(),
            "need at least two rows to know the rate".into(),
        ));
    }
    if let Some(i) = times
        .windows(2)
        .position(|w| !(w[1] - w[0] > 0.0 && (w[1] - w[0]).is_finite()))
    {
        return Err((
            format!("line {}: time", lines[i + 1]),
            format!(
                "{} s after {} s: times must increase",
                times[i + 1],
                times[i]
            ),
        ));
    }
    // The median step is about one frame (rows are left out, not added), so each step is a
    // whole number of those; the whole span over the frames it counts gives the step to the
    // precision of the times.
    let steps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    let mut sorted = steps.clone();
    sorted.sort_by(f64::total_cmp);
    // Times printed to fewer digits than the rate needs (30 Hz to the hundredth) take steps a
    // digit apart: their mean is the frame.
    let median = sorted[(sorted.len() - 1) / 2];
    let single: Vec<f64> = steps
        .iter()
        .copied()
        .filter(|s| *s < 1.5 * median)
        .collect();
    let rough = single.iter().sum::<f64>() / single.len().max(1) as f64;
    let mut frame_of = vec![0usize];
    for (i, s) in steps.iter().enumerate() {
        let frames = s / rough;
        if (frames - frames.round()).abs() > 0.25 || frames.round() < 1.0 {
            return Err((
                format!("line {}: time", lines[i + 1]),
                format!(
                    "{} s is {:.2} of the other rows' {rough:.6} s steps after the row before \
                     (uneven spacing)",
                    times[i + 1],
                    frames
                ),
            ));
        }
        frame_of.push(frame_of[frame_of.len() - 1] + frames.round() as usize);
    }
    // The step as the least-squares slope of time over frame: the rounding of printed times
    // averages out (the span's two ends alone keep theirs).
    let n = times.len() as f64;
    let k_mean = frame_of.iter().sum::<usize>() as f64 / n;
    let t_mean = times.iter().sum::<f64>() / n;
    let (mut num, mut den) = (0.0, 0.0);
    for (&k, &t) in frame_of.iter().zip(times) {
        num += (k as f64 - k_mean) * (t - t_mean);
        den += (k as f64 - k_mean).powi(2);
    }
    let dt = num / den;
    let t0 = t_mean - dt * k_mean;
    for (i, (&t, &f)) in times.iter().zip(&frame_of).enumerate() {
        let skipped = i
            .checked_sub(1)
            .map_or(0, |j| f.saturating_sub(frame_of[j] + 1));
        if (t - t0 - f as f64 * dt).abs() > 0.2 * dt
            || i > 0 && f <= frame_of[i - 1]
            || skipped > super::trc::MAX_SKIPPED_FRAMES.max(4 * times.len())
        {
            return Err((
                format!("line {}: time", lines[i]),
                format!("{t} s is not on the other rows' {dt:.6} s steps (uneven spacing)"),
            ));
        }
    }
    Ok((snap_rate(1.0 / dt), frame_of))
}

/// A rate read off rounded times, put back on the rate it rounds (60 Hz, 29.97 Hz as
/// 30000/1001) where it lies within 1e-4 of one.
fn snap_rate(rate: f64) -> f64 {
    [rate.round(), (rate * 1.001).round() / 1.001]
        .into_iter()
        .filter(|r| *r > 0.0)
        .find(|r| (rate - r).abs() <= 1e-4 * r)
        .unwrap_or(rate)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_labels_units_rate_and_gaps() {
        let text = "# units: mm\ntime,Chin_x,Chin_y,Chin_z,Nose.x,Nose.y,Nose.z\n0.00,1,2,3,4,5,6\n0.01,1,2,3,,,\n0.02,1,2,3.5,4,5,6\n";
        let t = parse_csv(text, Path::new("t.csv")).unwrap();
        assert_eq!(t.labels, ["Chin", "Nose"]);
        assert!((t.rate_hz - 100.0).abs() < 1e-9);
        assert_eq!(t.frames(), 3);
        assert!(t.is_missing(1, 1));
        assert!((t.position(2, 0)[2] - 0.0035).abs() < 1e-12);
    }

    #[test]
    fn errors_name_line_and_column() {
        let p = Path::new("t.csv");
        // A bad field is read as missing and named in one warning.
        let t = parse_csv("time,A_x,A_y,A_z\n0,1,2,3\n0.1,1,zz,3\n0.2,0,0,0\n", p).unwrap();
        assert!(t.is_missing(1, 0) && t.is_missing(2, 0) && !t.is_missing(0, 0));
        let w = t.warnings.join("\n");
        assert!(w.contains("t.csv") && w.contains("line 3, column 3"), "{w}");
        assert!(w.contains("0 0 0"), "{w}");
        let kept = parse_csv_with(
            "time,A_x,A_y,A_z\n0,1,2,3\n0.1,0,0,0\n",
            p,
            &ReadOptions { keep_zeros: true },
        )
        .unwrap();
        assert!(!kept.is_missing(1, 0) && kept.warnings.is_empty());
        let e = parse_csv("time,A_x,A_y,A_z\n0,1,2,3\nx,1,2,3\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.csv") && e.contains("line 3, column 1"), "{e}");
        assert!(parse_csv("time,A_x,A_y\n", p).is_err());
        assert!(parse_csv("frame,A_x,A_y,A_z\n0,1,2,3\n", p).is_err());
        let uneven: String = [0.0, 0.1, 0.2, 0.3, 0.4, 0.55, 0.6, 0.7]
            .iter()
            .map(|t| format!("{t},1,2,3\n"))
            .collect();
        let e = parse_csv(&format!("time,A_x,A_y,A_z\n{uneven}"), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 7: time") && e.contains("uneven"), "{e}");
        // Rows left out are missing frames, said once; times rounded on print keep their frames.
        let t = parse_csv("time,A_x,A_y,A_z\n0,1,2,3\n0.1,1,2,3\n0.5,1,2,3\n", p).unwrap();
        assert_eq!(t.frames(), 6);
        assert!(t.is_missing(2, 0) && t.is_missing(4, 0) && !t.is_missing(5, 0));
        assert!(t.warnings.join("\n").contains("line 4: frames 2–4 absent"));
        let rounded: String = (0..120)
            .map(|f| format!("{:.3},1,2,3\n", f as f64 / 60.0))
            .collect();
        let t = parse_csv(&format!("time,A_x,A_y,A_z\n{rounded}"), p).unwrap();
        assert_eq!((t.frames(), t.rate_hz), (120, 60.0));
        let hundredths: String = (0..90)
            .map(|f| format!("{:.2},1,2,3\n", f as f64 / 30.0))
            .collect();
        let t = parse_csv(&format!("time,A_x,A_y,A_z\n{hundredths}"), p).unwrap();
        assert_eq!((t.frames(), t.rate_hz), (90, 30.0));
    }
}
