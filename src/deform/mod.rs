//! Per-frame deformation (thesis §8.4–8.7): the CPU reference path and the WGSL compute engine,
//! which must agree. `frames` prepares what both consume.

#[cfg(target_arch = "x86_64")]
mod avx512;
pub mod cpu;
pub mod engine;
pub mod frames;
pub mod normals;
pub mod partition;
pub mod stream;

/// s of eq. 8.33 (default 6).
pub const COMPRESSION_SCALE: f32 = 6.0;

/// Eq. 8.33, p = clamp(s·|d0 − df| / d0, 0, 1): the one CPU statement of it, called by the
/// take's compression track (`wrinkle`) and by `cpu::compression` on the mesh, the reference of
/// the GPU kernel (shaders/deform.wgsl `compression`). 0 where the rest distance d0 is not
/// positive.
pub fn compression_rate(d0: f64, df: f64, scale: f64) -> f64 {
    if d0 > 0.0 {
        (scale * (d0 - df).abs() / d0).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

use crate::error::{Error, Result};

/// What a run computes.
#[derive(Clone, Copy, Debug)]
pub struct RunOptions {
    /// Scale of the marker displacements (1 as captured): rest + amplify · delta.
    pub amplify: f32,
    /// Apply each frame's head pose, blended by the head weights (false: face motion only).
    pub head_motion: bool,
    /// Normals and tangents (positions only when false).
    pub normals: bool,
}

impl RunOptions {
    /// Positions alone, at `amplify`, with or without the head's motion.
    pub fn positions(amplify: f32, head_motion: bool) -> RunOptions {
        RunOptions {
            amplify,
            head_motion,
            normals: false,
        }
    }

    /// Refuses an amplification that is not a finite number of 0 or more: NaN would come
    /// back as every position NaN, a negative one as the expression turned inside out.
    pub fn validate(&self) -> crate::error::Result<()> {
        if self.amplify.is_finite() && self.amplify >= 0.0 {
            Ok(())
        } else {
            Err(crate::error::Error::invalid_field(
                "deform",
                "amplify",
                format!(
                    "amplify {} must be a finite number of 0 or more",
                    self.amplify
                ),
            ))
        }
    }
}

/// Sparse skinning weights: `k` (marker, weight) slots per vertex; weight 0 marks an unused slot.
#[derive(Clone, Debug, PartialEq)]
pub struct Influences {
    /// Slots per vertex.
    pub k: usize,
    /// `markers[v * k + s]`: the binding's marker index in slot `s` of vertex `v`.
    pub markers: Vec<u32>,
    /// `weights[v * k + s]`: that marker's weight (0 for an unused slot).
    pub weights: Vec<f32>,
}

impl Influences {
    /// Vertices the slots cover (0 when `k` is 0).
    pub fn vertex_count(&self) -> usize {
        self.weights.len().checked_div(self.k).unwrap_or(0)
    }

    /// Checks the slot arrays agree and every marker index is below `marker_count`.
    pub fn validate(&self, marker_count: usize) -> Result<()> {
        if self.k == 0
            || self.markers.len() != self.weights.len()
            || !self.weights.len().is_multiple_of(self.k)
        {
            return Err(Error::invalid(
                "influences",
                format!(
                    "{} markers and {} weights do not make whole vertices of {} slots",
                    self.markers.len(),
                    self.weights.len(),
                    self.k
                ),
            ));
        }
        if let Some(i) = self
            .markers
            .iter()
            .position(|&m| m as usize >= marker_count)
        {
            return Err(Error::invalid_field(
                "influences",
                format!("vertices[{}]", i / self.k),
                format!(
                    "vertex {} slot {} names marker {} of {marker_count}",
                    i / self.k,
                    i % self.k,
                    self.markers[i]
                ),
            ));
        }
        Ok(())
    }
}

/// Deterministic influences for benchmarks and engine tests: `k` distinct markers of `markers`
/// per vertex with weights summing to at most 1 (splitmix, seeded).
pub fn synthetic_influences(vertices: usize, k: usize, markers: usize, seed: u64) -> Influences {
    let mut rng = crate::clean::corrupt::Rng::new(seed);
    let k = k.min(markers).max(1);
    let mut out = Influences {
        k,
        markers: Vec::with_capacity(vertices * k),
        weights: Vec::with_capacity(vertices * k),
    };
    for _ in 0..vertices {
        let first = rng.range(0, markers - 1);
        let raw: Vec<f64> = (0..k).map(|_| 0.05 + rng.uniform()).collect();
        let total: f64 = raw.iter().sum::<f64>() / (0.7 + 0.3 * rng.uniform());
        for (s, w) in raw.iter().enumerate() {
            out.markers.push(((first + s * 7) % markers) as u32);
            out.weights.push((w / total) as f32);
        }
    }
    out
}
