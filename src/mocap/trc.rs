//! TRC (Motion Analysis / OpenSim track row column) reader and writer.
//!
//! Layout: a `PathFileType` line, a line of header keys and one of their values (DataRate,
//! NumFrames, NumMarkers, Units, ...), a `Frame#  Time  label` line with each label over its
//! three columns, an `X1 Y1 Z1 ...` line, then one tab-separated row per frame. Empty fields
//! are missing samples, and so is an exact 0 0 0 (unless kept).

use super::warnings::{read_sample, Damage};
use super::{ReadOptions, Take, Units};
use crate::error::{Error, Result};
use std::fmt::Write as _;
use std::path::Path;

/// Reads a TRC file into a take in metres.
pub fn read_trc(path: &Path) -> Result<Take> {
    read_trc_with(path, &ReadOptions::default())
}

/// `read_trc` with explicit options.
pub fn read_trc_with(path: &Path, opts: &ReadOptions) -> Result<Take> {
    parse_trc_with(&crate::io::read_text(path)?, path, opts)
}

/// Most frames a TRC may skip between two rows (by Frame#) before the jump is refused as
/// damage: ten minutes at 120 Hz, or four times the rows read so far if more.
pub(super) const MAX_SKIPPED_FRAMES: usize = 72_000;

/// The Time of the first data row (seconds), 0 when it has none: later rows are checked
/// against it, their Frame# and the rate.
fn t_of_first(lines: &[&str]) -> f64 {
    lines
        .iter()
        .skip(5)
        .find(|r| !r.trim().is_empty())
        .and_then(|r| r.split('\t').nth(1))
        .and_then(|t| t.trim().parse::<f64>().ok())
        .filter(|t| t.is_finite())
        .unwrap_or(0.0)
}

/// Parses TRC text; `path` names the file in errors.
pub fn parse_trc(text: &str, path: &Path) -> Result<Take> {
    parse_trc_with(text, path, &ReadOptions::default())
}

