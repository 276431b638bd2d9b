//! Samples a capture system put under the wrong label for a stretch (thesis §7.1 counts
//! mislabelling among the errors of raw data): two markers' labels exchanged, a marker frozen
//! at one value while the face moves on, a marker carrying another's samples. Each is told by
//! the continuity of the trajectories (a marker cannot jump by a marker spacing between two
//! frames and the other one jump back), repaired (exchanged back, or made missing for gap
//! filling to replace) and reported, never silently.

use super::rigid::present as sample;
use crate::mocap::{Provenance, Take};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// How mislabelled stretches are told from motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IntegrityOptions {
    /// A step off a marker's predicted path larger than this, in median marker spacings, is a
    /// jump (facial motion between two frames is a fraction of a spacing).
    pub jump_spacings: f64,
    /// Two markers jumping in one frame are exchanged back when exchanging them fits their
    /// paths this many times better.
    pub exchange_gain: f64,
    /// A marker repeating one value for this many frames or more while most others move is
    /// frozen (capture noise alone changes a measured sample every frame); `usize::MAX` keeps
    /// every repeat.
    pub frozen_frames: usize,
    /// Two markers closer than this (metres) are one sample under two labels; 0 keeps them.
    pub coincident_m: f64,
}

impl Default for IntegrityOptions {
    fn default() -> Self {
        IntegrityOptions {
            jump_spacings: 0.25,
            exchange_gain: 4.0,
            frozen_frames: 5,
            coincident_m: 1e-4,
        }
    }
}

/// A stretch of frames where `marker` held the samples labelled `from`, given back to it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Exchange {
    /// The label given its samples back.
    pub marker: String,
    /// The label the samples had been under.
    pub from: String,
    /// The stretch's first frame.
    pub first_frame: usize,
    /// The stretch's last frame.
    pub last_frame: usize,
}

/// A stretch of `marker`'s samples made missing, and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Dropped {
    /// The marker.
    pub marker: String,
    /// The stretch's first frame.
    pub first_frame: usize,
    /// The stretch's last frame.
    pub last_frame: usize,
    /// "frozen", or "a copy of NAME".
    pub reason: String,
}

/// What [`check_labels`] found and did. Frames are 0-based.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct IntegrityReport {
    /// Stretches exchanged back, one per label and stretch.
    pub exchanges: Vec<Exchange>,
    /// Stretches made missing.
    pub dropped: Vec<Dropped>,
    /// Stretches that look wrong but could not be repaired (two markers coinciding with no
    /// jump to tell the copy), for the clean report's unresolved list.
    pub unresolved: Vec<String>,
}

impl IntegrityReport {
    /// One line per repair, for the warnings a command prints: an exchanged pair once.
    pub fn notes(&self) -> Vec<String> {
        let paired = |e: &Exchange| {
            self.exchanges.iter().any(|o| {
                o.marker == e.from
                    && o.from == e.marker
                    && (o.first_frame, o.last_frame) == (e.first_frame, e.last_frame)
            })
        };
        let mut notes: Vec<String> = self
            .exchanges
            .iter()
            .filter(|e| !paired(e) || e.marker < e.from)
            .map(|e| {
                let what = match paired(e) {
                    true => format!("{} and {} carried each other's labels", e.marker, e.from),
                    false => format!("{} carried {}'s label", e.from, e.marker),
                };
                format!(
                    "{what} in frames {}..={}: exchanged back",
                    e.first_frame, e.last_frame
                )
            })
            .collect();
        notes.extend(self.dropped.iter().map(|d| {
            format!(
                "marker '{}' in frames {}..={} is {}: taken out and filled as a gap",
                d.marker, d.first_frame, d.last_frame, d.reason
            )
        }));
        notes
    }
}

