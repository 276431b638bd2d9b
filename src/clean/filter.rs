//! Zero-phase Butterworth low-pass (thesis §7.3: the cleaned trajectories are smoothed before the
//! head motion is removed). Design and filtering follow SciPy step by step (`signal.butter`,
//! `lfilter_zi`, `filtfilt` with its defaults) so results match it to rounding.

use crate::error::{Error, Result};
use crate::mocap::{Provenance, Take};
use nalgebra::{Complex, DMatrix, DVector};
use std::f64::consts::PI;

/// The default (ARCHITECTURE.md "Conventions"): order 2, cut-off 0.08 of Nyquist (2.4 Hz at 60 Hz).
pub const DEFAULT_ORDER: usize = 2;
/// The default normalised cut-off (0.08 of Nyquist).
pub const DEFAULT_WN: f64 = 0.08;

/// Highest supported order: beyond it the transfer-function (b, a) form loses precision.
pub const MAX_ORDER: usize = 8;

type C = Complex<f64>;

/// Checks a low-pass design before use: order 1..=8, `wn` strictly inside (0, 1).
pub fn validate_design(order: usize, wn: f64) -> Result<()> {
    if !(1..=MAX_ORDER).contains(&order) {
        return Err(Error::invalid_field(
            "filter",
            "order",
            format!("low-pass order {order} is outside 1..={MAX_ORDER}"),
        ));
    }
    if !(wn > 0.0 && wn < 1.0) {
        return Err(Error::invalid_field(
            "filter",
            "wn",
            format!(
                "low-pass cut-off {wn} must lie strictly between 0 and 1 (fraction of Nyquist)"
            ),
        ));
    }
    Ok(())
}

/// `scipy.signal.butter(order, wn)` for a digital low-pass: (b, a), `a[0] = 1`.
/// Returns empty vectors for a design [`validate_design`] rejects.
pub fn butter_lowpass(order: usize, wn: f64) -> (Vec<f64>, Vec<f64>) {
    if validate_design(order, wn).is_err() {
        return (Vec::new(), Vec::new());
    }
    let n = order as f64;
    // buttap: poles on the left unit half-circle; m = 0 gives the exactly real pole.
    let poles: Vec<C> = (0..order)
        .map(|i| {
            let m = -(n - 1.0) + 2.0 * i as f64;
            -C::from_polar(1.0, PI * m / (2.0 * n))
        })
        .collect();
    // Pre-warp with fs = 2 as scipy does: warped = 2 fs tan(pi wn / fs).
    let fs = 2.0;
    let warped = 2.0 * fs * (PI * wn / fs).tan();
    // lp2lp_zpk: no zeros, k = warped^order.
    let poles: Vec<C> = poles.iter().map(|p| *p * warped).collect();
    let k = warped.powi(order as i32);
    // bilinear_zpk: poles (fs2 + p)/(fs2 - p), all zeros at -1, k * real(1 / prod(fs2 - p)).
    let fs2 = 2.0 * fs;
    let z_poles: Vec<C> = poles.iter().map(|p| (fs2 + *p) / (fs2 - *p)).collect();
    let denom = poles
        .iter()
        .fold(C::new(1.0, 0.0), |acc, p| acc * (fs2 - *p));
    let k = k * (C::new(1.0, 0.0) / denom).re;
    let zeros = vec![C::new(-1.0, 0.0); order];
    let b = poly(&zeros).into_iter().map(|c| k * c).collect();
    let a = poly(&z_poles);
    (b, a)
}

/// `numpy.poly`: coefficients of prod(x - r), highest power first; real parts, as the roots
/// come in conjugate pairs.
fn poly(roots: &[C]) -> Vec<f64> {
    let mut c = vec![C::new(1.0, 0.0)];
    for r in roots {
        let mut next = vec![C::new(0.0, 0.0); c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i] += *ci;
            next[i + 1] -= *ci * *r;
        }
        c = next;
    }
    c.into_iter().map(|v| v.re).collect()
}

