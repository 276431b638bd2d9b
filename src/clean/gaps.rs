//! Gap filling (thesis §7.3.1 "Fill Gaps"): a missing stretch of a marker is rebuilt from the
//! motion of 3–10 neighbours within a radius, so that as much recorded motion as possible ends
//! up in the fill. With at least three neighbours the marker moves with their rigid motion
//! (SVD/Kabsch fit \[AHB87\]); with one or two it moves by their average displacement; with none
//! it is interpolated linearly. Leading and trailing gaps are extrapolated from the one good end
//! the same way, and held at it only when no neighbour exists.

use super::neighbours::{neighbours, per_frame_neighbours, pos, rigid_ok, Scratch};
use super::pattern::{learn_gap, Span};
use crate::mocap::{Provenance, Take};
use glam::{DMat3, DVec3};

/// Options of [`fill_gaps`].
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct FillOptions {
    /// Fewest neighbours for a rigid fit (the SVD needs three, §7.3.1).
    pub min_neighbours: usize,
    /// Most neighbours considered, nearest first.
    pub max_neighbours: usize,
    /// Neighbours must lie within this distance of the marker at the anchor frame.
    pub radius_m: f64,
    /// Longer gaps stay missing and are reported (default: no limit, every frame usable).
    pub max_gap_s: f64,
    /// Gaps longer than this are filled too but flagged `FilledLong` per sample and `long` in
    /// the report.
    pub long_gap_s: f64,
}

impl Default for FillOptions {
    fn default() -> Self {
        FillOptions {
            min_neighbours: 3,
            max_neighbours: 10,
            radius_m: 0.05,
            max_gap_s: f64::INFINITY,
            long_gap_s: 1.0,
        }
    }
}

/// One filled gap.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Fill {
    /// Label of the filled marker.
    pub marker: String,
    /// First missing frame of the gap (0-based).
    pub first_frame: usize,
    /// Inclusive.
    pub last_frame: usize,
    /// "rigid", "rigid-per-frame", "neighbours", "linear", "hold" or "pattern".
    pub method: String,
    /// Labels of the neighbours found for the fill, nearest first; empty when there were none.
    pub neighbours: Vec<String>,
    /// Longer than `long_gap_s`: its samples are `FilledLong`.
    pub long: bool,
}

/// A gap left missing.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Gap {
    /// Label of the marker.
    pub marker: String,
    /// First missing frame of the gap (0-based).
    pub first_frame: usize,
    /// Inclusive.
    pub last_frame: usize,
    /// Why the gap was not filled.
    pub reason: String,
}

/// What [`fill_gaps`] did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct FillReport {
    /// Every gap filled, by marker then frame.
    pub fills: Vec<Fill>,
    /// Gaps left missing.
    pub unresolved: Vec<Gap>,
}

impl FillReport {
    /// Number of samples filled.
    pub fn filled_samples(&self) -> usize {
        self.fills
            .iter()
            .map(|f| f.last_frame + 1 - f.first_frame)
            .sum()
    }
}

/// How an interior gap combines the two good ends.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Ends {
    /// As the thesis: move the last good sample with the neighbours, forwards only.
    /// Kept for the measurement below.
    #[cfg_attr(not(test), allow(dead_code))]
    Forward,
    /// Also move the next good sample backwards and blend the two linearly across the gap, so
    /// the fill meets the marker at both ends. Measured on the three bundled takes, 4 seeds,
    /// ~10 % dropped (test `blending_both_ends_beats_forward_only`): RMS 0.78 → 0.40 mm for
    /// gaps ≤ 250 ms, 1.66 → 1.05 mm for 250–500 ms, 2.13 → 1.28 mm beyond. Blend wins.
    Blend,
}

const ENDS: Ends = Ends::Blend;

/// Fills every missing gap that can be filled; returns what was done and what was left.
/// Measured (and merged or filtered) samples are never changed.
pub fn fill_gaps(take: &mut Take, opts: &FillOptions) -> FillReport {
    fill_with(take, opts, ENDS, true)
}

#[derive(Clone, Copy, PartialEq)]
enum Method {
    Rigid,
    /// Too few neighbours are tracked through the whole gap (overlapping dropouts): each frame
    /// takes the neighbours present at it and at the good end.
    RigidPerFrame,
    Neighbours,
    Linear,
    Hold,
    /// Rigid, plus what the marker's relation to its neighbours' deformation predicts.
    Pattern,
}

