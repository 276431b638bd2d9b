//! The rig's own path scored: the sampled take solved for the rig's weights (`rig::solve`), the
//! mesh posed by them and scored as any run, and the weights held to the true ones per shape.

use super::score::{score_positions, Groups, Run};
use super::Performance;
use crate::error::{Error, Result};
use crate::mocap::Take;
use crate::retarget::Retarget;
use crate::rig::basis::face_size;
use crate::rig::{solve_take, RigBasis, SolveOptions};
use serde::Serialize;

/// The run's name in reports.
pub const RUN: &str = "solve-blendshapes";

/// One shape's recovered weights.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ShapeScore {
    /// The target's name.
    pub name: String,
    /// Largest marker displacement at full weight, over the face's size.
    pub reach: f64,
    /// Whether the markers see it (`reach` > `rig::basis::SEEN`).
    pub seen: bool,
    /// RMS over the frames of (solved − true) weight.
    pub rms_error: f64,
    /// RMS over the frames of the true weight.
    pub rms_true: f64,
}

/// The blendshape solve against the truth.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct BlendshapeScore {
    /// Per shape, in the rig's order.
    pub shapes: Vec<ShapeScore>,
    /// RMS weight error over the shapes the markers see.
    pub rms_seen: f64,
    /// RMS weight error over the shapes the markers do not see.
    pub rms_unseen: f64,
    /// Mean over frames of the RMS marker residual, over the face's size.
    pub residual: f64,
    /// The rest pose's weights the solve assumed.
    pub rest: Vec<f64>,
}

/// Solves `take` (sampled from `perf`) for the rig's weights and scores what they pose.
pub(super) fn score_blendshapes(
    perf: &Performance,
    take: &Take,
    retarget: &Retarget,
    opts: &SolveOptions,
    groups: &Groups,
) -> Result<(Run, BlendshapeScore, Vec<f32>)> {
    let mesh = &perf.mesh;
    let basis = RigBasis::of_markers(mesh, retarget)?;
    let shapes = basis.shapes.len();
    // The truth first: a performance that is not a rig's own is refused before any solving.
    let truth = perf
        .weights
        .as_deref()
        .filter(|w| w.len() == perf.frame_count() * shapes)
        .ok_or_else(|| {
            Error::invalid(
                "fidelity",
                "the blendshape solve is scored against a rig's own animation, which this \
                 performance is not",
            )
        })?;
    let curves = solve_take(take, retarget, &basis, opts)?;
    let mut out = Vec::with_capacity(curves.frames() * mesh.vertex_count());
    for f in 0..curves.frames() {
        out.extend(mesh.posed(curves.frame(f)));
    }
    let (score, map) = score_positions(perf, &out, groups);
    let face = face_size(retarget);
    let (reach, seen) = (basis.reach(), basis.seen(face));
    let frames = curves.frames() as f64;
    let per_shape: Vec<ShapeScore> = (0..shapes)
        .map(|s| {
            let (mut e, mut t) = (0.0, 0.0);
            for f in 0..curves.frames() {
                let (a, b) = (curves.weights[f * shapes + s], truth[f * shapes + s]);
                e += f64::from(a - b).powi(2);
                t += f64::from(b).powi(2);
            }
            ShapeScore {
                name: basis.shapes[s].clone(),
                reach: reach[s] / face,
                seen: seen[s],
                rms_error: (e / frames).sqrt(),
                rms_true: (t / frames).sqrt(),
            }
        })
        .collect();
    let rms_of = |seen: bool| {
        let pick: Vec<f64> = per_shape
            .iter()
            .filter(|s| s.seen == seen)
            .map(|s| s.rms_error.powi(2))
            .collect();
        (pick.iter().sum::<f64>() / pick.len().max(1) as f64).sqrt()
    };
    let blend = BlendshapeScore {
        rms_seen: rms_of(true),
        rms_unseen: rms_of(false),
        residual: curves.residual.iter().sum::<f64>() / frames / face,
        rest: curves.rest.clone(),
        shapes: per_shape,
    };
    let run = Run {
        method: RUN.into(),
        amplify: 1.0,
        head_motion: false,
        score,
        head_pose: None,
    };
    Ok((run, blend, map))
}
