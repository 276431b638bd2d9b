//! Turns a clean take into a realistic raw one with a known truth, so that every cleaning step
//! can be measured against the answer. It reproduces what the thesis lists as the problems of
//! raw Vicon data (§7.2, Fig. 7.4/7.5): markers that drop out for a while and come back under a
//! new name with no link to the old one, jitter, rigid head motion mixed into every marker, and
//! labels that carry no meaning.

use super::rigid::estimate_head_motion;
use crate::mocap::Take;
use glam::{DQuat, DVec3};

/// What to break and how much. Everything is deterministic from `seed`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct CorruptionSpec {
    /// Seed of the random draws; the same seed gives the same raw take.
    pub seed: u64,
    /// Fraction of all samples that drop out.
    pub dropout_fraction: f64,
    /// Shortest and longest dropout in frames (inclusive).
    pub gap_frames: (usize, usize),
    /// After a dropout the marker returns as a new raw marker whose samples before are missing
    /// (Vicon: "registering a new marker at the appearing frame", §7.2).
    pub reregister: bool,
    /// Gaussian standard deviation in metres added to every axis of every present sample.
    pub jitter_m: f64,
    /// Amplitude in degrees of a smooth rigid head rotation about the take's centroid.
    pub head_rotation_deg: f64,
    /// Amplitude in metres of a smooth rigid head translation.
    pub head_translation_m: f64,
    /// Shuffle the raw marker order and name every marker "Unlabeled N".
    pub shuffle: bool,
    /// Dropouts of one marker may overlap or touch, making gaps longer than `gap_frames`.
    pub overlapping: bool,
}

impl Default for CorruptionSpec {
    fn default() -> Self {
        CorruptionSpec {
            seed: 1,
            dropout_fraction: 0.10,
            gap_frames: (3, 60),
            reregister: true,
            jitter_m: 0.0002,
            head_rotation_deg: 4.0,
            head_translation_m: 0.01,
            shuffle: true,
            overlapping: false,
        }
    }
}

/// A contiguous run of one raw marker's present samples and the clean marker it came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Segment {
    /// Raw marker (column of the corrupted take).
    pub raw: usize,
    /// First frame of the run.
    pub first_frame: usize,
    /// Inclusive.
    pub last_frame: usize,
    /// Clean marker (column of the input take) the run belongs to.
    pub clean: usize,
}

/// The answer to a corrupted take.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Truth {
    /// The input take.
    #[serde(skip)]
    pub clean: Take,
    /// Every present run of every raw marker, sorted by raw marker then frame.
    pub segments: Vec<Segment>,
    /// Each dropout: (clean marker, first frame, last frame), sorted.
    pub dropped: Vec<(usize, usize, usize)>,
    /// Head motion applied per frame: `p_raw = q·p + t` (before jitter).
    pub head: Vec<(DQuat, DVec3)>,
    /// Clean marker of each raw marker.
    pub raw_to_clean: Vec<usize>,
}

impl Truth {
    /// The clean sample moved by the applied head motion: what `raw` should read at `frame`
    /// up to jitter.
    pub fn expected(&self, frame: usize, clean_marker: usize) -> [f64; 3] {
        let p = DVec3::from_array(self.clean.position(frame, clean_marker));
        let (q, t) = self.head[frame];
        (q * p + t).to_array()
    }

    /// A compact JSON summary: counts, the dropouts, segments and the raw→clean map.
    pub fn to_json(&self) -> String {
        let dropped_samples: usize = self.dropped.iter().map(|d| d.2 + 1 - d.1).sum();
        let max_rot_deg = self
            .head
            .iter()
            .map(|(q, _)| q.to_axis_angle().1.to_degrees())
            .fold(0.0, f64::max);
        let max_shift_m = self
            .head
            .iter()
            .map(|(_, t)| t.length())
            .fold(0.0, f64::max);
        let v = serde_json::json!({
            "clean_markers": self.clean.markers(),
            "frames": self.clean.frames(),
            "raw_markers": self.raw_to_clean.len(),
            "dropouts": self.dropped.len(),
            "dropped_samples": dropped_samples,
            "max_head_rotation_deg": max_rot_deg,
            "max_head_offset_m": max_shift_m,
            "dropped": self.dropped,
            "segments": self.segments,
            "raw_to_clean": self.raw_to_clean,
        });
        serde_json::to_string_pretty(&v).unwrap_or_default()
    }
}

