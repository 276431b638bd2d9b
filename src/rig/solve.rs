//! Blendshape weights from markers (Deng et al. 2006, Seol et al. 2011 describe the family): per
//! frame, the weights w in [0, 1] minimising
//!   ½‖B w − y‖² + ½ λ_t ‖w − w_prev‖² + λ_s Σ w,
//! B the targets' marker displacements (`RigBasis`), y the frame's retargeted marker
//! displacements plus the rest pose's own (B w_rest), w_prev the previous frame's answer: a
//! causal temporal smoothness (it also holds shapes no marker sees where they were) and a
//! sparsity term that leaves a shape at 0 unless the markers ask for it. Causal, so the same
//! solver runs behind a live source.

use super::basis::RigBasis;
use super::qp::BoxQp;
use crate::deform::frames::FrameMapper;
use crate::error::{Error, Result};
use crate::mocap::Take;
use crate::retarget::align::Similarity;
use crate::retarget::{Retarget, TakeReader};
use glam::DVec3;
use serde::Serialize;

/// The expression the take's rest frame holds, in the rig's terms.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum RestPose {
    /// The rig's neutral (all weights 0): a performer's rest frame is a neutral face.
    #[default]
    Neutral,
    /// Weights given per target (e.g. the rig's own weights at the frame the take rests on).
    Weights(Vec<f64>),
    /// Fitted from the take's rest markers: their shape, similarity-aligned onto the mesh's
    /// markers, less the mesh's, solved for weights. For a take of the rig's own face (or one
    /// built like it); on another performer it reads identity as expression.
    FromTake,
}

/// How the weights are solved.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveOptions {
    /// λ_t over the mean of diag(BᵀB) (the targets' mean marker energy): pull towards the
    /// previous frame's weights.
    pub smoothness: f64,
    /// λ_s over the mean of diag(BᵀB): cost per unit of weight.
    pub sparsity: f64,
    /// What the rest frame holds.
    pub rest: RestPose,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            smoothness: 0.001,
            sparsity: 0.0001,
            rest: RestPose::Neutral,
        }
    }
}

/// Solves one frame after another (warm-started, nothing allocated per frame).
pub struct BlendshapeSolver {
    /// B, column-major: `b[s * rows + r]`, rows = 3 × markers.
    b: Vec<f64>,
    rows: usize,
    qp: BoxQp,
    /// λ_t and λ_s, in units of the targets' mean marker energy.
    smooth: f64,
    sparse: f64,
    /// B w_rest.
    rest_y: Vec<f64>,
    rest: Vec<f64>,
    weights: Vec<f64>,
    previous: Vec<f64>,
    c: Vec<f64>,
    y: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

/// One frame's answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSolve<'a> {
    /// Weight per target, in [0, 1].
    pub weights: &'a [f64],
    /// RMS over the markers of |B w − y|, mesh units.
    pub residual: f64,
}

