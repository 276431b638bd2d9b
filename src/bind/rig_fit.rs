//! A binding fitted to a mesh's own rig. Each morph target is an example of how the markers and
//! the skin move together: at full weight it moves the markers by δ_s (`rig::RigBasis`) and
//! vertex v by t_s(v). Per vertex, the weights w ∈ [−1, 1]^markers minimise
//!   Σ_s ‖Σ_i w_i δ_si − t_s(v)‖² + λ ‖w − w_geo(v)‖²,
//! w_geo the biharmonic binding's weights: the surface-smoothness prior decides what the targets
//! leave open (marker motions no target makes). The K largest are kept and the fit rerun on them
//! alone. No frame of any performance is seen, only the targets.

use super::{bind, BindOptions, Binding, Method};
use crate::deform::Influences;
use crate::error::{Error, Result};
use crate::markerset::MarkerSet;
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use crate::retarget::Retarget;
use crate::rig::qp::BoxQp;
use crate::rig::RigBasis;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// The priors' strengths tried, λ over the mean of diag(G), G = Σ_s δ_s δ_sᵀ; the one that
/// best predicts targets left out of the fit is kept (`choose_prior`).
pub const PRIORS: [f64; 6] = [3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1];

/// Weights may pull against a marker down to −1: a lip vertex moves less than the chin marker
/// below it by taking some of it back (the binding file's range is [−1, 1]). On facecap, [0, 1]
/// costs 0.016 of relative error (README, "Rigged faces").
pub const LOWEST_WEIGHT: f64 = -1.0;

/// Folds of the targets for choosing λ, and the vertices (at most) it is judged on.
const FOLDS: usize = 4;
const JUDGED: usize = 4000;

/// Binds `mesh` to the markers of `retarget` by its own morph targets.
pub fn bind_to_rig(
    mesh: &Mesh,
    topo: &Topology,
    retarget: &Retarget,
    set: &MarkerSet,
    opts: &BindOptions,
) -> Result<Binding> {
    if mesh.morph_targets.is_empty() {
        return Err(Error::invalid(
            "bind",
            format!(
                "method rig needs a mesh with morph targets (blendshapes); '{}' has none",
                mesh.name
            ),
        ));
    }
    let geometric = BindOptions {
        method: Method::Biharmonic,
        ..opts.clone()
    };
    let mut prior = bind(mesh, topo, retarget, set, &geometric)?;
    let basis = RigBasis::new(mesh, retarget, &prior.marker_names)?;
    let moved: Vec<usize> = (0..mesh.vertex_count())
        .filter(|&v| {
            mesh.morph_targets
                .iter()
                .any(|t| Vec3::from(t.position_deltas[v]) != Vec3::ZERO)
        })
        .collect();
    let (lambda, held_out) = choose_prior(mesh, &basis, &prior.influences, opts.k, &moved);
    let every: Vec<usize> = (0..mesh.vertex_count()).collect();
    let shapes: Vec<usize> = (0..basis.shapes.len()).collect();
    let fitted = fit(
        mesh,
        &basis,
        &prior.influences,
        opts.k,
        lambda,
        &shapes,
        &every,
    );
    prior.report.notes.push(format!(
        "rig: weights in [{LOWEST_WEIGHT}, 1] fitted to the mesh's {} morph targets over {} \
         markers ({} vertices the rig moves), the biharmonic weights as the prior: λ = {lambda} \
         of the targets' mean marker energy, chosen by predicting targets left out \
         ({held_out:.3} relative error on them); top {} kept and refitted",
        basis.shapes.len(),
        basis.markers.len(),
        moved.len(),
        opts.k
    ));
    prior.influences = fitted;
    prior.options = opts.clone();
    prior.report.bound_vertices = (0..mesh.vertex_count())
        .filter(|&v| (0..opts.k).any(|s| prior.influences.weights[v * opts.k + s] != 0.0))
        .count();
    Ok(prior)
}

