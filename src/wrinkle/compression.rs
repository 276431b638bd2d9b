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
        self.p[frame * n..(frame + 1) * n]
            .iter()
            .map(|&p| if p.is_finite() { p as f32 } else { 0.0 })
            .collect()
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

/// The compression track of every wrinkle pair of `set` over `take`.
pub fn compression_track(
    take: &Take,
    set: &MarkerSet,
    opts: &CompressionOptions,
) -> Result<CompressionTrack> {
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
    let index = |name: &str, pair: &str| {
        take.marker_index(name).ok_or_else(|| {
            Error::invalid_field(
                "compression",
                format!("pairs[{pair}]"),
                format!("wrinkle pair '{pair}': marker '{name}' is not in the take"),
            )
        })
    };
    let mut ends = Vec::new();
    let mut reference_distance = Vec::new();
    for pair in &set.wrinkle_pairs {
        let (a, b) = (
            index(&pair.markers[0], &pair.name)?,
            index(&pair.markers[1], &pair.name)?,
        );
        let (pa, pb) = (
            DVec3::from(take.position(r, a)),
            DVec3::from(take.position(r, b)),
        );
        let d0 = pa.distance(pb);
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
        ends.push((a, b, pa, pb));
        reference_distance.push(d0);
    }
    let mut p = Vec::with_capacity(take.frames() * ends.len());
    for f in 0..take.frames() {
        for (&(a, b, ra, rb), &d0) in ends.iter().zip(&reference_distance) {
            let at = |m: usize, rest: DVec3| {
                rest + opts.amplify * (DVec3::from(take.position(f, m)) - rest)
            };
            let df = at(a, ra).distance(at(b, rb));
            p.push(if df.is_finite() {
                crate::deform::compression_rate(d0, df, opts.scale)
            } else {
                f64::NAN
            });
        }
    }
    Ok(CompressionTrack {
        pairs: set.wrinkle_pairs.iter().map(|w| w.name.clone()).collect(),
        areas: set.wrinkle_pairs.iter().map(|w| w.area.clone()).collect(),
        rate_hz: take.rate_hz,
        options: opts.clone(),
        reference_distance,
        p,
    })
}