/// Normalises by `a[0]` and pads both to the same length; None for unusable coefficients.
fn normalise(b: &[f64], a: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
    let a0 = *a.first()?;
    if b.is_empty() || a0 == 0.0 || !a0.is_finite() {
        return None;
    }
    let n = a.len().max(b.len());
    let mut bn: Vec<f64> = b.iter().map(|v| v / a0).collect();
    let mut an: Vec<f64> = a.iter().map(|v| v / a0).collect();
    bn.resize(n, 0.0);
    an.resize(n, 0.0);
    Some((bn, an))
}

/// `scipy.signal.lfilter_zi`: the steady state of a unit step, solving (I - Aᵀ) zi = B.
pub fn lfilter_zi(b: &[f64], a: &[f64]) -> Option<Vec<f64>> {
    let (b, a) = normalise(b, a)?;
    let n = a.len();
    if n < 2 {
        return Some(Vec::new());
    }
    let m = n - 1;
    // companion(a).T has -a[1..] in its first column and ones on the superdiagonal.
    let mut i_minus_a = DMatrix::<f64>::identity(m, m);
    for r in 0..m {
        i_minus_a[(r, 0)] += a[r + 1];
        if r + 1 < m {
            i_minus_a[(r, r + 1)] -= 1.0;
        }
    }
    let rhs = DVector::from_iterator(m, (0..m).map(|i| b[i + 1] - a[i + 1] * b[0]));
    let zi = i_minus_a.lu().solve(&rhs)?;
    Some(zi.iter().copied().collect())
}

/// `scipy.signal.lfilter` (direct form II transposed) with initial state `zi`.
fn lfilter(b: &[f64], a: &[f64], x: &[f64], zi: &[f64]) -> Vec<f64> {
    let n = b.len();
    let mut z = zi.to_vec();
    x.iter()
        .map(|&xn| {
            let yn = z.first().copied().unwrap_or(0.0) + b[0] * xn;
            for k in 0..n.saturating_sub(2) {
                z[k] = z[k + 1] + xn * b[k + 1] - yn * a[k + 1];
            }
            if n >= 2 {
                z[n - 2] = xn * b[n - 1] - yn * a[n - 1];
            }
            yn
        })
        .collect()
}

/// Pad length `filtfilt` uses by default: 3 × max(len(a), len(b)).
pub fn default_padlen(b: &[f64], a: &[f64]) -> usize {
    3 * a.len().max(b.len())
}

/// `scipy.signal.filtfilt(b, a, x)` with its defaults (odd extension by `padlen`, initial
/// conditions from `lfilter_zi` scaled by the first sample in each direction). None where scipy
/// raises: `x.len() <= padlen`, or empty / `a[0] = 0` coefficients.
pub fn filtfilt(b: &[f64], a: &[f64], x: &[f64]) -> Option<Vec<f64>> {
    let edge = default_padlen(b, a);
    let (b, a) = normalise(b, a)?;
    if x.len() <= edge {
        return None;
    }
    let zi = lfilter_zi(&b, &a)?;
    let (first, last) = (x[0], x[x.len() - 1]);
    // odd_ext: point reflection about the end samples.
    let mut ext = Vec::with_capacity(x.len() + 2 * edge);
    ext.extend((1..=edge).rev().map(|i| 2.0 * first - x[i]));
    ext.extend_from_slice(x);
    ext.extend((1..=edge).map(|i| 2.0 * last - x[x.len() - 1 - i]));

    let scaled = |s: f64| zi.iter().map(|z| z * s).collect::<Vec<f64>>();
    let forward = lfilter(&b, &a, &ext, &scaled(ext[0]));
    let mut rev: Vec<f64> = forward.into_iter().rev().collect();
    let y0 = rev[0];
    rev = lfilter(&b, &a, &rev, &scaled(y0));
    rev.reverse();
    Some(rev[edge..rev.len() - edge].to_vec())
}