/// Finds and repairs exchanged, frozen and copied stretches in `take` (a take after merging:
/// trajectories, named or not).
pub fn check_labels(take: &mut Take, opts: &IntegrityOptions) -> IntegrityReport {
    let mut report = IntegrityReport::default();
    let jump = opts.jump_spacings * super::spikes::median_spacing(take);
    if take.markers() < 2 || !jump.is_finite() {
        return report;
    }
    exchange_back(take, jump, opts.exchange_gain, &mut report);
    // A copy first: it also jumps, and is the narrower diagnosis.
    drop_copies(take, jump, opts.coincident_m, &mut report);
    drop_displaced(take, jump / opts.jump_spacings, &mut report);
    drop_frozen(take, opts.frozen_frames, &mut report);
    report
        .dropped
        .sort_by(|a, b| (a.first_frame, &a.marker).cmp(&(b.first_frame, &b.marker)));
    report
}

/// Where marker `m` would be at frame `f` going on as it went: its last velocity, or its last
/// position after one sample.
fn predicted(take: &Take, f: usize, m: usize) -> Option<DVec3> {
    let p1 = sample(take, f.checked_sub(1)?, m)?;
    Some(match f.checked_sub(2).and_then(|g| sample(take, g, m)) {
        Some(p2) => 2.0 * p1 - p2,
        None => p1,
    })
}

/// Frame by frame, the markers that jumped; a pair of them whose exchange fits both paths
/// `gain` times better is exchanged from that frame on (the exchange back, later, is another
/// such pair). Last, a pair exchanged for most of its frames is exchanged back everywhere:
/// the labels most of the take carries are taken to be right.
fn exchange_back(take: &mut Take, jump: f64, gain: f64, report: &mut IntegrityReport) {
    let (frames, markers) = (take.frames(), take.markers());
    // slot m of the repaired take holds the raw take's marker perm[m]; one per frame.
    let raw = take.clone();
    let mut perm: Vec<usize> = (0..markers).collect();
    let mut history: Vec<Vec<usize>> = Vec::with_capacity(frames);
    for f in 0..frames {
        let row = |m: usize, perm: &[usize]| sample(&raw, f, perm[m]);
        let jumped: Vec<(usize, DVec3, DVec3, f64)> = (0..markers)
            .filter_map(|m| {
                let (p, q) = (row(m, &perm)?, predicted(take, f, m)?);
                let d = p.distance(q);
                (d > jump).then_some((m, p, q, d))
            })
            .collect();
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, &(a, pa, qa, da)) in jumped.iter().enumerate() {
            for &(b, pb, qb, db) in &jumped[i + 1..] {
                let exchanged = pa.distance(qb) + pb.distance(qa);
                let g = (da + db) / exchanged.max(1e-12);
                if g > gain {
                    pairs.push((g, a, b));
                }
            }
        }
        pairs.sort_by(|x, y| y.0.total_cmp(&x.0));
        let mut taken = vec![false; markers];
        for (_, a, b) in pairs {
            if !taken[a] && !taken[b] {
                perm.swap(a, b);
                taken[a] = true;
                taken[b] = true;
            }
        }
        write_row(take, &raw, f, &perm);
        history.push(perm.clone());
    }
    majority_labels(take, &raw, &mut history);
    report_exchanges(take, &history, report);
}

/// Frame `f` of `take` as the raw take's markers in `perm`'s slots.
fn write_row(take: &mut Take, raw: &Take, f: usize, perm: &[usize]) {
    for (m, &from) in perm.iter().enumerate() {
        let p = raw.position(f, from);
        let prov = raw.provenance(f, from);
        let at = (prov != Provenance::Missing).then_some(p);
        take.set(f, m, at, prov);
    }
}

/// A pair of slots exchanged with each other (and nothing else) in most of its frames holds
/// the labels the take carries the other way round: both are exchanged back in every frame.
fn majority_labels(take: &mut Take, raw: &Take, history: &mut [Vec<usize>]) {
    let (frames, markers) = (take.frames(), take.markers());
    let mut changed = false;
    for a in 0..markers {
        let Some(b) = history.iter().map(|p| p[a]).find(|&b| b != a) else {
            continue;
        };
        if b < a {
            continue;
        }
        let only_pair = history
            .iter()
            .all(|p| (p[a] == a && p[b] == b) || (p[a] == b && p[b] == a));
        let exchanged = history.iter().filter(|p| p[a] == b).count();
        if only_pair && 2 * exchanged > frames {
            for p in history.iter_mut() {
                p.swap(a, b);
            }
            changed = true;
        }
    }
    if changed {
        for (f, perm) in history.iter().enumerate() {
            write_row(take, raw, f, perm);
        }
    }
}

