//! Geometric modification of a head (thesis §8.2.2, Legde et al. 2018 "AgeRegression"): a
//! trigonometric polynomial in spherical coordinates about the head centre (the face frame's
//! origin) scales each vertex's distance R from it,
//!
//!   R_young = R_old · (1 + k_h·h + k_nb·nb + k_nt·nt + k_ch·ch)            (eq. 8.4)
//!   h  = |cos(θ)^n_h|                                                     (eq. 8.5)
//!   nb = |cos(θ − α_nb)^n_nb| · |cos(φ)^m_nb|  (and nt, ch alike)         (eq. 8.6–8.8)
//!
//! with θ the half polar angle from the face's up axis (the thesis halves it so the back of the
//! head is left alone) and φ the azimuth from the face's forward axis. Only positions move: the
//! topology, and so every correspondence, stays valid.

use crate::error::{Error, Result};
use crate::face_frame::FaceFrame;
use crate::mesh::Mesh;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// One local term of eq. 8.6–8.8: coefficient k, exponents n (θ) and m (φ), shift α (degrees).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Term {
    /// Coefficient k: relative change of R where the term is 1 (negative shrinks, 0 turns it off).
    #[serde(default)]
    pub k: f64,
    /// Exponent n on cos(θ − α).
    #[serde(default = "one")]
    pub n: f64,
    /// Exponent m on cos(φ); unused by the whole-head term.
    #[serde(default = "one")]
    pub m: f64,
    /// Shift α of the polar angle, degrees; unused by the whole-head term.
    #[serde(default)]
    pub alpha_deg: f64,
}

fn one() -> f64 {
    1.0
}

impl Term {
    /// The term that changes nothing (k = 0).
    pub const NONE: Term = Term {
        k: 0.0,
        n: 1.0,
        m: 1.0,
        alpha_deg: 0.0,
    };

    /// |cos(θ − α)^n| · |cos(φ)^m|.
    fn value(&self, theta: f64, phi: f64) -> f64 {
        let a = (theta - self.alpha_deg.to_radians())
            .cos()
            .powf(self.n)
            .abs();
        let b = phi.cos().powf(self.m).abs();
        // cos < 0 to a fractional power is NaN: such a point lies outside the term's lobe.
        let v = a * b;
        if v.is_finite() {
            v
        } else {
            0.0
        }
    }
}

/// The parameters of eq. 8.4: the whole head (eq. 8.5, θ only), nose bridge, nose tip, cheeks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MorphParams {
    /// Whole-head term (eq. 8.5): only `k` and `n` are used.
    #[serde(default = "no_term")]
    pub head: Term,
    /// Nose bridge term (eq. 8.6).
    #[serde(default = "no_term")]
    pub nose_bridge: Term,
    /// Nose tip term (eq. 8.7).
    #[serde(default = "no_term")]
    pub nose_tip: Term,
    /// Cheeks term (eq. 8.8).
    #[serde(default = "no_term")]
    pub cheeks: Term,
}

fn no_term() -> Term {
    Term::NONE
}

impl MorphParams {
    /// Parameters that leave every vertex where it is.
    pub const IDENTITY: MorphParams = MorphParams {
        head: Term::NONE,
        nose_bridge: Term::NONE,
        nose_tip: Term::NONE,
        cheeks: Term::NONE,
    };

