//! Compression rates of the marker set's wrinkle pairs (thesis eq. 8.32–8.33), measured on the
//! take itself: d_f = |m1 − m2| at frame f, d_0 at the take's reference frame, and
//! p = clamp(s · |d_0 − d_f| / d_0, 0, 1). The absolute value is the thesis' own: some pairs
//! wrinkle when their markers part (RUNDEREYE2–REYEBR2 in §8.6), most when they close.
//!
//! With an amplification A the markers are taken where the animated face puts them,
//! m_0 + A·(m_f − m_0), so wrinkles follow an amplified expression. That needs a take with the
//! head motion removed (`clean::rigid::stabilise`), or the head's own motion would be amplified.

use crate::error::{Error, Result};
use crate::markerset::MarkerSet;
use crate::mocap::Take;
use glam::DVec3;
use std::path::Path;

/// s of eq. 8.33 (default 6, ARCHITECTURE.md "Conventions"; the thesis recommends 5–8).
pub const DEFAULT_SCALE: f64 = crate::deform::COMPRESSION_SCALE as f64;

/// How `compression_track` measures p: the neutral frame, s and the amplification.
#[derive(Clone, Debug, PartialEq)]
pub struct CompressionOptions {
    /// The take frame taken as neutral (the thesis used the first).
    pub reference_frame: usize,
    /// s of eq. 8.33.
    pub scale: f64,
    /// Amplification A of the markers' motion away from the reference frame (1: as captured).
    pub amplify: f64,
}

impl Default for CompressionOptions {
    fn default() -> Self {
        CompressionOptions {
            reference_frame: 0,
            scale: DEFAULT_SCALE,
            amplify: 1.0,
        }
    }
}

/// p per wrinkle pair per frame.
#[derive(Clone, Debug, PartialEq)]
pub struct CompressionTrack {
    /// Pair names, in the marker set's order.
    pub pairs: Vec<String>,
    /// Each pair's wrinkle-map area (forehead, crows_feet, …), in the order of `pairs`.
    pub areas: Vec<String>,
    /// Frame rate of the take, in Hz.
    pub rate_hz: f64,
    /// The options the track was measured with.
    pub options: CompressionOptions,
    /// d_0 per pair, metres.
    pub reference_distance: Vec<f64>,
    /// `p[frame * pairs + pair]`; NaN where a marker of the pair is missing at that frame.
    pub p: Vec<f64>,
}

impl CompressionTrack {
    /// Number of frames (0 for a marker set without wrinkle pairs).
    pub fn frames(&self) -> usize {
        self.p.len() / self.pairs.len().max(1)
    }

    /// One frame's p, missing samples as 0 (no wrinkle): the blend weights of that frame.
    pub fn weights(&self, frame: usize) -> Vec<f32> {
        let n = self.pairs.len();
        blend_weights(&self.p[frame * n..(frame + 1) * n])
    }

    /// CSV: `frame,time_s,<pair>...`, one row per frame; a missing value is an empty field.
    pub fn to_csv(&self) -> String {
        let mut out = format!("frame,time_s,{}\n", self.pairs.join(","));
        for f in 0..self.frames() {
            out.push_str(&format!("{f},{:.6}", f as f64 / self.rate_hz));
            for &p in &self.p[f * self.pairs.len()..(f + 1) * self.pairs.len()] {
                if p.is_finite() {
                    out.push_str(&format!(",{p:.9}"));
                } else {
                    out.push(',');
                }
            }
            out.push('\n');
        }
        out
    }

    /// Writes `to_csv` to `path`, atomically.
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, self.to_csv().as_bytes())
    }
}

/// Eq. 8.33 for the wrinkle pairs of a marker set, one frame of markers at a time: each pair's
/// markers (by index into a frame) and their positions at the reference frame. The track of a
/// whole take and a live viewer's frames both measure through it.
#[derive(Clone, Debug)]
pub struct CompressionMeter {
    ends: Vec<[usize; 2]>,
    rest: Vec<[DVec3; 2]>,
    /// d_0 per pair, metres.
    pub reference_distance: Vec<f64>,
    scale: f64,
}