/// One entry per slot and stretch where it held another label's samples.
fn report_exchanges(take: &Take, history: &[Vec<usize>], report: &mut IntegrityReport) {
    for m in 0..take.markers() {
        let mut f = 0;
        while f < history.len() {
            let from = history[f][m];
            if from == m {
                f += 1;
                continue;
            }
            let first = f;
            while f < history.len() && history[f][m] == from {
                f += 1;
            }
            report.exchanges.push(Exchange {
                marker: take.labels[m].clone(),
                from: take.labels[from].clone(),
                first_frame: first,
                last_frame: f - 1,
            });
        }
    }
}

/// Shortest run `drop_displaced` takes: shorter ones are the spike filter's (`spikes`, whose
/// window reaches three frames).
const DISPLACED_MIN_FRAMES: usize = 4;
/// Longest, seconds: past it a marker that jumped is left for the report, not guessed at.
const DISPLACED_MAX_S: f64 = 2.0;

/// Makes missing a run of samples that leaves the marker's path by a whole marker spacing in
/// one frame (no face moves so fast) and comes back within half of one of where it left, in
/// one frame again: a long spike, which a window of a few frames cannot see.
fn drop_displaced(take: &mut Take, spacing: f64, report: &mut IntegrityReport) {
    let frames = take.frames();
    let longest = ((DISPLACED_MAX_S * take.rate_hz).ceil() as usize).max(DISPLACED_MIN_FRAMES);
    for m in 0..take.markers() {
        let mut f = 1;
        while f < frames {
            let (Some(left), Some(p), Some(q)) = (
                sample(take, f - 1, m),
                sample(take, f, m),
                predicted(take, f, m),
            ) else {
                f += 1;
                continue;
            };
            if p.distance(q) <= spacing {
                f += 1;
                continue;
            }
            let back = (f + 1..(f + longest + 1).min(frames)).find(|&g| {
                matches!(
                    (sample(take, g - 1, m), sample(take, g, m)),
                    (Some(a), Some(b)) if a.distance(b) > spacing && b.distance(left) < 0.5 * spacing
                )
            });
            match back {
                Some(g) if g - f >= DISPLACED_MIN_FRAMES => {
                    let worst = (f..g)
                        .filter_map(|h| sample(take, h, m))
                        .map(|s| s.distance(left))
                        .fold(0.0, f64::max);
                    for h in f..g {
                        take.set(h, m, None, Provenance::Missing);
                    }
                    report.dropped.push(Dropped {
                        marker: take.labels[m].clone(),
                        first_frame: f,
                        last_frame: g - 1,
                        reason: format!("displaced, up to {:.1} mm off its path", worst * 1e3),
                    });
                    f = g;
                }
                _ => f += 1,
            }
        }
    }
}

/// Makes a marker's repeats of one value missing (all but the first) where they run for
/// `min_frames` or more and most of the other markers seen change meanwhile.
fn drop_frozen(take: &mut Take, min_frames: usize, report: &mut IntegrityReport) {
    let (frames, markers) = (take.frames(), take.markers());
    let same = |take: &Take, f: usize, m: usize| -> bool {
        f > 0
            && !take.is_missing(f, m)
            && !take.is_missing(f - 1, m)
            && take.position(f, m) == take.position(f - 1, m)
    };
    // Frames in which most markers seen changed: the face moved, or the noise did.
    let moving: Vec<bool> = (0..frames)
        .map(|f| {
            let (mut seen, mut still) = (0, 0);
            for m in 0..markers {
                if f > 0 && !take.is_missing(f, m) && !take.is_missing(f - 1, m) {
                    seen += 1;
                    still += usize::from(same(take, f, m));
                }
            }
            seen > 1 && 2 * still < seen
        })
        .collect();
    for m in 0..markers {
        let mut f = 1;
        while f < frames {
            if !same(take, f, m) {
                f += 1;
                continue;
            }
            let first = f;
            while f < frames && same(take, f, m) {
                f += 1;
            }
            let run = first..f;
            let moved = run.clone().filter(|&g| moving[g]).count();
            if run.len() >= min_frames && 2 * moved > run.len() {
                for g in run.clone() {
                    take.set(g, m, None, Provenance::Missing);
                }
                report.dropped.push(Dropped {
                    marker: take.labels[m].clone(),
                    first_frame: first,
                    last_frame: f - 1,
                    reason: format!("frozen at its frame {} value", first - 1),
                });
            }
        }
    }
}

