//! The RBF network of thesis §8.3.1 (eq. 8.9–8.17) with the conventions of ARCHITECTURE.md:
//! r = |s − s_i| / L, h_i = min_{j≠i} |s_i − s_j| / L belonging to centre i (column i of Φ),
//! W = pinv(Φ)·T through an SVD. An optional affine term ([Φ P; Pᵀ 0], P = [1 x y z]) makes
//! the network reproduce any affine map exactly, which the plain thesis network cannot.

use crate::error::{Error, Result};
use glam::DVec3;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Radial functions of the thesis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Kernel {
    /// exp(−r² / 2h²), eq. 8.12.
    Gaussian,
    /// √(r² + h²), eq. 8.11.
    Multiquadric,
    /// √(r + 2r² + 2r³ + 2r⁴ + h), the thesis' own, eq. 8.17.
    Polynomial,
}

impl Kernel {
    /// Every kernel, e.g. to compare them all in a leave-out evaluation.
    pub const ALL: [Kernel; 3] = [Kernel::Gaussian, Kernel::Multiquadric, Kernel::Polynomial];

    /// The kernel's name as the CLI and saved options spell it (`multiquadric`).
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Gaussian => "gaussian",
            Kernel::Multiquadric => "multiquadric",
            Kernel::Polynomial => "polynomial",
        }
    }

    /// φ(r) for a centre of width h (both in units of L).
    pub fn eval(self, r: f64, h: f64) -> f64 {
        match self {
            Kernel::Gaussian => (-r * r / (2.0 * h * h)).exp(),
            Kernel::Multiquadric => (r * r + h * h).sqrt(),
            Kernel::Polynomial => {
                let r2 = r * r;
                (r + 2.0 * r2 + 2.0 * r2 * r + 2.0 * r2 * r2 + h).sqrt()
            }
        }
    }
}

/// A trained network: F(s) = Σ w_i φ_i(s) (+ a·[1 s] with the affine term).
#[derive(Clone, Debug)]
pub struct RbfNetwork {
    /// The radial function φ of every centre.
    pub kernel: Kernel,
    /// Length unit L, in the units of the source points.
    pub length_unit: f64,
    /// The centres s_i: the training source points, in source units.
    pub centres: Vec<DVec3>,
    /// Per-centre width h_i, in units of L.
    pub widths: Vec<f64>,
    /// N × 3 kernel weights.
    weights: DMatrix<f64>,
    /// 4 × 3 affine part (rows: constant, x, y, z), when trained with one.
    affine: Option<DMatrix<f64>>,
    /// Ratio of the largest to the smallest singular value kept by the pseudo-inverse.
    pub condition: f64,
}

/// Singular values below this fraction of the largest are dropped by the pseudo-inverse (the
/// rcond of numpy.linalg.pinv is 1e-15; a little more keeps near-singular kernels finite).
const RCOND: f64 = 1e-13;

impl RbfNetwork {
    /// Trains on `(source, target)` pairs; `names` name the pairs in errors. Coincident sources
    /// make Φ singular (two equal rows) and are an error naming both, never a NaN network.
    pub fn train(
        kernel: Kernel,
        length_unit: f64,
        names: &[String],
        source: &[DVec3],
        target: &[DVec3],
        affine: bool,
    ) -> Result<RbfNetwork> {
        let n = source.len();
        if n != target.len() || n != names.len() {
            return Err(Error::invalid(
                "rbf",
                format!(
                    "{n} sources, {} targets and {} names",
                    target.len(),
                    names.len()
                ),
            ));
        }
        let need = if affine { 4 } else { 2 };
        if n < need {
            return Err(Error::invalid(
                "rbf",
                format!("{n} correspondence pairs; at least {need} are needed"),
            ));
        }
        if !(length_unit.is_finite() && length_unit > 0.0) {
            return Err(Error::invalid_field(
                "rbf",
                "length_unit",
                format!("length unit L = {length_unit} must be positive"),
            ));
        }
        for (i, (s, t)) in source.iter().zip(target).enumerate() {
            if !s.is_finite() || !t.is_finite() {
                return Err(Error::invalid_field(
                    "rbf",
                    format!("markers[{}]", names[i]),
                    format!("marker '{}' has no finite position", names[i]),
                ));
            }
        }
        let mut widths = vec![f64::INFINITY; n];
        for i in 0..n {
            for j in 0..n {
                if i == j {
                    continue;
                }
                let d = (source[i] - source[j]).length() / length_unit;
                if d <= 1e-9 {
                    return Err(Error::invalid_field(
                        "rbf",
                        format!("markers[{}]", names[i]),
                        format!(
                            "markers '{}' and '{}' coincide (singular configuration)",
                            names[i], names[j]
                        ),
                    ));
                }
                widths[i] = widths[i].min(d);
            }
        }
        if affine && is_flat(source) {
            return Err(Error::invalid(
                "rbf",
                format!(
                    "the {n} source markers are coplanar or collinear; an affine term needs them \
                 spread in 3D (use the thesis mode)"
                ),
            ));
        }
        let m = n + if affine { 4 } else { 0 };
        let mut a = DMatrix::<f64>::zeros(m, m);
        for j in 0..n {
            for i in 0..n {
                let r = (source[j] - source[i]).length() / length_unit;
                a[(j, i)] = kernel.eval(r, widths[i]);
            }
            if affine {
                let p = polynomial_row(source[j], length_unit);
                for (k, v) in p.iter().enumerate() {
                    a[(j, n + k)] = *v;
                    a[(n + k, j)] = *v;
                }
            }
        }
        let mut t = DMatrix::<f64>::zeros(m, 3);
        for (j, p) in target.iter().enumerate() {
            for k in 0..3 {
                t[(j, k)] = p[k];
            }
        }
        let svd = a.svd(true, true);
        let largest = svd.singular_values.max();
        let kept: Vec<f64> = svd
            .singular_values
            .iter()
            .copied()
            .filter(|s| *s > RCOND * largest)
            .collect();
        let smallest = kept.iter().copied().fold(f64::INFINITY, f64::min);
        let pinv = svd
            .pseudo_inverse(RCOND * largest)
            .map_err(|e| Error::invalid("rbf", format!("pseudo-inverse failed: {e}")))?;
        let w = pinv * t;
        if w.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "rbf",
                "the trained weights are not finite (degenerate configuration)",
            ));
        }
        Ok(RbfNetwork {
            kernel,
            length_unit,
            centres: source.to_vec(),
            widths,
            weights: w.rows(0, n).into_owned(),
            affine: affine.then(|| w.rows(n, 4).into_owned()),
            condition: largest / smallest,
        })
    }

    /// F(s), eq. 8.9.
    pub fn eval(&self, s: DVec3) -> DVec3 {
        let n = self.centres.len();
        let phi = DVector::from_iterator(
            n,
            self.centres
                .iter()
                .zip(&self.widths)
                .map(|(c, h)| self.kernel.eval((s - *c).length() / self.length_unit, *h)),
        );
        let mut out = self.weights.tr_mul(&phi);
        if let Some(a) = &self.affine {
            let p = DVector::from_row_slice(&polynomial_row(s, self.length_unit));
            out += a.tr_mul(&p);
        }
        DVec3::new(out[0], out[1], out[2])
    }
}