/// Parses TRC text with explicit options. Damage that can be read past (short rows, bad or
/// infinite fields, zeros, a frame count that disagrees) becomes missing samples and one
/// warning per kind in `Take::warnings`.
pub fn parse_trc_with(text: &str, path: &Path, opts: &ReadOptions) -> Result<Take> {
    let lines: Vec<&str> = text.lines().collect();
    let line = |i: usize| {
        lines.get(i).copied().ok_or_else(|| {
            Error::format(
                path,
                format!("line {}", i + 1),
                "file ends inside the TRC header",
            )
        })
    };
    if !line(0)?.starts_with("PathFileType") {
        return Err(Error::format(
            path,
            "line 1",
            "not a TRC file (expected 'PathFileType')",
        ));
    }
    let keys: Vec<&str> = line(1)?.split('\t').map(str::trim).collect();
    let values: Vec<&str> = line(2)?.split('\t').map(str::trim).collect();
    let header = |key: &str| -> Result<&str> {
        keys.iter()
            .position(|k| k.eq_ignore_ascii_case(key))
            .and_then(|i| values.get(i).copied())
            .ok_or_else(|| Error::format(path, format!("line 2: {key}"), "header field missing"))
    };
    let rate_hz: f64 = header("DataRate")?
        .parse()
        .ok()
        .filter(|r: &f64| r.is_finite() && *r > 0.0)
        .ok_or_else(|| Error::format(path, "line 3: DataRate", "not a positive number"))?;
    let declared_markers: usize = header("NumMarkers")?
        .parse()
        .map_err(|_| Error::format(path, "line 3: NumMarkers", "not a whole number"))?;
    let units_text = header("Units")?;
    let units = Units::parse(units_text).ok_or_else(|| {
        Error::format(
            path,
            "line 3: Units",
            format!("unknown unit '{units_text}'"),
        )
    })?;
    let first_frame: u32 = header("OrigDataStartFrame")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);

    let labels: Vec<String> = line(3)?
        .split('\t')
        .skip(2)
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect();
    if labels.len() != declared_markers {
        return Err(Error::format(
            path,
            "line 4: marker labels",
            format!(
                "{} labels but NumMarkers is {declared_markers}",
                labels.len()
            ),
        ));
    }
    if let Some((label, a, b)) = super::take::duplicate_label(&labels) {
        return Err(Error::format(
            path,
            "line 4: marker labels",
            format!("'{label}' labels markers {} and {}", a + 1, b + 1),
        ));
    }
    let scale = units.to_metres();
    let width = 2 + 3 * labels.len();
    let mut positions = Vec::new();
    let mut damage = Damage::default();
    let mut rows = 0usize;
    // Rows are placed by their Frame# (the first row's number is frame 0 of the take): frames a
    // file skips are read as missing samples, a number that does not rise is refused.
    let mut numbered: Option<(u64, u64)> = None;
    let t0 = t_of_first(&lines);
    for (i, row) in lines.iter().enumerate().skip(5) {
        if row.trim().is_empty() {
            continue;
        }
        rows += 1;
        let fields: Vec<&str> = row.split('\t').collect();
        if fields.len() == 1 && row.split_whitespace().count() > 1 {
            return Err(Error::format(
                path,
                format!("line {}", i + 1),
                "the fields are separated by spaces; a TRC separates them by tabs",
            ));
        }
        if let Ok(n) = fields[0].trim().parse::<i64>() {
            if n < 0 {
                return Err(Error::format(
                    path,
                    format!("line {}: Frame#", i + 1),
                    format!("{n}: frame numbers are 0 or more"),
                ));
            }
        }
        match fields[0].trim().parse::<u64>() {
            Ok(n) => {
                let before = numbered.map(|(_, last)| last);
                let (first, last) = *numbered.get_or_insert((n, n.wrapping_sub(1)));
                if before.is_some_and(|last| n <= last) {
                    return Err(Error::format(
                        path,
                        format!("line {}: Frame#", i + 1),
                        format!("frame {n} after frame {last}: rows out of order or repeated"),
                    ));
                }
                let skipped = n.saturating_sub(last.wrapping_add(1)) as usize;
                if skipped > 0 {
                    // A jump far past what the file holds is damage, not a gap to fill.
                    if skipped > MAX_SKIPPED_FRAMES.max(4 * rows) {
                        return Err(Error::format(
                            path,
                            format!("line {}: Frame#", i + 1),
                            format!("frame {n} after frame {last}: {skipped} frames skipped"),
                        ));
                    }
                    damage.note("frames skipped by Frame#, read as missing samples", || {
                        format!("line {}: frames {}–{} absent", i + 1, last + 1, n - 1)
                    });
                    positions.extend(std::iter::repeat_n([f64::NAN; 3], skipped * labels.len()));
                }
                numbered = Some((first, n));
                if let Ok(t) = fields.get(1).map_or("", |f| f.trim()).parse::<f64>() {
                    let expected = (n - first) as f64 / rate_hz + t0;
                    if !((t - expected).abs() <= 0.5 / rate_hz) {
                        damage.note(
                            "Time disagrees with Frame# and DataRate (rows placed by Frame#)",
                            || {
                                format!(
                                    "line {}: Time {t} s, frame {n} is at {expected:.6} s",
                                    i + 1
                                )
                            },
                        );
                    }
                }
            }
            Err(_) => {
                damage.note("rows without a Frame#, placed in file order", || {
                    format!("line {}: Frame# '{}'", i + 1, fields[0].trim())
                });
                // The next frame: a numbered row after it counts from here.
                if let Some((first, last)) = numbered {
                    numbered = Some((first, last + 1));
                }
            }
        }
        if fields.len() > width && fields[width..].iter().any(|f| !f.trim().is_empty()) {
            return Err(Error::format(
                path,
                format!("line {}", i + 1),
                format!("{} columns, expected {width}", fields.len()),
            ));
        }
        if fields.len() < width {
            damage.note("short rows, their missing fields read as missing", || {
                format!("line {}: {} of {width} columns", i + 1, fields.len())
            });
        }
        let field = |col: usize| fields.get(col).copied().unwrap_or("");
        for m in 0..labels.len() {
            let col = 2 + 3 * m;
            positions.push(read_sample(
                [field(col), field(col + 1), field(col + 2)],
                scale,
                opts.keep_zeros,
                true,
                &mut damage,
                |k| format!("line {}, column {} ({})", i + 1, col + k + 1, labels[m]),
            ));
        }
    }
    let mut warnings = damage.lines(path);
    if let Some(declared) = header("NumFrames")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    {
        if declared != rows {
            warnings.push(format!(
                "{}: the header's NumFrames is {declared} but {rows} frame rows were read",
                path.display()
            ));
        }
    }
    let mut take = Take::new(labels, rate_hz, positions)
        .map_err(|e| Error::format(path, "data", e.to_string()))?;
    // The rows' own numbering where they have one (a writer keeps it); else the header's.
    take.first_frame = numbered
        .and_then(|(first, _)| u32::try_from(first).ok())
        .unwrap_or(first_frame);
    take.source_units = units;
    take.warnings = warnings;
    Ok(take)
}

/// Writes a take as TRC in millimetres.
pub fn write_trc(take: &Take, path: &Path) -> Result<()> {
    write_trc_in(take, path, Units::Millimetres)
}

/// Writes a take as TRC in the given unit.
pub fn write_trc_in(take: &Take, path: &Path, units: Units) -> Result<()> {
    write_encoded(take, path, units, "\t\t\t")
}

/// Writes a take as TRC in millimetres with lost samples as 0 0 0, as Vicon-era exporters and
/// the thesis' data do (for making raw takes to test cleaning on).
pub fn write_trc_zeros(take: &Take, path: &Path) -> Result<()> {
    write_encoded(take, path, Units::Millimetres, "\t0\t0\t0")
}

fn write_encoded(take: &Take, path: &Path, units: Units, missing: &str) -> Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    crate::io::write_atomic(
        path,
        encode_trc_with(take, &name, units, missing).as_bytes(),
    )
}