impl BlendshapeSolver {
    /// The solver for `basis` with rest weights `rest` (one per target, in [0, 1]).
    pub fn new(basis: &RigBasis, opts: &SolveOptions, rest: &[f64]) -> Result<BlendshapeSolver> {
        let (shapes, markers) = (basis.shapes.len(), basis.markers.len());
        if rest.len() != shapes || rest.iter().any(|w| !(0.0..=1.0).contains(w)) {
            return Err(Error::invalid_field(
                "rest weights",
                "rest_weights",
                format!(
                    "{} rest weights for {shapes} targets, each in [0, 1]",
                    rest.len()
                ),
            ));
        }
        for (name, x) in [("smoothness", opts.smoothness), ("sparsity", opts.sparsity)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(Error::invalid_field(
                    "blendshape solve",
                    name,
                    format!("{name} {x} must be 0 or more"),
                ));
            }
        }
        let rows = 3 * markers;
        let b: Vec<f64> = (0..shapes)
            .flat_map(|s| (0..markers).flat_map(move |m| basis.delta(s, m).to_array()))
            .collect();
        let mut q = vec![0.0; shapes * shapes];
        for i in 0..shapes {
            for j in 0..shapes {
                q[i * shapes + j] = dot(&b[i * rows..(i + 1) * rows], &b[j * rows..(j + 1) * rows]);
            }
        }
        let mean_diag = ((0..shapes).map(|i| q[i * shapes + i]).sum::<f64>() / shapes as f64)
            .max(f64::MIN_POSITIVE);
        // Both terms in units of the targets' mean marker energy; targets no marker sees are
        // then held where they were (Q stays positive definite).
        let smooth = opts.smoothness.max(1e-6) * mean_diag;
        let sparse = opts.sparsity * mean_diag;
        for i in 0..shapes {
            q[i * shapes + i] += smooth;
        }
        let mut rest_y = vec![0.0; rows];
        for (s, &w) in rest.iter().enumerate() {
            for (y, bs) in rest_y.iter_mut().zip(&b[s * rows..(s + 1) * rows]) {
                *y += w * bs;
            }
        }
        Ok(BlendshapeSolver {
            qp: BoxQp::new(shapes, q),
            b,
            rows,
            smooth,
            sparse,
            rest_y,
            rest: rest.to_vec(),
            weights: rest.to_vec(),
            previous: rest.to_vec(),
            c: vec![0.0; shapes],
            y: vec![0.0; rows],
            lo: vec![0.0; shapes],
            hi: vec![1.0; shapes],
        })
    }

    /// Targets solved for.
    pub fn shapes(&self) -> usize {
        self.weights.len()
    }

    /// Starts again from the rest pose (a new take, or after a break in a live stream).
    pub fn reset(&mut self) {
        self.weights.copy_from_slice(&self.rest);
        self.previous.copy_from_slice(&self.rest);
    }

    /// The next frame: `deltas` are the markers' displacements from rest on the mesh, mesh units,
    /// in the basis' marker order.
    pub fn solve_frame(&mut self, deltas: &[[f32; 3]]) -> Result<FrameSolve<'_>> {
        if 3 * deltas.len() != self.rows {
            return Err(Error::invalid_field(
                "blendshape solve",
                "deltas",
                format!(
                    "{} marker displacements for {} markers",
                    deltas.len(),
                    self.rows / 3
                ),
            ));
        }
        for ((y, r), d) in self
            .y
            .chunks_exact_mut(3)
            .zip(self.rest_y.chunks_exact(3))
            .zip(deltas)
        {
            for k in 0..3 {
                y[k] = f64::from(d[k]) + r[k];
            }
        }
        let rows = self.rows;
        for s in 0..self.c.len() {
            self.c[s] = dot(&self.b[s * rows..(s + 1) * rows], &self.y)
                + self.smooth * self.previous[s]
                - self.sparse;
        }
        self.qp
            .solve(&self.c, &self.lo, &self.hi, &mut self.weights);
        self.previous.copy_from_slice(&self.weights);
        // Residual B w − y, marker by marker.
        let mut sum = 0.0;
        for r in 0..rows {
            let fit: f64 = (0..self.c.len())
                .map(|s| self.b[s * rows + r] * self.weights[s])
                .sum();
            sum += (fit - self.y[r]).powi(2);
        }
        Ok(FrameSolve {
            weights: &self.weights,
            residual: (sum / (rows / 3).max(1) as f64).sqrt(),
        })
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Weights per frame of a take, with the shapes' names.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Curves {
    /// The targets' names.
    pub shapes: Vec<String>,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// `weights[f * shapes + s]`, in [0, 1].
    pub weights: Vec<f32>,
    /// Per frame, RMS marker residual of the fit, mesh units.
    pub residual: Vec<f64>,
    /// The rest pose's weights the solve started from.
    pub rest: Vec<f64>,
}

impl Curves {
    /// Frames.
    pub fn frames(&self) -> usize {
        self.residual.len()
    }

    /// Frame `f`'s weights.
    pub fn frame(&self, f: usize) -> &[f32] {
        let s = self.shapes.len();
        &self.weights[f * s..(f + 1) * s]
    }