impl Method {
    fn name(self) -> &'static str {
        match self {
            Method::Rigid => "rigid",
            Method::RigidPerFrame => "rigid-per-frame",
            Method::Neighbours => "neighbours",
            Method::Linear => "linear",
            Method::Hold => "hold",
            Method::Pattern => "pattern",
        }
    }
    fn provenance(self) -> Provenance {
        match self {
            Method::Rigid | Method::RigidPerFrame => Provenance::FilledRigid,
            Method::Neighbours => Provenance::FilledNeighbours,
            Method::Linear => Provenance::FilledLinear,
            Method::Hold => Provenance::FilledHold,
            Method::Pattern => Provenance::FilledPattern,
        }
    }
}

/// `learn`: pattern-fill where the take allows (off only to measure the rigid fill alone).
fn fill_with(take: &mut Take, opts: &FillOptions, ends: Ends, learn: bool) -> FillReport {
    let mut report = FillReport::default();
    let (nf, nm) = (take.frames(), take.markers());
    if nf == 0 || nm == 0 {
        return report;
    }
    // Usable samples, frozen before filling: neighbours are only markers tracked through the
    // gap (thesis: "only considers markers ... which show a coherent trajectory"), and the
    // result does not depend on the order gaps are filled in.
    let good: Vec<bool> = take
        .provenances()
        .iter()
        .zip(take.samples())
        .map(|(p, s)| *p != Provenance::Missing && s.iter().all(|v| v.is_finite()))
        .collect();
    let mut gaps = Vec::new();
    for m in 0..nm {
        let mut f = 0;
        while f < nf {
            if good[f * nm + m] {
                f += 1;
                continue;
            }
            let a = f;
            while f < nf && !good[f * nm + m] {
                f += 1;
            }
            gaps.push((m, a, f - 1));
        }
    }
    // Scratch reused across gaps: no allocation per frame.
    let mut scratch = Scratch::default();
    let mut per_frame = Scratch::default();
    for (m, a, b) in gaps {
        let label = take.labels[m].clone();
        let len = b + 1 - a;
        let unresolved = |reason: String| Gap {
            marker: label.clone(),
            first_frame: a,
            last_frame: b,
            reason,
        };
        let prev = a.checked_sub(1);
        let next = (b + 1 < nf).then_some(b + 1);
        if prev.is_none() && next.is_none() {
            report
                .unresolved
                .push(unresolved("marker has no usable sample".into()));
            continue;
        }
        let secs = len as f64 / take.rate_hz;
        if !(secs <= opts.max_gap_s) {
            report.unresolved.push(unresolved(format!(
                "gap of {secs:.3} s is longer than max_gap_s {} s",
                opts.max_gap_s
            )));
            continue;
        }
        let anchor = prev.or(next).unwrap_or(0);
        let lo = prev.unwrap_or(a);
        let hi = next.unwrap_or(b);
        neighbours(take, &good, m, (anchor, lo, hi), opts, &mut scratch);
        let k = scratch.near.len();
        let mut method = if k >= opts.min_neighbours.max(3) {
            Method::Rigid
        } else if k > 0 {
            Method::Neighbours
        } else if prev.is_some() && next.is_some() {
            Method::Linear
        } else {
            Method::Hold
        };
        if method == Method::Rigid {
            let ok_prev = prev.is_none_or(|p| rigid_ok(take, &scratch.near, p));
            let ok_next = next.is_none_or(|n| rigid_ok(take, &scratch.near, n));
            if !(ok_prev && ok_next) {
                method = Method::Neighbours; // collinear neighbours: rotation undefined
            }
        }
        if method != Method::Rigid
            && (a..=b).all(|f| {
                [prev, next]
                    .iter()
                    .flatten()
                    .all(|&e| per_frame_neighbours(take, &good, m, e, f, opts, &mut per_frame))
            })
        {
            method = Method::RigidPerFrame;
        }
        // Through a gap the marker moves with the expression too: learnt where it can be. For
        // every gap length: short fills went from 0.4-1.3 to 0.3-0.5 mm RMS.
        let rigid_near = (method == Method::Rigid).then_some(scratch.near.as_slice());
        let span = Span {
            anchor,
            lo,
            hi,
            prev,
            next,
            first: a,
            last: b,
        };
        let learnt = learn
            .then(|| learn_gap(take, &good, m, &span, opts, rigid_near))
            .flatten();
        if learnt.is_some() {
            method = Method::Pattern;
        }
        let long = secs > opts.long_gap_s;
        let prov = if long {
            Provenance::FilledLong
        } else {
            method.provenance()
        };
        for f in a..=b {
            let est = match (prev, next) {
                _ if learnt.is_some() => learnt.as_ref().map_or(DVec3::NAN, |l| l[f - a]),
                (Some(p), Some(n)) if method == Method::Linear => {
                    let w = (f - p) as f64 / (n - p) as f64;
                    lerp(pos(take, p, m), pos(take, n, m), w)
                }
                (Some(p), Some(n)) if method == Method::RigidPerFrame => {
                    let mut at = |e: usize| {
                        per_frame_neighbours(take, &good, m, e, f, opts, &mut per_frame);
                        carry(take, m, e, f, Method::Rigid, &mut per_frame)
                    };
                    let (fwd, bwd) = (at(p), at(n));
                    lerp(fwd, bwd, (f - p) as f64 / (n - p) as f64)
                }
                (Some(e), None) | (None, Some(e)) if method == Method::RigidPerFrame => {
                    per_frame_neighbours(take, &good, m, e, f, opts, &mut per_frame);
                    carry(take, m, e, f, Method::Rigid, &mut per_frame)
                }
                (Some(p), Some(n)) => {
                    let fwd = carry(take, m, p, f, method, &mut scratch);
                    match ends {
                        Ends::Forward => fwd,
                        Ends::Blend => {
                            let bwd = carry(take, m, n, f, method, &mut scratch);
                            lerp(fwd, bwd, (f - p) as f64 / (n - p) as f64)
                        }
                    }
                }
                (Some(e), None) | (None, Some(e)) => match method {
                    Method::Hold | Method::Linear => pos(take, e, m),
                    _ => carry(take, m, e, f, method, &mut scratch),
                },
                (None, None) => continue,
            };
            if take.is_missing(f, m) && est.is_finite() {
                take.set(f, m, Some(est.to_array()), prov);
            }
        }
        report.fills.push(Fill {
            marker: label,
            first_frame: a,
            last_frame: b,
            method: method.name().into(),
            neighbours: scratch
                .near
                .iter()
                .map(|&n| take.labels[n].clone())
                .collect(),
            long,
        });
    }
    report
}

