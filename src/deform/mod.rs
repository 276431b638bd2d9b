//! Per-frame deformation: the CPU reference path and the WGSL compute path, which must agree.

pub mod cpu;
pub mod gpu;

use crate::error::{Error, Result};

/// Sparse skinning weights: `k` (marker, weight) slots per vertex; weight 0 marks an unused slot.
#[derive(Clone, Debug, PartialEq)]
pub struct Influences {
    pub k: usize,
    pub markers: Vec<u32>,
    pub weights: Vec<f32>,
}

impl Influences {
    pub fn vertex_count(&self) -> usize {
        if self.k == 0 {
            0
        } else {
            self.weights.len() / self.k
        }
    }

    /// Checks the slot arrays agree and every marker index is below `marker_count`.
    pub fn validate(&self, marker_count: usize) -> Result<()> {
        if self.k == 0
            || self.markers.len() != self.weights.len()
            || self.weights.len() % self.k != 0
        {
            return Err(Error::Invalid(format!(
                "influences: {} markers and {} weights do not make whole vertices of {} slots",
                self.markers.len(),
                self.weights.len(),
                self.k
            )));
        }
        if let Some(i) = self
            .markers
            .iter()
            .position(|&m| m as usize >= marker_count)
        {
            return Err(Error::Invalid(format!(
                "influences: vertex {} slot {} names marker {} of {marker_count}",
                i / self.k,
                i % self.k,
                self.markers[i]
            )));
        }
        Ok(())
    }
}