/// Two markers at one point are one sample under two labels: the one that jumped onto the
/// other (or off it, at the stretch's end) is the copy and made missing there; with no jump
/// to tell, the stretch is reported unresolved.
fn drop_copies(take: &mut Take, jump: f64, within: f64, report: &mut IntegrityReport) {
    let (frames, markers) = (take.frames(), take.markers());
    let coincide = |take: &Take, f: usize, a: usize, b: usize| matches!((sample(take, f, a), sample(take, f, b)), (Some(p), Some(q)) if p.distance(q) < within);
    for a in 0..markers {
        for b in a + 1..markers {
            let mut f = 0;
            while f < frames {
                if !coincide(take, f, a, b) {
                    f += 1;
                    continue;
                }
                let first = f;
                while f < frames && coincide(take, f, a, b) {
                    f += 1;
                }
                let last = f - 1;
                // How far each one stepped off its own path into the stretch and out of it.
                let step = |m: usize| -> f64 {
                    let into = predicted(take, first, m)
                        .zip(sample(take, first, m))
                        .map_or(0.0, |(q, p)| p.distance(q));
                    let after = (last + 1 < frames).then(|| sample(take, last + 1, m));
                    let out = sample(take, last, m)
                        .zip(after.flatten())
                        .map_or(0.0, |(p, q)| p.distance(q));
                    into.max(out)
                };
                let (sa, sb) = (step(a), step(b));
                let copy = match (sa > jump, sb > jump) {
                    (true, false) => Some((a, b)),
                    (false, true) => Some((b, a)),
                    _ => None,
                };
                match copy {
                    Some((c, of)) => {
                        for g in first..=last {
                            take.set(g, c, None, Provenance::Missing);
                        }
                        report.dropped.push(Dropped {
                            marker: take.labels[c].clone(),
                            first_frame: first,
                            last_frame: last,
                            reason: format!("a copy of {}", take.labels[of]),
                        });
                    }
                    None => report.unresolved.push(format!(
                        "{} and {} are one point in frames {first}..={last}: one is a copy of \
                         the other",
                        take.labels[a], take.labels[b]
                    )),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four markers 2 cm apart on a slow, noisy wave.
    fn take(frames: usize) -> Take {
        let mut p = Vec::new();
        for f in 0..frames {
            let t = f as f64 / 60.0;
            for m in 0..4 {
                let noise = 1e-5 * ((f * 7 + m * 13) % 11) as f64;
                p.push([
                    0.02 * m as f64,
                    0.004 * (2.0 * t + m as f64).sin() + noise,
                    0.0,
                ]);
            }
        }
        let labels = ["a", "b", "c", "d"].map(String::from).to_vec();
        Take::new(labels, 60.0, p).unwrap()
    }

    #[test]
    fn an_exchanged_stretch_is_exchanged_back_and_reported() {
        let truth = take(300);
        let mut t = truth.clone();
        for f in 100..160 {
            let (p0, p2) = (t.position(f, 0), t.position(f, 2));
            t.set(f, 0, Some(p2), Provenance::Measured);
            t.set(f, 2, Some(p0), Provenance::Measured);
        }
        let r = check_labels(&mut t, &IntegrityOptions::default());
        assert_eq!(t.samples(), truth.samples());
        let got: Vec<(&str, &str, usize, usize)> = r
            .exchanges
            .iter()
            .map(|e| {
                (
                    e.marker.as_str(),
                    e.from.as_str(),
                    e.first_frame,
                    e.last_frame,
                )
            })
            .collect();
        assert_eq!(got, vec![("a", "c", 100, 159), ("c", "a", 100, 159)]);
        // The clean take is left as it is.
        let mut clean = truth.clone();
        let r = check_labels(&mut clean, &IntegrityOptions::default());
        assert_eq!(r, IntegrityReport::default());
    }

    #[test]
    fn labels_exchanged_for_most_of_the_take_keep_the_majority() {
        let truth = take(300);
        let mut t = truth.clone();
        for f in 0..200 {
            let (p0, p1) = (t.position(f, 0), t.position(f, 1));
            t.set(f, 0, Some(p1), Provenance::Measured);
            t.set(f, 1, Some(p0), Provenance::Measured);
        }
        let before = t.clone();
        let r = check_labels(&mut t, &IntegrityOptions::default());
        // Frames 200.. are the odd ones out: they are exchanged to match the first 200.
        assert_eq!(t.frame(10), before.frame(10));
        assert_eq!(t.position(250, 0), truth.position(250, 1));
        assert_eq!(r.exchanges.len(), 2);
        assert_eq!(
            (r.exchanges[0].first_frame, r.exchanges[0].last_frame),
            (200, 299)
        );
    }

    #[test]
    fn a_long_displaced_run_is_made_missing_and_a_short_one_left_to_the_spikes() {
        let truth = take(300);
        let mut t = truth.clone();
        for (first, len) in [(100, 8), (200, 2)] {
            for f in first..first + len {
                let mut p = t.position(f, 1);
                p[0] += 0.3;
                t.set(f, 1, Some(p), Provenance::Measured);
            }
        }
        let r = check_labels(&mut t, &IntegrityOptions::default());
        let got: Vec<(&str, usize, usize)> = r
            .dropped
            .iter()
            .map(|d| (d.marker.as_str(), d.first_frame, d.last_frame))
            .collect();
        assert_eq!(got, vec![("b", 100, 107)]);
        assert!(r.dropped[0].reason.contains("300.0 mm"), "{:?}", r.dropped);
        assert!(t.is_missing(100, 1) && t.is_missing(107, 1) && !t.is_missing(108, 1));
        assert!(!t.is_missing(200, 1), "two frames are the spike filter's");
    }

    #[test]
    fn frozen_and_copied_stretches_are_made_missing() {
        let truth = take(300);
        let mut t = truth.clone();
        let held = t.position(50, 1);
        for f in 51..90 {
            t.set(f, 1, Some(held), Provenance::Measured);
        }
        // d 5 mm beside c: a copy of c is a step of a fraction of a spacing, no long spike.
        for f in 0..300 {
            let mut p = t.position(f, 3);
            p[0] = 0.045;
            t.set(f, 3, Some(p), Provenance::Measured);
        }
        for f in 200..240 {
            let p = t.position(f, 2);
            t.set(f, 3, Some(p), Provenance::Measured);
        }
        let r = check_labels(&mut t, &IntegrityOptions::default());
        assert!(t.is_missing(51, 1) && t.is_missing(89, 1) && !t.is_missing(50, 1));
        assert!(t.is_missing(200, 3) && !t.is_missing(200, 2) && !t.is_missing(240, 3));
        let got: Vec<(&str, usize, usize)> = r
            .dropped
            .iter()
            .map(|d| (d.marker.as_str(), d.first_frame, d.last_frame))
            .collect();
        assert_eq!(got, vec![("b", 51, 89), ("d", 200, 239)]);
        assert!(
            r.dropped[1].reason.contains("a copy of c"),
            "{:?}",
            r.dropped
        );
        // A take that stands still is not frozen: nothing moves.
        let still = Take::new(
            vec!["a".into(), "b".into()],
            60.0,
            [[0.0, 0.0, 0.0], [0.02, 0.0, 0.0]].repeat(40),
        )
        .unwrap();
        let mut s = still.clone();
        assert!(check_labels(&mut s, &IntegrityOptions::default())
            .dropped
            .is_empty());
    }
}
