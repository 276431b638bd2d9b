//! Scoring a projection against the truth: the RMS of (predicted − true) displacement from
//! each side's frame 0, over the RMS of the true displacement (standing still scores 1.0),
//! overall, at the marker vertices, per facial region and where the lips part.

use super::{sample_take, take_scale, Performance};
use crate::bind::Method;
use crate::clean::rigid::HeadTrack;
use crate::error::{Error, Result};
use crate::experiment::chain::{prepare, ChainOptions, Prepared};
use crate::markerset::{Correspondence, MarkerSet};
use crate::mocap::Take;
use glam::{DQuat, DVec3, Vec3};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// What to measure.
#[derive(Clone, Debug)]
pub struct FidelityOptions {
    /// Binding methods to score, each bound and deformed in turn.
    pub methods: Vec<Method>,
    /// Amplifications tried with each method (the first is the headline figure).
    pub amplify: Vec<f32>,
    /// Retargeting and binding options (the method is set per run).
    pub chain: ChainOptions,
    /// Also run the chain with the head motion estimated and put back, as `animate` does for
    /// a take with head motion.
    pub with_head_motion: bool,
    /// With a rigged mesh: also solve the take for the rig's weights (`solve-blendshapes`) and
    /// score the mesh they pose.
    pub blendshapes: Option<crate::rig::SolveOptions>,
}

/// One region's share of the error.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RegionScore {
    /// Number of mesh vertices in the region.
    pub vertices: usize,
    /// Relative RMS error within the region.
    pub error: f64,
    /// The region's share of the whole error (sums of squares, 0…1).
    pub share_of_error: f64,
    /// The region's share of the whole true motion (sums of squares, 0…1).
    pub share_of_motion: f64,
}

/// How faithful one run was: relative RMS errors (0 is exact, 1 as bad as standing still) over
/// the face and its parts.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Score {
    /// Relative RMS error over every vertex and frame.
    pub overall: f64,
    /// The same over the skin alone: the mesh parts a marker sits on (not teeth, a mouth bag or
    /// lashes modelled as separate parts).
    pub skin: f64,
    /// The same over the parts no marker sits on (none when every part has a marker).
    pub apart: Option<f64>,
    /// The same at the marker vertices alone.
    pub at_markers: f64,
    /// RMS predicted displacement over RMS true displacement (1 = full amplitude).
    pub amplitude: f64,
    /// By the region of each vertex's nearest marker.
    pub regions: BTreeMap<String, RegionScore>,
    /// At the frame where the lower lip is lowest: RMS error of the upper-lip vertices over
    /// the lower lip's true displacement there (None without lip markers).
    pub lips_open: Option<f64>,
    /// The frame `lips_open` is measured at (None without lip markers).
    pub lips_open_frame: Option<usize>,
    /// Relative RMS error over each of the performance's named spans of frames (each target
    /// played alone), with the span's share of the whole true motion.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<SegmentScore>,
}

/// One named span of a performance's frames, scored on its own.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SegmentScore {
    /// The span's name (the target played in it).
    pub name: String,
    /// Relative RMS error over the span's frames and every scored vertex (None where the
    /// span moves nothing: a target that changes no vertex).
    pub error: Option<f64>,
    /// The same over the skin's vertices alone (None where the skin does not move).
    pub skin: Option<f64>,
    /// The span's share of the whole true motion (sums of squares, 0…1).
    pub share_of_motion: f64,
}

/// One pass of the chain: a method at one amplification, with or without head motion.
#[derive(Clone, Debug, Serialize)]
pub struct Run {
    /// Name of the binding method.
    pub method: String,
    /// Factor on the marker displacements (1 = as captured).
    pub amplify: f32,
    /// Whether the head motion was estimated off the take and put back onto the mesh.
    pub head_motion: bool,
    /// How faithful the run was.
    pub score: Score,
    /// With the head motion on: the head motion estimated off the take, all of it error (the
    /// performances have none).
    pub head_pose: Option<HeadPoseError>,
}

