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
    let rate_hz = rate_from_times(&times).map_err(|m| Error::format(path, "time column", m))?;
    let mut take = Take::new(labels, rate_hz, positions)
        .map_err(|e| Error::format(path, "data", e.to_string()))?;
    take.source_units = units;
    take.first_frame = 1;
    take.warnings = damage.lines(path);
    Ok(take)
}

/// The sampling rate of an evenly spaced time column.
fn rate_from_times(times: &[f64]) -> std::result::Result<f64, String> {
    if times.len() < 2 {
        return Err("need at least two rows to know the rate".into());
    }
    let dt = (times[times.len() - 1] - times[0]) / (times.len() - 1) as f64;
    if !(dt.is_finite() && dt > 0.0) {
        return Err("times must increase".into());
    }
    if let Some(i) = times
        .windows(2)
        .position(|w| ((w[1] - w[0]) - dt).abs() > 0.01 * dt)
    {
        return Err(format!(
            "uneven spacing at row {} (expected {dt} s steps)",
            i + 2
        ));
    }
    Ok(1.0 / dt)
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
        assert!(
            parse_csv("time,A_x,A_y,A_z\n0,1,2,3\n0.1,1,2,3\n0.5,1,2,3\n", p)
                .unwrap_err()
                .to_string()
                .contains("uneven")
        );
    }
}
