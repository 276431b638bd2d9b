//! The three weight-determination methods of thesis §8.4.2, per vertex, in the 2D spherical
//! projection: candidates (marker, weight) before restriction and normalisation.

use super::voronoi::{dist, MarkerDiagram};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
/// How a binding's weights are determined (thesis §8.4.2).
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Biharmonic fields on the surface, cut open along the lip and lid lines (not in the
    /// thesis; bind/biharmonic.rs): exact at the markers, no damping between them.
    #[default]
    Biharmonic,
    /// Sibson coordinates over the markers' Voronoi diagram (eq. 8.30).
    NaturalNeighbour,
    /// A Gaussian of the spherical distance to every marker, no clusters (eq. 8.26).
    Gauss,
    /// The Gaussian limited to the marker's own Voronoi cell, σ from the cell's area
    /// (eq. 8.27–8.29).
    GaussVoronoi,
    /// Fitted to the mesh's own blendshapes (`bind::rig_fit`; not in the thesis): each target
    /// an example of how markers and skin move together, the biharmonic weights where the rig
    /// says nothing. Needs a mesh with morph targets.
    Rig,
}

impl Method {
    /// Every method that binds any mesh, the default first (`Rig` needs morph targets).
    pub const ALL: [Method; 4] = [
        Method::Biharmonic,
        Method::NaturalNeighbour,
        Method::Gauss,
        Method::GaussVoronoi,
    ];

    /// The method's name as the CLI and binding files spell it (kebab-case).
    pub fn name(self) -> &'static str {
        match self {
            Method::Biharmonic => "biharmonic",
            Method::NaturalNeighbour => "natural-neighbour",
            Method::Gauss => "gauss",
            Method::GaussVoronoi => "gauss-voronoi",
            Method::Rig => "rig",
        }
    }

    /// The default method's name (experiment files, the CLI).
    pub fn default_name() -> &'static str {
        Method::default().name()
    }

    /// The method `name()` names.
    pub fn parse(name: &str) -> Option<Method> {
        Method::ALL
            .into_iter()
            .chain([Method::Rig])
            .find(|m| m.name() == name)
    }
}

/// Weights below this are dropped: e^{-x} < 1e-4 changes no vertex visibly.
pub const NEGLIGIBLE: f64 = 1e-4;

/// Per-marker σ of the cell Gaussian. The thesis sets σ = a / 100 with a the cell area in its
/// Blender scene's units, which do not carry over to radians; here σ is half the radius of the
/// disc with the cell's area, so a vertex on the cell's rim keeps about e^{-2} ≈ 0.14.
pub fn cell_sigmas(diagram: &MarkerDiagram) -> Vec<f64> {
    diagram
        .cell_areas()
        .iter()
        .map(|a| 0.5 * (a / std::f64::consts::PI).sqrt())
        .collect()
}

/// What each method needs, computed once.
pub struct Weighting<'a> {
    /// The method to evaluate.
    pub method: Method,
    /// The markers' 2D spherical coordinates (radians), in binding order.
    pub markers: &'a [[f64; 2]],
    /// The markers' Voronoi diagram, for cells and Sibson coordinates.
    pub diagram: &'a MarkerDiagram,
    /// σ of eq. 8.26 (radians).
    pub sigma: f64,
    /// σ of each marker's cell (eq. 8.27).
    pub cell_sigma: &'a [f64],
}

impl Weighting<'_> {
    /// The candidates of a vertex at `p`, written into `out` (cleared first).
    pub fn candidates(
        &self,
        p: [f64; 2],
        out: &mut Vec<(u32, f64)>,
        scratch: &mut Vec<(usize, f64)>,
    ) {
        out.clear();
        match self.method {
            Method::Gauss => {
                let k = 1.0 / (2.0 * self.sigma * self.sigma);
                for (j, m) in self.markers.iter().enumerate() {
                    let w = (-dist(p, *m).powi(2) * k).exp();
                    if w > NEGLIGIBLE {
                        out.push((j as u32, w));
                    }
                }
            }
            Method::GaussVoronoi => {
                let j = self.diagram.owner(p);
                if j < self.markers.len() {
                    let s = self.cell_sigma[j];
                    let w = (-dist(p, self.markers[j]).powi(2) / (2.0 * s * s)).exp();
                    if w > NEGLIGIBLE {
                        out.push((j as u32, w));
                    }
                }
            }
            // Solved on the surface, not in the projection: `BiharmonicField::candidates`.
            Method::Biharmonic | Method::Rig => {}
            Method::NaturalNeighbour => {
                // Outside the markers' hull the ring's sites take the rest: that share is left
                // to the rigid head motion (the documented fallback).
                self.diagram.sibson(p, scratch);
                out.extend(
                    scratch
                        .iter()
                        .filter(|(s, w)| *s < self.markers.len() && *w > 0.0)
                        .map(|(s, w)| (*s as u32, *w)),
                );
            }
        }
    }
}

/// Keeps the `k` largest, rescaled so they carry the whole sum, then normalises so the sum is
/// at most 1 (§8.4.4). Writes `k` slots (weight 0 in unused ones); returns the final sum.
pub fn top_k(
    candidates: &mut [(u32, f64)],
    k: usize,
    markers: &mut [u32],
    weights: &mut [f32],
) -> f64 {
    let total: f64 = candidates.iter().map(|c| c.1).sum();
    candidates.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let kept = &candidates[..candidates.len().min(k)];
    let kept_sum: f64 = kept.iter().map(|c| c.1).sum();
    let target = total.min(1.0);
    let scale = if kept_sum > 0.0 {
        target / kept_sum
    } else {
        0.0
    };
    for s in 0..k {
        match kept.get(s) {
            Some(&(m, w)) => {
                markers[s] = m;
                weights[s] = (w * scale) as f32;
            }
            None => {
                markers[s] = 0;
                weights[s] = 0.0;
            }
        }
    }
    if kept_sum > 0.0 {
        target
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn top_k_keeps_the_sum_and_caps_it_at_one() {
        let mut c = vec![(0, 0.5), (1, 0.4), (2, 0.3), (3, 0.2)];
        let (mut m, mut w) = ([9u32; 2], [9f32; 2]);
        let sum = top_k(&mut c, 2, &mut m, &mut w);
        assert_eq!(m, [0, 1]);
        assert!((sum - 1.0).abs() < 1e-12);
        assert!((w[0] + w[1] - 1.0).abs() < 1e-6 && (w[0] / w[1] - 1.25).abs() < 1e-5);
        let mut c = vec![(4, 0.3)];
        let (mut m, mut w) = ([9u32; 3], [9f32; 3]);
        assert!((top_k(&mut c, 3, &mut m, &mut w) - 0.3).abs() < 1e-12);
        assert_eq!((m, w), ([4, 0, 0], [0.3, 0.0, 0.0]));
    }
}