/// The head motion a run estimated where its performance has none (the truth is morph weights
/// or a synthetic field, never a node's transform), so all of it is expression taken for the
/// head's.
#[derive(Clone, Debug, Serialize)]
pub struct HeadPoseError {
    /// Mean rotation over the frames, degrees.
    pub mean_turn_deg: f64,
    /// Its 95th percentile, degrees.
    pub p95_turn_deg: f64,
    /// RMS over the frames and the markers of how far the poses move the take's rest markers,
    /// millimetres.
    pub rms_shift_mm: f64,
}

/// `track`'s poses measured as error against no head motion, at `take`'s markers in the
/// track's reference frame; None without a pose, or for a track of another take (its reference
/// frame past the take's end).
pub fn head_pose_error(track: &HeadTrack, take: &Take) -> Option<HeadPoseError> {
    if track.reference_frame >= take.frames() {
        return None;
    }
    let rest: Vec<DVec3> = (0..take.markers())
        .map(|m| DVec3::from(take.position(track.reference_frame, m)))
        .filter(|p| p.is_finite())
        .collect();
    let poses: Vec<_> = track.frames.iter().flatten().collect();
    if poses.is_empty() || rest.is_empty() {
        return None;
    }
    let mut turns: Vec<f64> = poses
        .iter()
        .map(|t| t.rotation.angle_between(DQuat::IDENTITY).to_degrees())
        .collect();
    let shift: f64 = poses
        .iter()
        .flat_map(|t| rest.iter().map(|p| (t.apply(*p) - *p).length_squared()))
        .sum();
    let mean_turn_deg = turns.iter().sum::<f64>() / turns.len() as f64;
    turns.sort_by(f64::total_cmp);
    Some(HeadPoseError {
        mean_turn_deg,
        p95_turn_deg: turns[(turns.len() * 95 / 100).min(turns.len() - 1)],
        rms_shift_mm: (shift / (poses.len() * rest.len()) as f64).sqrt() * 1e3,
    })
}

/// The result of `evaluate`: every run's score on one performance.
#[derive(Clone, Debug, Serialize)]
pub struct FidelityReport {
    /// Name of the performance.
    pub performance: String,
    /// Vertex count of the performance's mesh.
    pub vertices: usize,
    /// Frame count of the performance.
    pub frames: usize,
    /// Virtual markers sampled into the take (the correspondence's markers of the set).
    pub markers: usize,
    /// Metres per mesh unit of the sampled take (see `take_scale`).
    pub metres_per_unit: f64,
    /// Every run, in method order: each amplification, then the head-motion run when asked;
    /// the blendshape solve's last.
    pub runs: Vec<Run>,
    /// The blendshape solve's weights against the true ones, when it ran.
    pub blendshapes: Option<super::rig::BlendshapeScore>,
    /// The amplification with the lowest overall error, per method (no head motion).
    pub best_amplify: BTreeMap<String, f32>,
    /// Per method, at the first amplification without head motion: each vertex's RMS error
    /// over the frames, over the RMS true displacement of the whole face (for pictures).
    #[serde(skip)]
    pub vertex_errors: BTreeMap<String, Vec<f32>>,
}

/// Which vertices belong where, from the rest mesh.
pub(super) struct Groups {
    /// Region name of each vertex's nearest marker ("detached parts" off the skin).
    region: Vec<String>,
    /// Whether each vertex lies on a part of the mesh that a marker sits on.
    skin: Vec<bool>,
    /// Whether each vertex is a corner of some triangle: the others are not drawn, and are
    /// not scored.
    used: Vec<bool>,
    marker_vertices: Vec<usize>,
    upper_lip: Vec<usize>,
    lower_lip_markers: Vec<usize>,
    up: DVec3,
}