/// splitmix64: small, fast and good enough for test data; no dependency. Public so tests that
/// build their own corruptions draw from the same generator.
pub struct Rng(u64);

impl Rng {
    /// A generator for `seed`; the same seed gives the same stream.
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x5DEE_CE66_D1CE_4E5B)
    }
    /// Starts from a raw state (no seed mixing).
    pub fn from_state(state: u64) -> Rng {
        Rng(state)
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Uniform in lo..=hi.
    pub fn range(&mut self, lo: usize, hi: usize) -> usize {
        if hi <= lo {
            return lo;
        }
        lo + (self.next_u64() % (hi - lo + 1) as u64) as usize
    }
    /// Standard normal (Box–Muller).
    pub fn gaussian(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Chance that a dropout starts at frame 0: leading gaps happen (§7.3.1 "especially damaged in
/// the beginning") but should not dominate.
const LEADING_CHANCE: f64 = 0.02;

/// Corrupts `clean` as `spec` says; returns the raw take and its truth.
pub fn corrupt(clean: &Take, spec: &CorruptionSpec) -> (Take, Truth) {
    let nf = clean.frames();
    let nm = clean.markers();
    let mut rng = Rng::new(spec.seed);

    // Missing mask: what the clean take lacks already plus the dropouts.
    let mut missing: Vec<bool> = (0..nf * nm).map(|i| !present(clean, i, nm)).collect();
    let dropped = place_dropouts(&mut missing, nf, nm, spec, &mut rng);

    let head = head_motion(clean, spec, &mut rng);

    // Raw markers: one per present run with re-registration, else one per clean marker.
    let mut segments = Vec::new();
    let mut raw_to_clean = Vec::new();
    for m in 0..nm {
        let mut f = 0;
        let mut raw_of_m = None;
        if !spec.reregister {
            raw_of_m = Some(raw_to_clean.len());
            raw_to_clean.push(m);
        }
        while f < nf {
            if missing[f * nm + m] {
                f += 1;
                continue;
            }
            let first = f;
            while f < nf && !missing[f * nm + m] {
                f += 1;
            }
            let raw = match raw_of_m {
                Some(r) => r,
                None => {
                    raw_to_clean.push(m);
                    raw_to_clean.len() - 1
                }
            };
            segments.push(Segment {
                raw,
                first_frame: first,
                last_frame: f - 1,
                clean: m,
            });
        }
    }

    // Shuffle: order[new] = old.
    let nr = raw_to_clean.len();
    let mut order: Vec<usize> = (0..nr).collect();
    if spec.shuffle {
        for i in (1..nr).rev() {
            let j = rng.range(0, i);
            order.swap(i, j);
        }
    }
    let mut new_of_old = vec![0; nr];
    for (new, &old) in order.iter().enumerate() {
        new_of_old[old] = new;
    }
    let labels = raw_labels(clean, &raw_to_clean, &order, spec.shuffle);
    let raw_to_clean: Vec<usize> = order.iter().map(|&old| raw_to_clean[old]).collect();
    for s in &mut segments {
        s.raw = new_of_old[s.raw];
    }
    segments.sort_by_key(|s| (s.raw, s.first_frame));

    let jitter = if spec.jitter_m.is_finite() {
        spec.jitter_m.max(0.0)
    } else {
        0.0
    };
    let mut positions = vec![[f64::NAN; 3]; nf * nr];
    for s in &segments {
        for f in s.first_frame..=s.last_frame {
            let (q, t) = head[f];
            let p = q * DVec3::from_array(clean.position(f, s.clean)) + t;
            let j = DVec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * jitter;
            positions[f * nr + s.raw] = (p + j).to_array();
        }
    }
    let mut raw = match Take::new(labels, clean.rate_hz, positions) {
        Ok(t) => t,
        // Unreachable for a valid input take (same rate, consistent sizes); keep no panic.
        Err(_) => clean.clone(),
    };
    raw.first_frame = clean.first_frame;
    raw.source_units = clean.source_units;
    let truth = Truth {
        clean: clean.clone(),
        segments,
        dropped,
        head,
        raw_to_clean,
    };
    (raw, truth)
}

/// `take` with its rigid markers moved onto their own best rigid motion (fitted against their
/// first complete frame), so that the head of the truth is exactly rigid. On real takes the
/// "rigid" markers move with expression (the AnimFace forehead markers follow the brows by up to
/// 4 mm): which rigid motion such a head has is then undefined whenever some of them are hidden,
/// and a head-rotation score measures that ambiguity rather than the estimator. Frames whose
/// rigid markers cannot be fitted are left as they are.
pub fn rigid_head(take: &Take, rigid: &[usize]) -> Take {
    let mut out = take.clone();
    let complete = (0..take.frames()).find(|&f| {
        rigid
            .iter()
            .all(|&m| m < take.markers() && present(take, f * take.markers() + m, take.markers()))
    });
    let Some(reference) = complete else {
        return out;
    };
    let Ok(track) = estimate_head_motion(take, rigid, reference) else {
        return out;
    };
    for (f, t) in track.frames.iter().enumerate() {
        let Some(t) = t else { continue };
        for &m in rigid {
            if present(take, f * take.markers() + m, take.markers()) {
                let p = t.apply(DVec3::from_array(take.position(reference, m)));
                out.set(f, m, Some(p.to_array()), take.provenance(f, m));
            }
        }
    }
    out
}

fn present(t: &Take, i: usize, nm: usize) -> bool {
    !t.is_missing(i / nm, i % nm) && t.position(i / nm, i % nm).iter().all(|v| v.is_finite())
}

/// Places dropouts at random until the requested fraction is missing. Each frame keeps at least
/// 60 % of its markers (occlusion hides part of the face, never all of it), and two dropouts of
/// one marker stay at least one frame apart so that each is one gap.
fn place_dropouts(
    missing: &mut [bool],
    nf: usize,
    nm: usize,
    spec: &CorruptionSpec,
    rng: &mut Rng,
) -> Vec<(usize, usize, usize)> {
    let mut dropped = Vec::new();
    if nf == 0 || nm == 0 {
        return dropped;
    }
    let frac = if spec.dropout_fraction.is_finite() {
        spec.dropout_fraction.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let target = (frac * (nf * nm) as f64).round() as usize;
    let min_present = (0.6 * nm as f64).ceil() as usize;
    let cap = nm - min_present.min(nm); // most markers missing in one frame
    let mut per_frame: Vec<usize> = (0..nf)
        .map(|f| (0..nm).filter(|&m| missing[f * nm + m]).count())
        .collect();
    let gmin = spec.gap_frames.0.min(spec.gap_frames.1).max(1);
    let gmax = spec.gap_frames.0.max(spec.gap_frames.1).max(gmin);
    let mut done = 0;
    let mut attempts = 1000 + 50 * (target / gmin + 1);
    while done < target && attempts > 0 && cap > 0 {
        attempts -= 1;
        let m = rng.range(0, nm - 1);
        let len = rng.range(gmin, gmax).min(nf).min(target - done);
        if len < gmin.min(nf) {
            break; // what is left is shorter than one dropout
        }
        let start = if rng.uniform() < LEADING_CHANCE {
            0
        } else if nf > len {
            rng.range(1, nf - len)
        } else {
            continue;
        };
        let end = start + len - 1;
        let lo = start.saturating_sub(1);
        let hi = (end + 1).min(nf - 1);
        let own_free = spec.overlapping || (lo..=hi).all(|f| !missing[f * nm + m]);
        if !(own_free && (start..=end).all(|f| missing[f * nm + m] || per_frame[f] < cap)) {
            continue;
        }
        let mut added = 0;
        for f in start..=end {
            if !missing[f * nm + m] {
                missing[f * nm + m] = true;
                per_frame[f] += 1;
                added += 1;
            }
        }
        if added == 0 {
            continue;
        }
        done += added;
        dropped.push((m, start, end));
    }
    dropped.sort_unstable();
    dropped
}

/// Smooth rigid head motion: per axis a sum of two low-frequency sines (0.05–0.5 Hz, the pace of
/// a head turning while speaking), rotation about the centroid of the clean take.
fn head_motion(clean: &Take, spec: &CorruptionSpec, rng: &mut Rng) -> Vec<(DQuat, DVec3)> {
    let nf = clean.frames();
    let mut centroid = DVec3::ZERO;
    let mut n = 0usize;
    for p in clean.samples() {
        if p.iter().all(|v| v.is_finite()) {
            centroid += DVec3::from_array(*p);
            n += 1;
        }
    }
    if n > 0 {
        centroid /= n as f64;
    }
    let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
    let rot = finite(spec.head_rotation_deg).to_radians();
    let shift = finite(spec.head_translation_m);
    // (amplitude share, frequency Hz, phase) for 2 sines × 3 axes × {rotation, translation}.
    let mut waves = [[(0.0, 0.0, 0.0); 2]; 6];
    for axis in &mut waves {
        axis[0] = (
            0.6,
            0.05 + 0.15 * rng.uniform(),
            std::f64::consts::TAU * rng.uniform(),
        );
        axis[1] = (
            0.4,
            0.2 + 0.3 * rng.uniform(),
            std::f64::consts::TAU * rng.uniform(),
        );
    }
    let wave = |axis: usize, t: f64| -> f64 {
        waves[axis]
            .iter()
            .map(|(a, f, ph)| a * (std::f64::consts::TAU * f * t + ph).sin())
            .sum()
    };
    (0..nf)
        .map(|f| {
            let t = f as f64 / clean.rate_hz;
            let r = DVec3::new(wave(0, t), wave(1, t), wave(2, t)) * rot;
            let d = DVec3::new(wave(3, t), wave(4, t), wave(5, t)) * shift;
            let q = DQuat::from_scaled_axis(r);
            // p_raw = q·(p − c) + c + d = q·p + (c − q·c + d)
            (q, centroid - q * centroid + d)
        })
        .collect()
}

/// Raw names: all generic when shuffled; else the first raw marker of a clean marker keeps its
/// label and every re-registration gets a fresh generic name (no link to the lost one, §7.2).
fn raw_labels(clean: &Take, raw_to_clean: &[usize], order: &[usize], shuffle: bool) -> Vec<String> {
    if shuffle {
        return (0..order.len())
            .map(|i| format!("Unlabeled {}", i + 1))
            .collect();
    }
    let mut seen = vec![false; clean.markers()];
    let mut next = 1;
    order
        .iter()
        .map(|&old| {
            let m = raw_to_clean[old];
            if !seen[m] {
                seen[m] = true;
                clean.labels[m].clone()
            } else {
                next += 1;
                format!("Unlabeled {}", next - 1)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn nose() -> Take {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/takes/NoseMoCap.trc");
        crate::mocap::read_take(&p).unwrap()
    }

    #[test]
    fn deterministic_for_a_seed() {
        let clean = nose();
        let spec = CorruptionSpec::default();
        let (a, ta) = corrupt(&clean, &spec);
        let (b, tb) = corrupt(&clean, &spec);
        assert_eq!(a.labels, b.labels);
        assert_eq!(ta.segments, tb.segments);
        assert_eq!(ta.dropped, tb.dropped);
        let same = a.samples().iter().zip(b.samples()).all(|(x, y)| {
            x.iter()
                .zip(y)
                .all(|(u, v)| u == v || (u.is_nan() && v.is_nan()))
        });
        assert!(same);
        let (_, tc) = corrupt(&clean, &CorruptionSpec { seed: 2, ..spec });
        assert_ne!(ta.dropped, tc.dropped);
    }

    #[test]
    fn rigid_head_leaves_a_rigid_motion_and_the_other_markers() {
        let clean = nose();
        let rigid: Vec<usize> = ["ForeHead_M", "ForeHead_L", "NoseTop", "Leye_Inside"]
            .iter()
            .map(|l| clean.marker_index(l).unwrap())
            .collect();
        let before = estimate_head_motion(&clean, &rigid, 0).unwrap();
        let worst = |t: &Take| {
            let track = estimate_head_motion(t, &rigid, 0).unwrap();
            track
                .residual_m
                .iter()
                .flatten()
                .copied()
                .fold(0.0, f64::max)
        };
        assert!(worst(&clean) > 1e-3, "the recorded markers are not rigid");
        let out = rigid_head(&clean, &rigid);
        assert!(worst(&out) < 1e-9, "residual {}", worst(&out));
        let after = estimate_head_motion(&out, &rigid, 0).unwrap();
        let a = after.frames[500].unwrap().rotation;
        let b = before.frames[500].unwrap().rotation;
        assert!(a.dot(b).abs() > 1.0 - 1e-12, "the fitted motion is kept");
        let lip = clean.marker_index("Mouth_Up").unwrap();
        assert_eq!(out.position(300, lip), clean.position(300, lip));
    }

    #[test]
    fn dropout_fraction_and_presence() {
        let clean = nose();
        for seed in 0..4 {
            let spec = CorruptionSpec {
                seed,
                reregister: false,
                shuffle: false,
                ..Default::default()
            };
            let (raw, truth) = corrupt(&clean, &spec);
            let total = (clean.frames() * clean.markers()) as f64;
            let dropped: usize = truth.dropped.iter().map(|d| d.2 + 1 - d.1).sum();
            let frac = dropped as f64 / total;
            assert!((0.08..=0.12).contains(&frac), "seed {seed}: {frac}");
            assert!((raw.missing_fraction() - frac).abs() < 1e-12);
            for f in 0..raw.frames() {
                let present = (0..raw.markers())
                    .filter(|&m| !raw.is_missing(f, m))
                    .count();
                assert!(present as f64 >= 0.6 * raw.markers() as f64);
            }
            for d in &truth.dropped {
                assert!((3..=60).contains(&(d.2 + 1 - d.1)), "{d:?}");
            }
        }
    }

    #[test]
    fn raw_samples_map_back_to_clean() {
        let clean = nose();
        let spec = CorruptionSpec::default();
        let (raw, truth) = corrupt(&clean, &spec);
        assert_eq!(truth.raw_to_clean.len(), raw.markers());
        assert!(
            raw.markers() > clean.markers(),
            "re-registration adds markers"
        );
        let mut covered = vec![false; raw.frames() * raw.markers()];
        let tol = 5.0 * spec.jitter_m;
        for s in &truth.segments {
            assert_eq!(truth.raw_to_clean[s.raw], s.clean);
            for f in s.first_frame..=s.last_frame {
                let i = f * raw.markers() + s.raw;
                assert!(!covered[i]);
                covered[i] = true;
                let want = truth.expected(f, s.clean);
                let got = raw.position(f, s.raw);
                for k in 0..3 {
                    assert!((got[k] - want[k]).abs() <= tol, "{s:?} frame {f}");
                }
            }
        }
        for (i, c) in covered.iter().enumerate() {
            let (f, m) = (i / raw.markers(), i % raw.markers());
            assert_eq!(!c, raw.is_missing(f, m));
        }
        // The head really moved: some frame is rotated by more than half the amplitude.
        let max = truth
            .head
            .iter()
            .map(|(q, _)| q.to_axis_angle().1)
            .fold(0.0, f64::max);
        assert!(max.to_degrees() > 2.0);
        assert!(truth.to_json().contains("raw_to_clean"));
    }

    #[test]
    fn shuffled_labels_reveal_nothing() {
        let clean = nose();
        let (raw, _) = corrupt(&clean, &CorruptionSpec::default());
        for l in &raw.labels {
            assert!(!clean.labels.contains(l), "{l}");
            assert!(l.starts_with("Unlabeled "));
        }
    }

    #[test]
    fn degenerate_inputs_do_not_panic() {
        let spec = CorruptionSpec::default();
        let empty = Take::new(vec![], 60.0, vec![]).unwrap();
        let (raw, truth) = corrupt(&empty, &spec);
        assert_eq!(raw.frames(), 0);
        assert!(truth.segments.is_empty());
        let one = Take::new(vec!["a".into(), "b".into()], 60.0, vec![[0.0; 3], [1.0; 3]]).unwrap();
        let (raw, _) = corrupt(&one, &spec);
        assert_eq!(raw.frames(), 1);
        let gone = Take::new(vec!["a".into()], 60.0, vec![[f64::NAN; 3]; 5]).unwrap();
        let (raw, truth) = corrupt(&gone, &spec);
        assert_eq!(raw.markers(), 0);
        assert!(truth.dropped.is_empty());
        let weird = CorruptionSpec {
            dropout_fraction: f64::NAN,
            gap_frames: (0, 0),
            jitter_m: f64::INFINITY,
            head_rotation_deg: f64::NAN,
            ..spec
        };
        let (raw, _) = corrupt(&nose(), &weird);
        assert!(raw.samples().iter().flatten().all(|v| v.is_finite()));
    }
}
