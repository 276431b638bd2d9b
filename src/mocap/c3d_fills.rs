//! Long gap fills in a C3D file. C3D's residual word marks a sample that was not measured with
//! 0, short fills and filtering alike; which gaps were filled past `long_gap_s` travels in a
//! MARKERSKIN parameter group instead, as (point, first frame, last frame) ranges.

use super::params::Parameters;
use crate::mocap::{Provenance, Take};
use std::path::Path;

/// Runs of `FilledLong` samples as (1-based point, first frame, last frame).
pub(super) fn long_fill_runs(take: &Take) -> Vec<[f32; 3]> {
    let mut runs = Vec::new();
    for m in 0..take.markers() {
        let mut start = None;
        for f in 0..=take.frames() {
            let long = f < take.frames() && take.provenance(f, m) == Provenance::FilledLong;
            match (long, start) {
                (true, None) => start = Some(f),
                (false, Some(s)) => {
                    runs.push([(m + 1) as f32, s as f32, (f - 1) as f32]);
                    start = None;
                }
                _ => {}
            }
        }
    }
    runs
}

/// Marks the samples of MARKERSKIN:LONG_FILLS* ranges `FilledLong`; a range that does not fit
/// the take is a warning, not a guess.
pub(super) fn read_long_fills(params: &Parameters, take: &mut Take, path: &Path) {
    for i in 1.. {
        let name = if i == 1 {
            "LONG_FILLS".to_string()
        } else {
            format!("LONG_FILLS{i}")
        };
        let Some(values) = params.floats("MARKERSKIN", &name) else {
            break;
        };
        for t in values.chunks(3) {
            let ok = t.len() == 3 && t.iter().all(|v| v.fract() == 0.0 && *v >= 0.0);
            let (m, a, b) = if ok {
                (t[0] as usize, t[1] as usize, t[2] as usize)
            } else {
                (0, 1, 0)
            };
            if m == 0 || m > take.markers() || a > b || b >= take.frames() {
                take.warnings.push(format!(
                    "{}: MARKERSKIN:{name} range {t:?} does not fit {} points × {} frames; ignored",
                    path.display(),
                    take.markers(),
                    take.frames()
                ));
                continue;
            }
            for f in a..=b {
                if !take.is_missing(f, m - 1) {
                    let p = take.position(f, m - 1);
                    take.set(f, m - 1, Some(p), Provenance::FilledLong);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{encode_c3d, parse_c3d};
    use super::*;

    #[test]
    fn long_fills_survive_a_c3d_round_trip_and_bad_ranges_warn() {
        let p = (0..40 * 3)
            .map(|i| [0.1 + i as f64 * 1e-3, 0.2, 0.3])
            .collect();
        let mut take = Take::new(vec!["a".into(), "b".into(), "c".into()], 60.0, p).unwrap();
        for f in (5..=20).chain(30..=35) {
            let q = take.position(f, 1);
            take.set(f, 1, Some(q), Provenance::FilledLong);
        }
        let q = take.position(8, 2);
        take.set(8, 2, Some(q), Provenance::FilledRigid);
        assert_eq!(
            long_fill_runs(&take),
            vec![[2.0, 5.0, 20.0], [2.0, 30.0, 35.0]]
        );
        let path = Path::new("long.c3d");
        let back = parse_c3d(&encode_c3d(&take).unwrap(), path).unwrap();
        for f in 0..40 {
            for m in 0..3 {
                let long = take.provenance(f, m) == Provenance::FilledLong;
                assert_eq!(
                    back.provenance(f, m) == Provenance::FilledLong,
                    long,
                    "{f} {m}"
                );
            }
        }
        assert!(back.warnings.is_empty(), "{:?}", back.warnings);
        // A range past the take's frames is named, not applied.
        let mut short = take.clone();
        short.set(39, 0, Some([0.1, 0.2, 0.3]), Provenance::FilledLong);
        let mut bytes = encode_c3d(&short).unwrap();
        let at = bytes
            .windows(4)
            .rposition(|w| w == 39.0f32.to_le_bytes())
            .unwrap();
        bytes[at..at + 4].copy_from_slice(&400.0f32.to_le_bytes());
        let back = parse_c3d(&bytes, path).unwrap();
        assert_eq!(back.warnings.len(), 1, "{:?}", back.warnings);
        assert!(
            back.warnings[0].contains("LONG_FILLS"),
            "{}",
            back.warnings[0]
        );
    }
}