impl CompressionMeter {
    /// For frames of markers named `labels`, measured against `reference` (per label, metres:
    /// the frame `opts.reference_frame` names, which the messages cite) with `opts.scale`.
    pub fn new(
        labels: &[String],
        reference: &[DVec3],
        set: &MarkerSet,
        opts: &CompressionOptions,
    ) -> Result<CompressionMeter> {
        check_options(opts)?;
        let r = opts.reference_frame;
        let index = |name: &str, pair: &str| {
            labels.iter().position(|l| l == name).ok_or_else(|| {
                Error::invalid_field(
                    "compression",
                    format!("pairs[{pair}]"),
                    format!("wrinkle pair '{pair}': marker '{name}' is not in the take"),
                )
            })
        };
        let mut meter = CompressionMeter {
            ends: Vec::new(),
            rest: Vec::new(),
            reference_distance: Vec::new(),
            scale: opts.scale,
        };
        for pair in &set.wrinkle_pairs {
            let ab = [
                index(&pair.markers[0], &pair.name)?,
                index(&pair.markers[1], &pair.name)?,
            ];
            let rest = ab.map(|m| reference.get(m).copied().unwrap_or(DVec3::NAN));
            let d0 = rest[0].distance(rest[1]);
            if !d0.is_finite() {
                return Err(Error::invalid_field(
                    "compression",
                    format!("pairs[{}]", pair.name),
                    format!(
                        "wrinkle pair '{}': a marker is missing at reference frame {r}",
                        pair.name
                    ),
                ));
            }
            if d0 <= 0.0 {
                return Err(Error::invalid_field(
                    "compression",
                    format!("pairs[{}]", pair.name),
                    format!(
                        "wrinkle pair '{}': its markers coincide at reference frame {r}",
                        pair.name
                    ),
                ));
            }
            meter.ends.push(ab);
            meter.rest.push(rest);
            meter.reference_distance.push(d0);
        }
        Ok(meter)
    }

    /// p of each pair for one frame of `markers` (the labels' order), its motion from the
    /// reference amplified by `amplify`, into `out` (cleared first); NaN where a marker of the
    /// pair is missing.
    pub fn rates(&self, markers: &[DVec3], amplify: f64, out: &mut Vec<f64>) {
        out.clear();
        for ((ab, rest), &d0) in self
            .ends
            .iter()
            .zip(&self.rest)
            .zip(&self.reference_distance)
        {
            let at = |k: usize| {
                let now = markers.get(ab[k]).copied().unwrap_or(DVec3::NAN);
                rest[k] + amplify * (now - rest[k])
            };
            let df = at(0).distance(at(1));
            out.push(if df.is_finite() {
                crate::deform::compression_rate(d0, df, self.scale)
            } else {
                f64::NAN
            });
        }
    }
}

/// p as blend weights: a missing value is 0 (no wrinkle).
pub fn blend_weights(p: &[f64]) -> Vec<f32> {
    p.iter()
        .map(|&p| if p.is_finite() { p as f32 } else { 0.0 })
        .collect()
}

/// The scale and amplification as numbers eq. 8.33 can take.
fn check_options(opts: &CompressionOptions) -> Result<()> {
    if !(opts.scale.is_finite() && opts.scale >= 0.0) {
        return Err(Error::invalid_field(
            "compression",
            "scale",
            format!("scale {} must be a non-negative number", opts.scale),
        ));
    }
    if !(opts.amplify.is_finite() && opts.amplify >= 0.0) {
        return Err(Error::invalid_field(
            "compression",
            "amplify",
            format!(
                "amplification {} must be a non-negative number",
                opts.amplify
            ),
        ));
    }
    Ok(())
}

/// The compression track of every wrinkle pair of `set` over `take`.
pub fn compression_track(
    take: &Take,
    set: &MarkerSet,
    opts: &CompressionOptions,
) -> Result<CompressionTrack> {
    check_options(opts)?;
    let r = opts.reference_frame;
    if r >= take.frames() {
        return Err(Error::invalid_field(
            "compression",
            "reference_frame",
            format!(
                "reference frame {r} is out of range: the take has {} frames",
                take.frames()
            ),
        ));
    }
    let frame = |f: usize| -> Vec<DVec3> {
        (0..take.markers())
            .map(|m| DVec3::from(take.position(f, m)))
            .collect()
    };
    let meter = CompressionMeter::new(&take.labels, &frame(r), set, opts)?;
    let mut p = Vec::with_capacity(take.frames() * meter.ends.len());
    let mut rates = Vec::new();
    for f in 0..take.frames() {
        meter.rates(&frame(f), opts.amplify, &mut rates);
        p.extend_from_slice(&rates);
    }
    Ok(CompressionTrack {
        pairs: set.wrinkle_pairs.iter().map(|w| w.name.clone()).collect(),
        areas: set.wrinkle_pairs.iter().map(|w| w.area.clone()).collect(),
        rate_hz: take.rate_hz,
        options: opts.clone(),
        reference_distance: meter.reference_distance,
        p,
    })
}