/// Whether the points span less than 3D (smallest spread below 1e-6 of the largest).
fn is_flat(points: &[DVec3]) -> bool {
    let c = points.iter().copied().sum::<DVec3>() / points.len() as f64;
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = nalgebra::Vector3::new(p.x - c.x, p.y - c.y, p.z - c.z);
        cov += d * d.transpose();
    }
    let ev = cov.symmetric_eigenvalues();
    ev.min() <= 1e-12 * ev.max()
}

/// [1, x/L, y/L, z/L]: scaled like r so the affine block is conditioned like Φ.
fn polynomial_row(s: DVec3, length_unit: f64) -> [f64; 4] {
    [1.0, s.x / length_unit, s.y / length_unit, s.z / length_unit]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> (Vec<String>, Vec<DVec3>) {
        let mut pts = Vec::new();
        for i in 0..12 {
            let t = i as f64 * 0.7;
            pts.push(DVec3::new(
                t.sin() * 0.08,
                (t * 1.3).cos() * 0.1,
                (t * 0.4).sin() * 0.05,
            ));
        }
        ((0..12).map(|i| format!("m{i}")).collect(), pts)
    }

    #[test]
    fn reproduces_training_pairs_for_every_kernel() {
        let (names, src) = cloud();
        let dst: Vec<DVec3> = src
            .iter()
            .map(|p| DVec3::new(p.x * 30.0 + p.y * p.y * 100.0, p.y * 25.0, p.z * 40.0 + 1.0))
            .collect();
        for kernel in Kernel::ALL {
            for affine in [false, true] {
                let net = RbfNetwork::train(kernel, 0.1, &names, &src, &dst, affine).unwrap();
                for (s, t) in src.iter().zip(&dst) {
                    let err = (net.eval(*s) - *t).length();
                    assert!(err < 1e-8, "{kernel:?} affine {affine}: {err}");
                }
            }
        }
    }

    #[test]
    fn affine_term_reproduces_an_affine_map_everywhere() {
        let (names, src) = cloud();
        let map = |p: DVec3| DVec3::new(2.0 * p.x + 0.3 * p.y, -p.z + 0.5, 1.5 * p.y + p.x) * 10.0;
        let dst: Vec<DVec3> = src.iter().map(|p| map(*p)).collect();
        for kernel in Kernel::ALL {
            let net = RbfNetwork::train(kernel, 0.1, &names, &src, &dst, true).unwrap();
            let probe = DVec3::new(0.03, -0.02, 0.04);
            let err = (net.eval(probe) - map(probe)).length();
            assert!(err < 1e-7, "{kernel:?}: {err}");
        }
    }

    #[test]
    fn coincident_markers_are_named_not_nan() {
        let (names, mut src) = cloud();
        src[5] = src[2];
        let e = RbfNetwork::train(Kernel::Polynomial, 0.1, &names, &src, &src, false)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("'m2'") && e.contains("'m5'") && e.contains("singular"),
            "{e}"
        );
        let (names, mut src) = cloud();
        src[0] = DVec3::NAN;
        let e = RbfNetwork::train(Kernel::Gaussian, 0.1, &names, &src, &src, false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("'m0'"), "{e}");
    }

    #[test]
    fn kernels_follow_the_thesis_formulas() {
        assert!((Kernel::Gaussian.eval(1.0, 1.0) - (-0.5f64).exp()).abs() < 1e-15);
        assert!((Kernel::Multiquadric.eval(3.0, 4.0) - 5.0).abs() < 1e-15);
        // √(1 + 2 + 2 + 2 + 2) = 3
        assert!((Kernel::Polynomial.eval(1.0, 2.0) - 3.0).abs() < 1e-15);
    }
}