pub(super) fn groups(perf: &Performance, corr: &Correspondence, set: &MarkerSet) -> Result<Groups> {
    let mesh = &perf.mesh;
    let markers: Vec<(&String, usize)> = corr
        .vertices
        .iter()
        .map(|(n, &v)| (n, v as usize))
        .filter(|(_, v)| *v < mesh.vertex_count())
        .collect();
    if markers.is_empty() {
        return Err(Error::invalid(
            "fidelity",
            "the correspondence has no marker",
        ));
    }
    let region_of = |name: &str| {
        set.get(name).map_or("unassigned".to_string(), |d| {
            serde_json::to_value(d.region)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        })
    };
    let nearest: Vec<usize> = mesh
        .positions
        .iter()
        .map(|p| {
            let p = Vec3::from(*p);
            (0..markers.len())
                .min_by(|&a, &b| {
                    let d = |i: usize| p.distance_squared(Vec3::from(mesh.positions[markers[i].1]));
                    d(a).total_cmp(&d(b))
                })
                .unwrap_or(0)
        })
        .collect();
    let upper: Vec<usize> = (0..markers.len())
        .filter(|&i| set.surface.upper_lip.contains(markers[i].0))
        .collect();
    let frame = crate::mesh::morph::mesh_face_frame(mesh, corr, set)?;
    let part = parts(mesh);
    let marked: std::collections::HashSet<usize> = markers.iter().map(|m| part[m.1]).collect();
    let skin: Vec<bool> = part.iter().map(|p| marked.contains(p)).collect();
    let mut used = vec![false; mesh.vertex_count()];
    for &v in mesh.triangles.iter().flatten() {
        used[v as usize] = true;
    }
    let upper_lip = (0..mesh.vertex_count())
        .filter(|&v| used[v] && skin[v] && upper.contains(&nearest[v]))
        .collect();
    Ok(Groups {
        used,
        upper_lip,
        region: nearest
            .iter()
            .zip(&skin)
            .map(|(&i, &on)| {
                if on {
                    region_of(markers[i].0)
                } else {
                    "detached parts".into()
                }
            })
            .collect(),
        skin,
        marker_vertices: markers.iter().map(|m| m.1).collect(),
        lower_lip_markers: markers
            .iter()
            .filter(|m| set.surface.lower_lip.contains(m.0))
            .map(|m| m.1)
            .collect(),
        up: frame.up,
    })
}