/// Encodes a take as TRC text; missing samples are empty fields.
pub fn encode_trc(take: &Take, file_name: &str, units: Units) -> String {
    encode_trc_with(take, file_name, units, "\t\t\t")
}

fn encode_trc_with(take: &Take, file_name: &str, units: Units, missing: &str) -> String {
    let (frames, markers) = (take.frames(), take.markers());
    let mut s = String::with_capacity(64 + frames * (16 + markers * 36));
    let _ = writeln!(s, "PathFileType\t4\t(X/Y/Z)\t{file_name}");
    let _ = writeln!(s, "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames");
    let _ = writeln!(
        s,
        "{r}\t{r}\t{frames}\t{markers}\t{u}\t{r}\t{f}\t{frames}",
        r = take.rate_hz,
        u = units.symbol(),
        f = take.first_frame
    );
    s.push_str("Frame#\tTime");
    for l in &take.labels {
        let _ = write!(s, "\t{l}\t\t");
    }
    s.push_str("\n\t");
    for m in 1..=markers {
        let _ = write!(s, "\tX{m}\tY{m}\tZ{m}");
    }
    s.push_str("\n\n");
    let inv = 1.0 / units.to_metres();
    for f in 0..frames {
        let _ = write!(
            s,
            "{}\t{:.6}",
            take.first_frame as usize + f,
            f as f64 / take.rate_hz
        );
        for p in take.frame(f) {
            if p.iter().all(|v| v.is_finite()) {
                // 9 decimals in mm keep well below f64 round-off of the metre values we read.
                let _ = write!(
                    s,
                    "\t{:.9}\t{:.9}\t{:.9}",
                    p[0] * inv,
                    p[1] * inv,
                    p[2] * inv
                );
            } else {
                s.push_str(missing);
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Take {
        let mut t = Take::new(
            vec!["A".into(), "B c".into()],
            60.0,
            vec![
                [0.01, 0.02, 0.03],
                [f64::NAN; 3],
                [0.011, 0.021, -0.031],
                [0.5, 0.25, 0.125],
            ],
        )
        .unwrap();
        t.first_frame = 1;
        t
    }

    #[test]
    fn roundtrip_keeps_values_labels_and_gaps() {
        let t = sample();
        for units in [Units::Millimetres, Units::Centimetres, Units::Metres] {
            let text = encode_trc(&t, "x.trc", units);
            let back = parse_trc(&text, Path::new("x.trc")).unwrap();
            assert_eq!(back.labels, t.labels);
            assert_eq!(back.frames(), 2);
            assert_eq!(back.source_units, units);
            assert!(back.is_missing(0, 1));
            for (a, b) in back.samples().iter().zip(t.samples()) {
                for k in 0..3 {
                    assert!((a[k] - b[k]).abs() < 1e-9 || (a[k].is_nan() && b[k].is_nan()));
                }
            }
        }
    }

    #[test]
    fn bad_headers_and_numbers_name_the_place() {
        let good = encode_trc(&sample(), "x.trc", Units::Millimetres);
        let p = Path::new("x.trc");
        let unknown_unit = good.replacen("\tmm\t", "\tfurlong\t", 1);
        let e = parse_trc(&unknown_unit, p).unwrap_err().to_string();
        assert!(e.contains("x.trc") && e.contains("Units"), "{e}");
        // Damage that can be read past is missing samples and one warning per kind.
        let bad_number = good.replacen("10.000000000", "1o.0", 1);
        let t = parse_trc(&bad_number, p).unwrap();
        assert!(t.is_missing(0, 0));
        let w = t.warnings.join("\n");
        assert!(
            w.contains("x.trc") && w.contains("line 7") && w.contains("column 3"),
            "{w}"
        );
        let infinite = good.replacen("10.000000000", "inf", 1);
        assert!(parse_trc(&infinite, p).unwrap().warnings[0].contains("infinite"));
        // Lost samples written as 0 0 0 are missing unless kept.
        let zeros = encode_trc_with(&sample(), "x.trc", Units::Millimetres, "\t0\t0\t0");
        let t = parse_trc(&zeros, p).unwrap();
        assert!(
            t.is_missing(0, 1) && t.warnings[0].contains("0 0 0"),
            "{:?}",
            t.warnings
        );
        let kept = parse_trc_with(&zeros, p, &ReadOptions { keep_zeros: true }).unwrap();
        assert_eq!(kept.position(0, 1), [0.0; 3]);
        // A header frame count that disagrees with the rows is said.
        let short: String = good.lines().take(6).map(|l| format!("{l}\n")).collect();
        let t = parse_trc(&short, p).unwrap();
        assert!(
            t.warnings.iter().any(|w| w.contains("NumFrames is 2")),
            "{:?}",
            t.warnings
        );
        let wrong_count = good.replacen("\t2\tmm", "\t3\tmm", 1);
        assert!(parse_trc(&wrong_count, p)
            .unwrap_err()
            .to_string()
            .contains("NumMarkers"));
        for cut in (0..good.len()).step_by(7) {
            let _ = parse_trc(&good[..cut], p); // must not panic
        }
    }
}