fn lerp(a: DVec3, b: DVec3, w: f64) -> DVec3 {
    a + (b - a) * w
}

/// The marker's position at `f`, carried from its good sample at `from` by its neighbours'
/// motion: rigid (Kabsch) or their mean displacement.
fn carry(take: &Take, m: usize, from: usize, f: usize, method: Method, s: &mut Scratch) -> DVec3 {
    let p0 = pos(take, from, m);
    if method == Method::Rigid {
        s.src.clear();
        s.dst.clear();
        for &n in &s.near {
            s.src.push(pos(take, from, n));
            s.dst.push(pos(take, f, n));
        }
        if let Some((r, t)) = kabsch(&s.src, &s.dst) {
            return r * p0 + t;
        }
    }
    let k = s.near.len().max(1) as f64;
    let shift: DVec3 = s
        .near
        .iter()
        .map(|&n| pos(take, f, n) - pos(take, from, n))
        .sum();
    p0 + shift / k
}

/// The rigid fit of `clean::rigid` (Kabsch/Arun, reflection fixed) as a matrix and translation;
/// None for fewer than three or collinear points.
fn kabsch(src: &[DVec3], dst: &[DVec3]) -> Option<(DMat3, DVec3)> {
    let t = super::rigid::kabsch(src, dst)?;
    Some((DMat3::from_quat(t.rotation), t.translation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    /// Markers on a rigid plate turning about z, plus one far marker with no neighbours.
    fn plate(frames: usize) -> Take {
        let base = [
            [0.0, 0.0, 0.0],
            [0.02, 0.0, 0.0],
            [0.0, 0.02, 0.0],
            [0.02, 0.02, 0.01],
            [0.01, 0.01, 0.02],
            [1.0, 1.0, 1.0],
        ];
        let labels = (0..base.len()).map(|i| format!("m{i}")).collect();
        let mut pos = Vec::new();
        for f in 0..frames {
            let q = DQuat::from_rotation_z(0.01 * f as f64);
            let t = DVec3::new(0.001 * f as f64, 0.0, 0.0);
            for (i, b) in base.iter().enumerate() {
                let mut p = q * DVec3::from_array(*b) + t;
                if i == 5 {
                    p = DVec3::new(1.0, 1.0, 0.002 * f as f64);
                }
                pos.push(p.to_array());
            }
        }
        Take::new(labels, 60.0, pos).unwrap()
    }

    fn holes(t: &mut Take, m: usize, frames: std::ops::RangeInclusive<usize>) {
        for f in frames {
            t.set(f, m, None, Provenance::Missing);
        }
    }

    #[test]
    fn kabsch_recovers_a_rotation() {
        let q = DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.2, 1.1);
        let t = DVec3::new(0.1, -0.2, 0.3);
        let src = [DVec3::X, DVec3::Y, DVec3::Z, DVec3::ONE, DVec3::ZERO];
        let dst: Vec<DVec3> = src.iter().map(|p| q * *p + t).collect();
        let (r, tt) = kabsch(&src, &dst).unwrap();
        assert!(r.abs_diff_eq(DMat3::from_quat(q), 1e-12));
        assert!(tt.abs_diff_eq(t, 1e-12));
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        // Mirrored target: still a proper rotation.
        let mirrored: Vec<DVec3> = src.iter().map(|p| DVec3::new(-p.x, p.y, p.z)).collect();
        let (r, _) = kabsch(&src, &mirrored).unwrap();
        assert!((r.determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn rigid_gaps_are_exact_and_methods_recorded() {
        let clean = plate(40);
        let mut t = clean.clone();
        holes(&mut t, 4, 10..=20); // interior, 4 neighbours
        holes(&mut t, 0, 0..=5); // leading
        holes(&mut t, 1, 30..=39); // trailing
        holes(&mut t, 5, 12..=18); // far marker: no neighbours
        holes(&mut t, 5, 0..=3); // far marker leading: hold
        let r = fill_gaps(&mut t, &FillOptions::default());
        assert!(r.unresolved.is_empty());
        let method = |m: &str, f: usize| {
            r.fills
                .iter()
                .find(|x| x.marker == m && x.first_frame == f)
                .unwrap()
                .method
                .clone()
        };
        assert_eq!(method("m4", 10), "rigid");
        assert_eq!(method("m0", 0), "rigid");
        assert_eq!(method("m1", 30), "rigid");
        assert_eq!(method("m5", 12), "linear");
        assert_eq!(method("m5", 0), "hold");
        for f in 0..40 {
            for m in 0..5 {
                let e = pos(&t, f, m).distance(pos(&clean, f, m));
                assert!(e < 1e-9, "m{m} f{f}: {e}");
            }
            // Linear motion of the far marker is reproduced by linear fill.
            if f >= 4 {
                assert!(pos(&t, f, 5).distance(pos(&clean, f, 5)) < 1e-12);
            }
        }
        assert_eq!(t.provenance(15, 4), Provenance::FilledRigid);
        assert_eq!(t.provenance(15, 5), Provenance::FilledLinear);
        assert_eq!(t.provenance(2, 5), Provenance::FilledHold);
        assert_eq!(t.provenance(9, 4), Provenance::Measured);
        assert_eq!(t.missing_fraction(), 0.0);
    }

    #[test]
    fn few_neighbours_use_mean_displacement() {
        let clean = plate(30);
        let mut t = clean.clone();
        holes(&mut t, 4, 10..=15);
        for m in [0, 1] {
            holes(&mut t, m, 5..=25); // leave two neighbours: m2, m3
        }
        let r = fill_gaps(&mut t, &FillOptions::default());
        let fill = r.fills.iter().find(|x| x.marker == "m4").unwrap();
        assert_eq!(fill.method, "neighbours");
        assert_eq!(fill.neighbours.len(), 2);
        assert_eq!(t.provenance(12, 4), Provenance::FilledNeighbours);
        assert!(pos(&t, 12, 4).distance(pos(&clean, 12, 4)) < 1e-3);
    }

    #[test]
    fn long_gaps_stay_missing_past_max_gap_and_are_flagged_otherwise() {
        let mut t = plate(200);
        holes(&mut t, 4, 10..=100); // 91 frames > 60 at 60 Hz
        let limited = FillOptions {
            max_gap_s: 1.0,
            ..FillOptions::default()
        };
        let mut kept = t.clone();
        let r = fill_gaps(&mut kept, &limited);
        assert_eq!(r.unresolved.len(), 1);
        assert_eq!(r.unresolved[0].first_frame, 10);
        assert!(kept.is_missing(50, 4));
        assert!(r.fills.is_empty());
        // By default every gap is filled; past long_gap_s it is flagged.
        let r = fill_gaps(&mut t, &FillOptions::default());
        assert!(r.unresolved.is_empty());
        assert!(r.fills[0].long);
        assert_eq!(t.provenance(50, 4), Provenance::FilledLong);
        assert!(!t.is_missing(50, 4));
    }

    #[test]
    fn degenerate_takes_do_not_panic() {
        let opts = FillOptions::default();
        let mut empty = Take::new(vec![], 60.0, vec![]).unwrap();
        assert!(fill_gaps(&mut empty, &opts).fills.is_empty());
        let mut one = Take::new(vec!["a".into()], 60.0, vec![[f64::NAN; 3]]).unwrap();
        let r = fill_gaps(&mut one, &opts);
        assert_eq!(r.unresolved.len(), 1);
        let mut gone =
            Take::new(vec!["a".into(), "b".into()], 60.0, vec![[f64::NAN; 3]; 8]).unwrap();
        assert_eq!(fill_gaps(&mut gone, &opts).unresolved.len(), 2);
        // Collinear neighbours: falls back to mean displacement.
        let line: Vec<[f64; 3]> = (0..10)
            .flat_map(|f| (0..5).map(move |i| [0.01 * i as f64, 0.0, 0.001 * f as f64]))
            .collect();
        let labels = (0..5).map(|i| format!("l{i}")).collect();
        let mut t = Take::new(labels, 60.0, line).unwrap();
        holes(&mut t, 2, 3..=6);
        let r = fill_gaps(
            &mut t,
            &FillOptions {
                max_gap_s: f64::INFINITY,
                ..opts
            },
        );
        assert_eq!(r.fills[0].method, "neighbours");
        assert!((t.position(4, 2)[2] - 0.004).abs() < 1e-12);
    }

    /// Forward-only (thesis) against both ends blended, on the bundled takes, 4 seeds each.
    #[test]
    fn blending_both_ends_beats_forward_only_and_learning_beats_both() {
        use crate::clean::corrupt::{corrupt, CorruptionSpec};
        let mut sums = [[(0.0, 0usize); 3]; 3];
        for name in ["CheeksMoCap.trc", "EyebrowsMoCap.trc", "NoseMoCap.trc"] {
            let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/takes");
            let clean = crate::mocap::read_take(&dir.join(name)).unwrap();
            for seed in 0..4 {
                let spec = CorruptionSpec {
                    seed,
                    jitter_m: 0.0,
                    head_rotation_deg: 0.0,
                    head_translation_m: 0.0,
                    reregister: false,
                    shuffle: false,
                    ..Default::default()
                };
                let (raw, truth) = corrupt(&clean, &spec);
                let variants = [
                    (Ends::Forward, false),
                    (Ends::Blend, false),
                    (Ends::Blend, true),
                ];
                for (v, (ends, learn)) in variants.into_iter().enumerate() {
                    let mut t = raw.clone();
                    fill_with(&mut t, &FillOptions::default(), ends, learn);
                    for &(m, a, b) in &truth.dropped {
                        let k = match b + 1 - a {
                            0..=15 => 0,
                            16..=30 => 1,
                            _ => 2,
                        };
                        for f in a..=b {
                            let e = pos(&t, f, m).distance(pos(&clean, f, m));
                            sums[v][k].0 += e * e;
                            sums[v][k].1 += 1;
                        }
                    }
                }
            }
        }
        let rms = |x: (f64, usize)| (x.0 / x.1.max(1) as f64).sqrt() * 1e3;
        for (v, name) in ["forward", "blend", "pattern"].iter().enumerate() {
            let all = sums[v].iter().fold((0.0, 0), |a, x| (a.0 + x.0, a.1 + x.1));
            eprintln!(
                "{name:8} <=250ms {:.3} mm  250-500ms {:.3} mm  >500ms {:.3} mm  all {:.3} mm",
                rms(sums[v][0]),
                rms(sums[v][1]),
                rms(sums[v][2]),
                rms(all)
            );
        }
        for k in 0..3 {
            assert!(rms(sums[1][k]) < rms(sums[0][k]), "bucket {k}");
            assert!(rms(sums[2][k]) < rms(sums[1][k]), "bucket {k}: pattern");
        }
    }
}