/// What [`lowpass_take`] did. A run is one marker's stretch of consecutive present samples
/// (its three axes are filtered together).
#[derive(Debug, Clone, serde::Serialize)]
pub struct FilterReport {
    /// Butterworth order.
    pub order: usize,
    /// Normalised cut-off, a fraction of Nyquist in (0, 1).
    pub wn: f64,
    /// Runs long enough to be filtered.
    pub runs_filtered: usize,
    /// Runs no longer than filtfilt's pad length (or every run, for a rejected design): left as
    /// they were.
    pub runs_too_short: usize,
}

/// Low-passes every marker over each run of present samples separately, so gaps stay gaps and
/// never leak into neighbouring samples. Measured (and merged) samples become `Filtered`; filled
/// samples keep their provenance: they change value but were synthetic already. Call
/// [`validate_design`] first: a rejected design filters nothing.
pub fn lowpass_take(take: &mut Take, order: usize, wn: f64) -> FilterReport {
    let (b, a) = butter_lowpass(order, wn);
    let mut report = FilterReport {
        order,
        wn,
        runs_filtered: 0,
        runs_too_short: 0,
    };
    let frames = take.frames();
    for marker in 0..take.markers() {
        let present = |f: usize| !take.is_missing(f, marker);
        let mut runs = Vec::new();
        let mut f = 0;
        while f < frames {
            if !present(f) {
                f += 1;
                continue;
            }
            let start = f;
            while f < frames && present(f) {
                f += 1;
            }
            runs.push(start..f);
        }
        for run in runs {
            let axes: Option<Vec<Vec<f64>>> = (0..3)
                .map(|k| {
                    let x: Vec<f64> = run.clone().map(|f| take.position(f, marker)[k]).collect();
                    filtfilt(&b, &a, &x)
                })
                .collect();
            let Some(axes) = axes else {
                report.runs_too_short += 1;
                continue;
            };
            for (i, f) in run.enumerate() {
                let provenance = match take.provenance(f, marker) {
                    Provenance::Measured | Provenance::Merged => Provenance::Filtered,
                    other => other,
                };
                let p = [axes[0][i], axes[1][i], axes[2][i]];
                take.set(f, marker, Some(p), provenance);
            }
            report.runs_filtered += 1;
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture() -> serde_json::Value {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/clean/filtfilt_cheeks_mouth_lend.json"
        );
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    fn floats(v: &serde_json::Value) -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    }

    fn max_diff(x: &[f64], y: &[f64]) -> f64 {
        assert_eq!(x.len(), y.len());
        x.iter()
            .zip(y)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn butter_matches_scipy_coefficients() {
        let fx = fixture();
        let mut designs = vec![(2, 0.08, floats(&fx["b"]), floats(&fx["a"]))];
        for d in fx["designs"].as_array().unwrap() {
            designs.push((
                d["order"].as_u64().unwrap() as usize,
                d["wn"].as_f64().unwrap(),
                floats(&d["b"]),
                floats(&d["a"]),
            ));
        }
        for (order, wn, b, a) in designs {
            let (gb, ga) = butter_lowpass(order, wn);
            assert!(max_diff(&gb, &b) < 1e-12, "b order {order} wn {wn}: {gb:?}");
            assert!(max_diff(&ga, &a) < 1e-12, "a order {order} wn {wn}: {ga:?}");
            // Unit gain at DC.
            let dc = gb.iter().sum::<f64>() / ga.iter().sum::<f64>();
            assert!((dc - 1.0).abs() < 1e-9, "dc gain {dc}");
        }
        assert_eq!(butter_lowpass(0, 0.1), (vec![], vec![]));
        assert_eq!(butter_lowpass(2, 1.0), (vec![], vec![]));
        assert!(validate_design(2, f64::NAN).is_err());
        assert!(validate_design(9, 0.1).is_err());
    }

    #[test]
    fn filtfilt_matches_scipy_on_a_real_trajectory() {
        let fx = fixture();
        let (b, a) = butter_lowpass(DEFAULT_ORDER, DEFAULT_WN);
        let mut worst = 0.0f64;
        for axis in ["x", "y", "z"] {
            let x = floats(&fx["input"][axis]);
            let expected = floats(&fx["expected"][axis]);
            assert_eq!(x.len(), 1499);
            let y = filtfilt(&b, &a, &x).unwrap();
            worst = worst.max(max_diff(&y, &expected));
        }
        eprintln!("filtfilt vs scipy: max |diff| = {worst:e} m");
        assert!(worst < 1e-9, "{worst}");
    }

    #[test]
    fn short_input_and_bad_coefficients_give_none() {
        let (b, a) = butter_lowpass(2, 0.08);
        assert_eq!(default_padlen(&b, &a), 9);
        assert!(filtfilt(&b, &a, &[1.0; 9]).is_none());
        assert!(filtfilt(&b, &a, &[1.0; 10]).is_some());
        assert!(filtfilt(&b, &[0.0, 1.0], &[1.0; 20]).is_none());
        assert!(filtfilt(&[], &a, &[1.0; 20]).is_none());
        assert!(filtfilt(&b, &[], &[1.0; 20]).is_none());
    }

    #[test]
    fn constant_signal_is_unchanged() {
        for (order, wn) in [(1, 0.5), (2, 0.08), (4, 0.2), (8, 0.3)] {
            let (b, a) = butter_lowpass(order, wn);
            let x = vec![0.8371; 200];
            let y = filtfilt(&b, &a, &x).unwrap();
            assert!(
                max_diff(&x, &y) < 1e-12,
                "order {order}: {}",
                max_diff(&x, &y)
            );
        }
    }

    #[test]
    fn lowpass_take_filters_runs_separately_and_keeps_gaps() {
        let frames = 120;
        let mut positions = Vec::new();
        for f in 0..frames {
            let t = f as f64;
            let wiggle = [t.sin() * 0.01 + t * 0.001, 0.2, (0.3 * t).cos()];
            let second = if (40..44).contains(&f) || f >= 115 {
                [f64::NAN; 3]
            } else {
                [0.5 + 0.002 * t, (0.7 * t).sin(), 1.0]
            };
            positions.push(wiggle);
            positions.push(second);
        }
        let mut take = Take::new(vec!["a".into(), "b".into()], 60.0, positions).unwrap();
        take.set(10, 0, Some([0.0, 0.2, 1.0]), Provenance::FilledLinear);
        let before = take.clone();
        let report = lowpass_take(&mut take, 2, 0.08);
        // a: one run; b: frames 0..40 and 44..115 filtered.
        assert_eq!(report.runs_filtered, 3);
        assert_eq!(report.runs_too_short, 0);
        for f in (40..44).chain(115..frames) {
            assert!(take.is_missing(f, 1));
            assert!(take.position(f, 1).iter().all(|v| v.is_nan()));
        }
        assert_eq!(take.provenance(10, 0), Provenance::FilledLinear);
        assert_eq!(take.provenance(11, 0), Provenance::Filtered);
        assert_eq!(take.provenance(50, 1), Provenance::Filtered);
        // Each run equals filtfilt of that run alone.
        let (b, a) = butter_lowpass(2, 0.08);
        for run in [0..40usize, 44..115] {
            for k in 0..3 {
                let x: Vec<f64> = run.clone().map(|f| before.position(f, 1)[k]).collect();
                let y = filtfilt(&b, &a, &x).unwrap();
                let got: Vec<f64> = run.clone().map(|f| take.position(f, 1)[k]).collect();
                assert_eq!(got, y);
            }
        }
        // A run of 9 samples (= padlen) is too short and left alone.
        let mut short = Take::new(vec!["a".into()], 60.0, vec![[1.0, 2.0, 3.0]; 9]).unwrap();
        let r = lowpass_take(&mut short, 2, 0.08);
        assert_eq!((r.runs_filtered, r.runs_too_short), (0, 1));
        assert_eq!(short.provenance(0, 0), Provenance::Measured);
    }
}