    /// Presets: a child-like face (larger cranium, flatter nose bridge, smaller nose, fuller
    /// cheeks) and exaggerated shapes in the manner of thesis Fig. 8.10.
    pub const PRESETS: &'static [&'static str] =
        &["none", "child", "toddler", "round", "long", "alien"];

    /// The parameters of a preset named in `PRESETS`; `None` for any other name.
    pub fn preset(name: &str) -> Option<MorphParams> {
        let t = |k, n, m, alpha_deg| Term { k, n, m, alpha_deg };
        let p = |head, nose_bridge, nose_tip, cheeks| MorphParams {
            head,
            nose_bridge,
            nose_tip,
            cheeks,
        };
        Some(match name {
            "none" => MorphParams::IDENTITY,
            "child" => p(
                t(0.10, 4.0, 1.0, 0.0),
                t(-0.05, 40.0, 8.0, 40.0),
                t(-0.06, 60.0, 12.0, 50.0),
                t(0.05, 30.0, 1.0, 55.0),
            ),
            "toddler" => p(
                t(0.18, 4.0, 1.0, 0.0),
                t(-0.08, 40.0, 8.0, 40.0),
                t(-0.10, 60.0, 12.0, 50.0),
                t(0.08, 30.0, 1.0, 55.0),
            ),
            "round" => p(
                t(0.0, 1.0, 1.0, 0.0),
                Term::NONE,
                Term::NONE,
                t(0.22, 12.0, 1.0, 58.0),
            ),
            "long" => p(
                t(-0.12, 1.0, 1.0, 0.0),
                Term::NONE,
                t(0.08, 60.0, 12.0, 50.0),
                t(0.10, 8.0, 2.0, 70.0),
            ),
            "alien" => p(
                t(0.35, 6.0, 1.0, 0.0),
                t(-0.10, 40.0, 8.0, 40.0),
                t(-0.15, 60.0, 12.0, 50.0),
                t(-0.10, 30.0, 1.0, 60.0),
            ),
            _ => return None,
        })
    }

    /// A preset name, or a TOML file of parameters.
    pub fn resolve(name_or_path: &str) -> Result<MorphParams> {
        if let Some(p) = MorphParams::preset(name_or_path) {
            return Ok(p);
        }
        let path = std::path::Path::new(name_or_path);
        if !path.exists() {
            return Err(Error::invalid(
                "morph",
                format!(
                    "'{name_or_path}' is neither a morph preset ({}) nor a file",
                    MorphParams::PRESETS.join(", ")
                ),
            ));
        }
        let text = crate::io::read_text(path)?;
        let p: MorphParams =
            toml::from_str(&text).map_err(|e| crate::markerset::toml_error(path, &text, &e))?;
        for (name, t) in [
            ("head", p.head),
            ("nose_bridge", p.nose_bridge),
            ("nose_tip", p.nose_tip),
            ("cheeks", p.cheeks),
        ] {
            if ![t.k, t.n, t.m, t.alpha_deg].iter().all(|x| x.is_finite()) || t.n < 0.0 || t.m < 0.0
            {
                return Err(Error::format(
                    path,
                    name,
                    "k, n, m and alpha_deg must be finite, n and m ≥ 0",
                ));
            }
        }
        Ok(p)
    }

    /// 1 + Σ k·term at a point with half polar angle `theta` and azimuth `phi` (eq. 8.4).
    pub fn factor(&self, theta: f64, phi: f64) -> f64 {
        1.0 + self.head.k * theta.cos().powf(self.head.n).abs()
            + self.nose_bridge.k * self.nose_bridge.value(theta, phi)
            + self.nose_tip.k * self.nose_tip.value(theta, phi)
            + self.cheeks.k * self.cheeks.value(theta, phi)
    }
}

/// The displacement of point `p` (eq. 8.4 about `frame`'s origin): p_young − p.
pub fn displacement(frame: &FaceFrame, params: &MorphParams, p: DVec3) -> DVec3 {
    let (polar, azimuth) = frame.spherical(p);
    let f = params.factor(0.5 * polar, azimuth);
    (p - frame.origin) * (f - 1.0)
}

/// `mesh` with every vertex moved by eq. 8.4. Added as p + (p − c)·(f − 1), so k = 0 leaves
/// every coordinate bit for bit. Normals are dropped (they no longer hold); UVs and triangles stay.
/// A morph target (a rig's blendshape) is the face it poses, morphed as the rest is: its offset
/// becomes morph(p + d) − morph(p), so a longer head's jaw opens the longer way.
pub fn morph(mesh: &Mesh, frame: &FaceFrame, params: &MorphParams) -> Mesh {
    let moved = |p: [f32; 3]| {
        let q = DVec3::from(p.map(f64::from));
        let d = displacement(frame, params, q).as_vec3().to_array();
        // A zero displacement leaves the coordinate alone (−0.0 + 0.0 would be +0.0).
        [0, 1, 2].map(|i| if d[i] == 0.0 { p[i] } else { p[i] + d[i] })
    };
    let positions: Vec<[f32; 3]> = mesh.positions.iter().map(|&p| moved(p)).collect();
    let identity = *params == MorphParams::IDENTITY;
    let morph_targets = if identity {
        mesh.morph_targets.clone()
    } else {
        mesh.morph_targets
            .iter()
            .map(|t| crate::mesh::MorphTarget {
                name: t.name.clone(),
                // In f64 as d + (D(p + d) − D(p)), D eq. 8.4's displacement: a small offset
                // keeps its digits, which a difference of morphed f32 positions would lose.
                position_deltas: t
                    .position_deltas
                    .iter()
                    .zip(&mesh.positions)
                    .map(|(d, p)| {
                        let (q, d) = (DVec3::from(p.map(f64::from)), DVec3::from(d.map(f64::from)));
                        let change =
                            displacement(frame, params, q + d) - displacement(frame, params, q);
                        (d + change).as_vec3().to_array()
                    })
                    .collect(),
            })
            .collect()
    };
    Mesh {
        positions,
        normals: if identity { mesh.normals.clone() } else { None },
        morph_targets,
        ..mesh.clone()
    }
}

/// The face frame of `mesh` from its correspondence's vertices (as retargeting estimates it).
pub fn mesh_face_frame(
    mesh: &Mesh,
    correspondence: &crate::markerset::Correspondence,
    set: &crate::markerset::MarkerSet,
) -> Result<FaceFrame> {
    let (mut names, mut points) = (Vec::new(), Vec::new());
    for (name, &v) in &correspondence.vertices {
        let p = mesh.positions.get(v as usize).ok_or_else(|| {
            Error::invalid_field(
                "correspondence",
                format!("vertices[{name}]"),
                format!("'{name}' names vertex {v} of {}", mesh.vertex_count()),
            )
        })?;
        names.push(name.clone());
        points.push(p.map(f64::from));
    }
    FaceFrame::from_markers(&names, &points, set)
}