/// The λ of `PRIORS` whose fit, on `FOLDS` folds of the targets, best predicts the targets
/// each fold leaves out (on up to `JUDGED` of the vertices the rig moves), with that relative
/// error. Only the targets are seen.
pub fn choose_prior(
    mesh: &Mesh,
    basis: &RigBasis,
    prior: &Influences,
    k: usize,
    moved: &[usize],
) -> (f64, f64) {
    let shapes = basis.shapes.len();
    let step = moved.len().div_ceil(JUDGED).max(1);
    let judged: Vec<usize> = moved.iter().step_by(step).copied().collect();
    let mut best = (PRIORS[0], f64::INFINITY);
    if shapes < FOLDS || judged.is_empty() {
        return (PRIORS[2], f64::NAN);
    }
    for &lambda in &PRIORS {
        let (mut err, mut total) = (0.0, 0.0);
        for fold in 0..FOLDS {
            let (kept, left): (Vec<usize>, Vec<usize>) =
                (0..shapes).partition(|s| s % FOLDS != fold);
            let w = fit(mesh, basis, prior, k, lambda, &kept, &judged);
            for (i, &v) in judged.iter().enumerate() {
                for &s in &left {
                    let truth = Vec3::from(mesh.morph_targets[s].position_deltas[v]).as_dvec3();
                    let predicted: DVec3 = (0..k)
                        .map(|slot| {
                            let at = i * k + slot;
                            f64::from(w.weights[at]) * basis.delta(s, w.markers[at] as usize)
                        })
                        .sum();
                    err += (predicted - truth).length_squared();
                    total += truth.length_squared();
                }
            }
        }
        let relative = (err / total.max(f64::MIN_POSITIVE)).sqrt();
        if relative < best.1 {
            best = (lambda, relative);
        }
    }
    best
}

/// The fitted influences of `vertices` (in that order) from targets `shapes`: per vertex, the
/// full fit, its `k` largest weights, the fit on those.
pub fn fit(
    mesh: &Mesh,
    basis: &RigBasis,
    prior: &Influences,
    k: usize,
    lambda: f64,
    shapes: &[usize],
    vertices: &[usize],
) -> Influences {
    let n = basis.markers.len();
    let mut q = vec![0.0; n * n];
    for &s in shapes {
        for i in 0..n {
            for j in 0..n {
                q[i * n + j] += basis.delta(s, i).dot(basis.delta(s, j));
            }
        }
    }
    let mean_diag =
        ((0..n).map(|i| q[i * n + i]).sum::<f64>() / n.max(1) as f64).max(f64::MIN_POSITIVE);
    let ridge = lambda * mean_diag;
    for i in 0..n {
        q[i * n + i] += ridge;
    }
    let qp = BoxQp::new(n, q);
    let kept = k.min(n);
    let mut markers = vec![0u32; vertices.len() * k];
    let mut weights = vec![0f32; vertices.len() * k];
    const CHUNK: usize = 256;
    markers
        .par_chunks_mut(CHUNK * k)
        .zip(weights.par_chunks_mut(CHUNK * k))
        .zip(vertices.par_chunks(CHUNK))
        .for_each(|((ms, ws), vs)| {
            let mut qp = qp.clone();
            let (mut c, mut w, mut geo) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            let (mut lo, mut hi) = (vec![0.0; n], vec![0.0; n]);
            let mut order: Vec<usize> = (0..n).collect();
            for (i, &v) in vs.iter().enumerate() {
                geo.fill(0.0);
                for s in 0..prior.k {
                    let slot = v * prior.k + s;
                    geo[prior.markers[slot] as usize] += f64::from(prior.weights[slot]);
                }
                // c = Σ_s δ_s · t_s(v) + λ w_geo.
                let mut moves = false;
                c.iter_mut().zip(&geo).for_each(|(c, g)| *c = ridge * g);
                for &s in shapes {
                    let t = Vec3::from(mesh.morph_targets[s].position_deltas[v]).as_dvec3();
                    if t == DVec3::ZERO {
                        continue;
                    }
                    moves = true;
                    for (m, c) in c.iter_mut().enumerate() {
                        *c += basis.delta(s, m).dot(t);
                    }
                }
                if !moves && geo.iter().all(|&g| g == 0.0) {
                    continue;
                }
                w.copy_from_slice(&geo);
                lo.fill(LOWEST_WEIGHT);
                hi.fill(1.0);
                qp.solve(&c, &lo, &hi, &mut w);
                // Keep the k largest in size, the others held at 0, and fit again.
                order.sort_by(|&a, &b| w[b].abs().total_cmp(&w[a].abs()));
                for &m in &order[kept..] {
                    (lo[m], hi[m], w[m]) = (0.0, 0.0, 0.0);
                }
                qp.solve(&c, &lo, &hi, &mut w);
                for (slot, &m) in order[..kept].iter().enumerate() {
                    ms[i * k + slot] = m as u32;
                    ws[i * k + slot] = w[m] as f32;
                }
            }
        });
    Influences {
        k,
        markers,
        weights,
    }
}