/// The connected part of each vertex (triangles joined through welded positions).
fn parts(mesh: &crate::mesh::Mesh) -> Vec<usize> {
    let weld = crate::mesh::topology::weld_map(&mesh.positions);
    let mut parent: Vec<usize> = (0..mesh.vertex_count()).collect();
    fn root(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let join = |p: &mut Vec<usize>, a: usize, b: usize| {
        let (ra, rb) = (root(p, a), root(p, b));
        p[ra.max(rb)] = ra.min(rb);
    };
    for (v, &w) in weld.iter().enumerate() {
        join(&mut parent, v, w as usize);
    }
    for t in &mesh.triangles {
        join(&mut parent, t[0] as usize, t[1] as usize);
        join(&mut parent, t[0] as usize, t[2] as usize);
    }
    (0..mesh.vertex_count())
        .map(|v| root(&mut parent, v))
        .collect()
}

/// Projects `perf` back onto its own mesh through the chain and scores every method.
pub fn evaluate(
    perf: &Performance,
    corr: &Correspondence,
    corr_path: &Path,
    set: &MarkerSet,
    opts: &FidelityOptions,
) -> Result<FidelityReport> {
    if perf.frame_count() < 2 {
        return Err(Error::invalid(
            "fidelity",
            "the performance needs 2 frames or more",
        ));
    }
    let scale = take_scale(&perf.mesh, corr);
    let take = sample_take(perf, corr, set, scale)?;
    let groups = groups(perf, corr, set)?;
    let mut runs = Vec::new();
    let (mut best_amplify, mut vertex_errors) = (BTreeMap::new(), BTreeMap::new());
    let mut retarget = None;
    for &method in &opts.methods {
        let mut chain = opts.chain.clone();
        chain.bind.method = method;
        chain.keep_take_as_is = true;
        let p = prepare(perf.mesh.clone(), &take, corr, corr_path, set, &chain)?;
        retarget.get_or_insert_with(|| p.retarget.clone());
        let mut best = (f64::INFINITY, 1.0);
        for (i, &a) in opts.amplify.iter().enumerate() {
            let (score, map) = score_prepared(perf, &p, a, false, &groups)?;
            if i == 0 {
                vertex_errors.insert(method.name().to_string(), map);
            }
            if score.overall < best.0 {
                best = (score.overall, a);
            }
            runs.push(Run {
                method: method.name().into(),
                amplify: a,
                head_motion: false,
                score,
                head_pose: None,
            });
        }
        best_amplify.insert(method.name().to_string(), best.1);
        if opts.with_head_motion {
            // Stabilising leaves the rest frame as it is, so the retarget and binding hold.
            chain.keep_take_as_is = false;
            chain.saved_retarget = Some(p.retarget.clone());
            chain.saved_binding = Some(p.binding.clone());
            let p = prepare(perf.mesh.clone(), &take, corr, corr_path, set, &chain)?;
            let a = opts.amplify.first().copied().unwrap_or(1.0);
            let (score, _) = score_prepared(perf, &p, a, true, &groups)?;
            runs.push(Run {
                method: method.name().into(),
                amplify: a,
                head_motion: true,
                score,
                head_pose: head_pose_error(&p.head, &take),
            });
        }
    }
    let mut blendshapes = None;
    if let Some(solve) = &opts.blendshapes {
        let retarget = match retarget {
            Some(r) => r,
            None => {
                let chain = ChainOptions {
                    keep_take_as_is: true,
                    ..opts.chain.clone()
                };
                prepare(perf.mesh.clone(), &take, corr, corr_path, set, &chain)?.retarget
            }
        };
        let (run, score, map) =
            super::rig::score_blendshapes(perf, &take, &retarget, solve, &groups)?;
        vertex_errors.insert(run.method.clone(), map);
        runs.push(run);
        blendshapes = Some(score);
    }
    Ok(FidelityReport {
        blendshapes,
        performance: perf.name.clone(),
        vertices: perf.mesh.vertex_count(),
        frames: perf.frame_count(),
        markers: take.markers(),
        metres_per_unit: scale,
        runs,
        best_amplify,
        vertex_errors,
    })
}

/// Deforms every frame on the CPU reference path and scores it.
fn score_prepared(
    perf: &Performance,
    p: &Prepared,
    amplify: f32,
    head_motion: bool,
    g: &Groups,
) -> Result<(Score, Vec<f32>)> {
    let frames = perf.frame_count();
    let v = perf.mesh.vertex_count();
    let keys: Vec<usize> = (0..frames).collect();
    let batch = p.frame_batch(&keys)?;
    let mut out = vec![[0.0f32; 3]; frames * v];
    crate::deform::cpu::positions(
        &p.mesh.positions,
        &p.binding.influences,
        &p.rig,
        &batch,
        crate::deform::RunOptions::positions(amplify, head_motion),
        &mut out,
    );
    Ok(score_positions(perf, &out, g))
}

/// Scores predicted positions `out` (`frames × vertices`) against the truth, with each
/// vertex's relative RMS error.
pub(super) fn score_positions(
    perf: &Performance,
    out: &[[f32; 3]],
    g: &Groups,
) -> (Score, Vec<f32>) {
    let frames = perf.frame_count();
    let v = perf.mesh.vertex_count();
    let d = |a: [f32; 3], b: [f32; 3]| Vec3::from(a).as_dvec3() - Vec3::from(b).as_dvec3();
    // Per vertex: Σ|error|², Σ|true|², Σ|predicted|² over frames.
    let mut err = vec![0.0f64; v];
    let mut truth = vec![0.0f64; v];
    let mut pred = vec![0.0f64; v];
    // Per frame: Σ|error|² and Σ|true|² over the vertices, then over the skin's, for the
    // named spans.
    let mut frame_sums = vec![[0.0f64; 4]; frames];
    let (t0, p0) = (&perf.frames[0], &out[..v]);
    for f in 0..frames {
        let (tf, pf) = (&perf.frames[f], &out[f * v..(f + 1) * v]);
        for i in (0..v).filter(|&i| g.used[i]) {
            let dt = d(tf[i], t0[i]);
            let dp = d(pf[i], p0[i]);
            let (e, t) = ((dp - dt).length_squared(), dt.length_squared());
            err[i] += e;
            truth[i] += t;
            pred[i] += dp.length_squared();
            let sums = &mut frame_sums[f];
            sums[0] += e;
            sums[1] += t;
            if g.skin[i] {
                sums[2] += e;
                sums[3] += t;
            }
        }
    }
    let sum = |x: &[f64], ids: &mut dyn Iterator<Item = usize>| ids.map(|i| x[i]).sum::<f64>();
    let (e_all, t_all) = (
        err.iter().sum::<f64>(),
        truth.iter().sum::<f64>().max(1e-30),
    );
    let ratio = |e: f64, t: f64| (e / t.max(1e-30)).sqrt();
    let mut regions: BTreeMap<String, (usize, f64, f64)> = BTreeMap::new();
    for i in (0..v).filter(|&i| g.used[i]) {
        let r = regions.entry(g.region[i].clone()).or_default();
        r.0 += 1;
        r.1 += err[i];
        r.2 += truth[i];
    }
    // The relative error over the skin's vertices (`true`) or the others'.
    let on_skin = |skin: bool| {
        let over = |x: &[f64]| {
            (0..v)
                .filter(|&i| g.used[i] && g.skin[i] == skin)
                .map(|i| x[i])
                .sum::<f64>()
        };
        ratio(over(&err), over(&truth))
    };
    let mv = &g.marker_vertices;
    let lips = lips_open(perf, out, g);
    let n = frames as f64;
    let drawn = g.used.iter().filter(|&&u| u).count().max(1);
    let rms_true = (t_all / (n * drawn as f64)).sqrt().max(1e-30);
    let map = err
        .iter()
        .map(|e| ((e / n).sqrt() / rms_true) as f32)
        .collect();
    (
        Score {
            overall: ratio(e_all, t_all),
            skin: on_skin(true),
            apart: (0..v)
                .any(|i| g.used[i] && !g.skin[i])
                .then(|| on_skin(false)),
            at_markers: ratio(
                sum(&err, &mut mv.iter().copied()),
                sum(&truth, &mut mv.iter().copied()),
            ),
            amplitude: ratio(pred.iter().sum(), t_all),
            regions: regions
                .into_iter()
                .map(|(name, (count, e, t))| {
                    (
                        name,
                        RegionScore {
                            vertices: count,
                            error: ratio(e, t),
                            share_of_error: e / e_all.max(1e-30),
                            share_of_motion: t / t_all,
                        },
                    )
                })
                .collect(),
            lips_open: lips.map(|l| l.1),
            lips_open_frame: lips.map(|l| l.0),
            segments: perf
                .segments
                .iter()
                .map(|(name, span)| {
                    let within = frame_sums.get(span.clone()).unwrap_or(&[]);
                    let total = |k: usize| within.iter().map(|s| s[k]).sum::<f64>();
                    let (e, t, skin_e, skin_t) = (total(0), total(1), total(2), total(3));
                    SegmentScore {
                        name: name.clone(),
                        error: (t > 0.0).then(|| ratio(e, t)),
                        skin: (skin_t > 0.0).then(|| ratio(skin_e, skin_t)),
                        share_of_motion: t / t_all,
                    }
                })
                .collect(),
        },
        map,
    )
}

/// (frame, error) of the lips-open measure: at the frame where the lower-lip markers are
/// lowest along the face's up axis, the upper-lip vertices' RMS error over the lower lip's
/// mean true displacement there.
fn lips_open(perf: &Performance, out: &[[f32; 3]], g: &Groups) -> Option<(usize, f64)> {
    if g.lower_lip_markers.is_empty() || g.upper_lip.is_empty() {
        return None;
    }
    let v = perf.mesh.vertex_count();
    let disp = |f: usize, i: usize| {
        Vec3::from(perf.frames[f][i]).as_dvec3() - Vec3::from(perf.frames[0][i]).as_dvec3()
    };
    let height = |f: usize| {
        g.lower_lip_markers
            .iter()
            .map(|&i| disp(f, i).dot(g.up))
            .sum::<f64>()
    };
    let f = (0..perf.frame_count()).min_by(|&a, &b| height(a).total_cmp(&height(b)))?;
    let lower = g
        .lower_lip_markers
        .iter()
        .map(|&i| disp(f, i).length())
        .sum::<f64>()
        / g.lower_lip_markers.len() as f64;
    if !(lower > 0.0) {
        return None;
    }
    let e2 = g
        .upper_lip
        .iter()
        .map(|&i| {
            let pred = Vec3::from(out[f * v + i]).as_dvec3() - Vec3::from(out[i]).as_dvec3();
            (pred - disp(f, i)).length_squared()
        })
        .sum::<f64>()
        / g.upper_lip.len() as f64;
    Some((f, e2.sqrt() / lower))
}