    /// The curves as CSV: `frame,time_s,` then one column per shape, one row per frame.
    pub fn to_csv(&self) -> String {
        let mut out = format!("frame,time_s,{}\n", self.shapes.join(","));
        for f in 0..self.frames() {
            out.push_str(&format!("{f},{:.6}", f as f64 / self.rate_hz));
            for w in self.frame(f) {
                out.push_str(&format!(",{w:.6}"));
            }
            out.push('\n');
        }
        out
    }
}

/// The rest frame's weights as `opts.rest` says.
pub fn rest_weights(
    basis: &RigBasis,
    retarget: &Retarget,
    opts: &SolveOptions,
) -> Result<Vec<f64>> {
    let shapes = basis.shapes.len();
    match &opts.rest {
        RestPose::Neutral => Ok(vec![0.0; shapes]),
        RestPose::Weights(w) => Ok(w.clone()),
        RestPose::FromTake => {
            let pick = |f: fn(&crate::retarget::RetargetedMarker) -> [f64; 3]| -> Vec<DVec3> {
                basis
                    .markers
                    .iter()
                    .filter_map(|n| retarget.markers.iter().find(|m| &m.name == n))
                    .map(|m| DVec3::from(f(m)))
                    .collect()
            };
            let (take, mesh) = (pick(|m| m.rest_in_take), pick(|m| m.position));
            let exact = SolveOptions {
                smoothness: 0.0,
                ..opts.clone()
            };
            let mut solver = BlendshapeSolver::new(basis, &exact, &vec![0.0; shapes])?;
            // The pose from the markers the rig moves least (a quarter of them, four at least),
            // which an expression barely moves; fitted to every marker, the similarity would
            // take part of the expression (an open jaw) for pose.
            let energy: Vec<f64> = (0..mesh.len())
                .map(|m| {
                    (0..shapes)
                        .map(|s| basis.delta(s, m).length_squared())
                        .sum()
                })
                .collect();
            let mut still: Vec<usize> = (0..mesh.len()).collect();
            still.sort_by(|&a, &b| energy[a].total_cmp(&energy[b]));
            still.truncate((mesh.len() / 4).max(4).min(mesh.len()));
            let pick_of = |p: &[DVec3]| still.iter().map(|&i| p[i]).collect::<Vec<_>>();
            let sim = Similarity::fit(&pick_of(&take), &pick_of(&mesh))
                .or_else(|| Similarity::fit(&take, &mesh))
                .ok_or_else(|| {
                    Error::invalid("rest pose", "the take's rest markers are collinear")
                })?;
            let shape: Vec<[f32; 3]> = take
                .iter()
                .zip(&mesh)
                .map(|(t, m)| (sim.apply(*t) - *m).as_vec3().to_array())
                .collect();
            Ok(solver.solve_frame(&shape)?.weights.to_vec())
        }
    }
}

/// Solves every frame of `take` (the expression alone: its head motion taken off) in order.
pub fn solve_take(
    take: &Take,
    retarget: &Retarget,
    basis: &RigBasis,
    opts: &SolveOptions,
) -> Result<Curves> {
    let rest = rest_weights(basis, retarget, opts)?;
    let mut solver = BlendshapeSolver::new(basis, opts, &rest)?;
    let mut mapper = FrameMapper::new(retarget, &basis.markers)?;
    let mut reader = TakeReader::new(retarget, take);
    let mut deltas = vec![[0.0f32; 3]; basis.markers.len()];
    let mut weights = Vec::with_capacity(take.frames() * basis.shapes.len());
    let mut residual = Vec::with_capacity(take.frames());
    for f in 0..take.frames() {
        mapper.map(reader.frame(take, f)?, &mut deltas)?;
        let answer = solver.solve_frame(&deltas)?;
        weights.extend(answer.weights.iter().map(|&w| w as f32));
        residual.push(answer.residual);
    }
    Ok(Curves {
        shapes: basis.shapes.clone(),
        rate_hz: take.rate_hz,
        weights,
        residual,
        rest,
    })
}
