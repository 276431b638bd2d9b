//! Leave-out evaluation of the network, like thesis Table 8.1: hide some correspondence pairs,
//! retarget them from the others and measure how far they land from their own vertices.

use super::align::{snap_to_surface, Similarity};
use super::rbf::Kernel;
use super::{correspondence_pairs, rest_positions, Mapping, Mode};
use crate::clean::corrupt::Rng;
use crate::error::{Error, Result};
use crate::markerset::Correspondence;
use crate::mesh::Mesh;
use crate::mocap::Take;
use glam::DVec3;
use serde::Serialize;
use std::path::Path;

/// How the leave-out rounds are run.
#[derive(Clone, Debug)]
pub struct HoldoutOptions {
    /// Fraction of the pairs hidden in each round.
    pub fraction: f64,
    /// Seed of the random splits: the same seed gives the same rounds.
    pub seed: u64,
    /// Rounds, each with a fresh random split; every marker's error is averaged over the rounds
    /// that hid it.
    pub rounds: usize,
    /// Kernels to compare; each is trained on the same splits.
    pub kernels: Vec<Kernel>,
    /// How the network is set up.
    pub mode: Mode,
    /// L in metres of the take.
    pub length_unit_m: f64,
    /// The take frame whose marker positions are the rest pose.
    pub rest_frame: usize,
    /// Snap each retargeted marker onto the mesh surface before measuring its error.
    pub snap: bool,
}

/// Per-marker errors, one column per kernel, in mesh units.
#[derive(Clone, Debug, Serialize)]
pub struct HoldoutRow {
    /// The correspondence marker.
    pub marker: String,
    /// How many rounds hid it (at least 1).
    pub hidden_rounds: usize,
    /// Mean distance from its own vertex over the rounds that hid it, per kernel, mesh units.
    pub error: Vec<f64>,
}

/// The result of the leave-out rounds, like thesis Table 8.1.
#[derive(Clone, Debug, Serialize)]
pub struct HoldoutReport {
    /// The network set-up evaluated.
    pub mode: Mode,
    /// The kernels compared, in the order of the error columns.
    pub kernels: Vec<Kernel>,
    /// Fraction of the pairs hidden in each round, as asked.
    pub fraction: f64,
    /// Pairs hidden in each round.
    pub hidden_per_round: usize,
    /// Rounds run (at least 1).
    pub rounds: usize,
    /// Seed of the random splits.
    pub seed: u64,
    /// Mesh units per metre of the take (the similarity fit of all pairs): converts the errors
    /// to millimetres on the performer's scale.
    pub mesh_units_per_metre: f64,
    /// One row per marker hidden in at least one round.
    pub rows: Vec<HoldoutRow>,
    /// Mean over all hidden samples, per kernel, mesh units.
    pub mean: Vec<f64>,
    /// `mean` in millimetres on the performer's scale.
    pub mean_mm: Vec<f64>,
}

/// Runs the leave-out rounds.
pub fn evaluate_holdout(
    take: &Take,
    mesh: &Mesh,
    corr: &Correspondence,
    corr_path: &Path,
    opts: &HoldoutOptions,
) -> Result<HoldoutReport> {
    let (names, targets) = correspondence_pairs(corr, corr_path, take, mesh)?;
    let sources = rest_positions(take, &names, opts.rest_frame)?;
    let n = names.len();
    if !(opts.fraction > 0.0 && opts.fraction < 1.0) {
        return Err(Error::invalid_field(
            "holdout",
            "fraction",
            format!(
                "--evaluate-holdout {} must lie strictly between 0 and 1",
                opts.fraction
            ),
        ));
    }
    let hidden = ((opts.fraction * n as f64).round() as usize).clamp(1, n.saturating_sub(4));
    if n < 5 || hidden == 0 {
        return Err(Error::invalid(
            "holdout",
            format!("needs at least 5 correspondence pairs, got {n}"),
        ));
    }
    let scale = Similarity::fit(&sources, &targets)
        .map(|s| s.scale)
        .ok_or_else(|| Error::invalid("holdout", "the correspondence markers are collinear"))?;
    let k = opts.kernels.len();
    let mut sum = vec![vec![0.0; k]; n];
    let mut times = vec![0usize; n];
    let mut rng = Rng::new(opts.seed);
    for _ in 0..opts.rounds.max(1) {
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            order.swap(i, rng.range(0, i));
        }
        let (test, train) = order.split_at(hidden);
        let pick = |ids: &[usize], v: &[DVec3]| ids.iter().map(|&i| v[i]).collect::<Vec<_>>();
        let train_names: Vec<String> = train.iter().map(|&i| names[i].clone()).collect();
        for (c, &kernel) in opts.kernels.iter().enumerate() {
            let mapping = Mapping::train(
                kernel,
                opts.mode,
                opts.length_unit_m,
                &train_names,
                &pick(train, &sources),
                &pick(train, &targets),
            )?;
            for &i in test {
                let mut q = mapping.map(sources[i]);
                if opts.snap {
                    if let Some((s, _)) = snap_to_surface(mesh, q) {
                        q = s;
                    }
                }
                sum[i][c] += (q - targets[i]).length();
            }
        }
        for &i in test {
            times[i] += 1;
        }
    }
    let rows: Vec<HoldoutRow> = (0..n)
        .filter(|&i| times[i] > 0)
        .map(|i| HoldoutRow {
            marker: names[i].clone(),
            hidden_rounds: times[i],
            error: sum[i].iter().map(|s| s / times[i] as f64).collect(),
        })
        .collect();
    let total: usize = times.iter().sum();
    let mean: Vec<f64> = (0..k)
        .map(|c| (0..n).map(|i| sum[i][c]).sum::<f64>() / total.max(1) as f64)
        .collect();
    Ok(HoldoutReport {
        mode: opts.mode,
        kernels: opts.kernels.clone(),
        fraction: opts.fraction,
        hidden_per_round: hidden,
        rounds: opts.rounds.max(1),
        seed: opts.seed,
        mesh_units_per_metre: scale,
        mean_mm: mean.iter().map(|m| m / scale * 1000.0).collect(),
        mean,
        rows,
    })
}

impl HoldoutReport {
    /// A Table 8.1-style text table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "holdout: mode {:?}, {} of the pairs hidden per round ({} markers), {} round(s), seed {}\n",
            self.mode, self.fraction, self.hidden_per_round, self.rounds, self.seed
        );
        s += &format!("{:<18}", "marker");
        for k in &self.kernels {
            s += &format!("{:>14}", k.name());
        }
        s += "\n";
        for r in &self.rows {
            s += &format!("{:<18}", r.marker);
            for e in &r.error {
                s += &format!("{e:>14.4}");
            }
            s += "\n";
        }
        s += &format!("{:<18}", "mean (mesh units)");
        for m in &self.mean {
            s += &format!("{m:>14.4}");
        }
        s += &format!("\n{:<18}", "mean (mm)");
        for m in &self.mean_mm {
            s += &format!("{m:>14.2}");
        }
        s += &format!(
            "\n(mm on the performer's scale: {:.4} mesh units per metre of the take)\n",
            self.mesh_units_per_metre
        );
        s
    }
}
