//! The chain every animation runs before its frames: the rigid head motion split off the take
//! (thesis §7.3.2), the markers retargeted onto the mesh, the mesh bound to them, the head rig.
//! One function so `animate`, `render`, `demo` and `fidelity` prepare a stimulus the same way.

use crate::bind::{bind, BindOptions, Binding};
use crate::clean::gaps::{fill_gaps, Fill, FillOptions};
use crate::clean::integrity::{check_labels, IntegrityOptions};
use crate::clean::rigid::{stabilise, HeadTrack};
use crate::clean::rigid_indices;
use crate::clean::rigidity::{estimate_head_motion_by_rigidity, Rigidity};
use crate::clean::spikes::{remove_spikes, SpikeOptions, SpikeReport};
use crate::deform::engine::MeshSetup;
use crate::deform::frames::{frame_batch, head_rig, FrameBatch, HeadRig};
use crate::error::{Error, Result};
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::{topology::Topology, Mesh};
use crate::mocap::Take;
use crate::retarget::{rest_frame, retarget, Retarget, RetargetOptions};
use std::path::Path;

/// A mesh ready to be animated by a take.
pub struct Prepared {
    /// The mesh at rest, as bound.
    pub mesh: Mesh,
    /// Adjacency of `mesh`, shared by binding, deformation and drawing.
    pub topo: Topology,
    /// The take with its head motion removed: the expression alone.
    pub take: Take,
    /// The head motion, put back onto the mesh as a whole-head pose (§8.5).
    pub head: HeadTrack,
    /// How rigid each rigid marker proved, as the head motion weighed it (none when the take
    /// was kept as it is); a live source is fitted with the same weights.
    pub rigidity: Option<Rigidity>,
    /// The markers retargeted onto the mesh (computed, or the saved one).
    pub retarget: Retarget,
    /// The mesh bound to the retargeted markers (computed, or the saved one).
    pub binding: Binding,
    /// The head motion's pivot and each vertex's head weight.
    pub rig: HeadRig,
    /// What the chain had to make up, for the caller to show (markers missing in some frames).
    pub notes: Vec<String>,
}

/// How each stage of the chain runs; a saved stage replaces its computation.
#[derive(Clone, Debug, Default)]
pub struct ChainOptions {
    /// How the markers are retargeted onto the mesh.
    pub retarget: RetargetOptions,
    /// How the mesh is bound to the markers (the method among them).
    pub bind: BindOptions,
    /// Take the head's rigid motion off the take from its rigid markers (§7.3.2). Off for a
    /// take known to hold none: expression moves the rigid markers a little, and a fit to them
    /// would turn that into a spurious head motion.
    pub keep_take_as_is: bool,
    /// A saved RETARGET.json, used instead of retargeting (checked against the mesh).
    pub saved_retarget: Option<Retarget>,
    /// A saved BINDING.bin, used instead of binding (checked against the mesh).
    pub saved_binding: Option<Binding>,
}

impl Prepared {
    /// What the deformation engine uploads of this preparation (no wrinkle pairs: the
    /// pipeline's wrinkle weights come from the take, `wrinkle::compression`).
    pub fn mesh_setup(&self) -> MeshSetup<'_> {
        MeshSetup {
            mesh: &self.mesh,
            topology: &self.topo,
            influences: &self.binding.influences,
            rig: &self.rig,
            marker_count: self.binding.marker_names.len(),
            marker_rest: &[],
            pairs: &[],
        }
    }

    /// The marker displacements and head poses of take frames `keys`.
    pub fn frame_batch(&self, keys: &[usize]) -> Result<FrameBatch> {
        frame_batch(
            &self.take,
            &self.retarget,
            &self.binding.marker_names,
            Some(&self.head),
            keys.iter().copied(),
        )
    }
}

/// The marker half of the chain: the take with its head motion split off and its gaps
/// followed, and the markers retargeted onto the mesh. What a rig's blendshape solve needs.
pub struct PreparedMarkers {
    /// The take with its head motion removed: the expression alone.
    pub take: Take,
    /// The head motion.
    pub head: HeadTrack,
    /// How rigid each rigid marker proved (none when the take was kept as it is).
    pub rigidity: Option<Rigidity>,
    /// The markers retargeted onto the mesh (computed, or the saved one).
    pub retarget: Retarget,
    /// What the chain had to make up (markers missing in some frames).
    pub notes: Vec<String>,
}

/// The marker half of `prepare`: head motion, gaps, retarget.
pub fn prepare_markers(
    mesh: &Mesh,
    raw: &Take,
    correspondence: &Correspondence,
    correspondence_path: &Path,
    set: &MarkerSet,
    opts: &ChainOptions,
) -> Result<PreparedMarkers> {
    let rest = match &opts.saved_retarget {
        Some(r) => r.rest_frame(),
        None => rest_frame(raw, opts.retarget.rest_frame)?,
    };
    // What the chain made up or found, in the order it did it.
    let mut notes = Vec::new();
    let head_points: Vec<&str> = crate::clean::rigid::HEAD_POINTS
        .into_iter()
        .filter(|p| raw.marker_index(p).is_some())
        .collect();
    if !head_points.is_empty() {
        notes.push(format!(
            "{} (a head track `clean --head-points` wrote) left out: not markers of the skin",
            head_points.join(", ")
        ));
    }
    let (mut take, head, rigidity) = if opts.keep_take_as_is {
        let still = HeadTrack {
            rate_hz: raw.rate_hz,
            reference_frame: rest,
            frames: vec![None; raw.frames()],
            residual_m: vec![None; raw.frames()],
        };
        (raw.clone(), still, None)
    } else {
        // Mislabelled stretches and spikes out first: a rigid marker's would turn the whole head.
        let mut despiked = raw.clone();
        // Exchanges and long spikes only: a take sampled from a rig (the fidelity benchmark's,
        // a solved performance) holds markers exactly still or on one vertex, as no capture
        // does, so frozen and coincident samples are `clean`'s to judge, not the chain's.
        let checks = IntegrityOptions {
            frozen_frames: usize::MAX,
            coincident_m: 0.0,
            ..IntegrityOptions::default()
        };
        let integrity = check_labels(&mut despiked, &checks);
        notes.extend(integrity.notes());
        notes.extend(integrity.unresolved);
        let spikes = remove_spikes(&mut despiked, &SpikeOptions::default());
        notes.extend(spike_report_notes(&spikes));
        let rigid = rigid_indices(&despiked, set)?;
        let (head, rigidity) = estimate_head_motion_by_rigidity(&despiked, &rigid, rest)?;
        notes.extend(rigidity_notes(&rigidity));
        (stabilise(&despiked, &head), head, Some(rigidity))
    };
    notes.extend(follow_neighbours(&mut take));
    let retarget = match &opts.saved_retarget {
        Some(r) => {
            r.check_mesh(mesh, &crate::mesh::content_hash(mesh))?;
            check_rest_in_take(r, &take, rest)?;
            r.clone()
        }
        None => {
            // At the frame the head motion was referred to: after the gaps are followed every
            // frame is complete, so resolving it again would pick frame 0.
            let at_rest = RetargetOptions {
                rest_frame: Some(rest),
                ..opts.retarget.clone()
            };
            retarget(
                &take,
                mesh,
                correspondence,
                correspondence_path,
                set,
                &at_rest,
            )?
        }
    };
    Ok(PreparedMarkers {
        take,
        head,
        rigidity,
        retarget,
        notes,
    })
}

/// A saved retarget's rest pose in the take that is further than this from the take's own
/// rest frame (RMS over the markers, metres) was made from another take: capture noise is
/// about half a millimetre, another take's rest a head's position in the volume away.
const REST_TOLERANCE_M: f64 = 1e-3;

/// Refuses a saved retarget made from another take: it measures each marker's motion from its
/// own take's rest pose, so this take's would come out offset by the difference between the
/// two rests in every frame.
fn check_rest_in_take(r: &Retarget, take: &Take, rest: usize) -> Result<()> {
    if rest >= take.frames() {
        return Err(Error::invalid_field(
            "chain",
            "retarget.options.rest_frame",
            format!(
                "the saved retarget's rest frame {rest} is past the take's {} frames",
                take.frames()
            ),
        ));
    }
    let (mut sum, mut n) = (0.0, 0usize);
    for m in &r.markers {
        let Some(c) = take.marker_index(&m.name) else {
            continue;
        };
        let p = glam::DVec3::from(take.position(rest, c));
        if p.is_finite() {
            sum += p.distance_squared(glam::DVec3::from(m.rest_in_take));
            n += 1;
        }
    }
    let rms = (sum / n.max(1) as f64).sqrt();
    if rms > REST_TOLERANCE_M {
        return Err(Error::invalid_field(
            "chain",
            "retarget.markers.rest_in_take",
            format!(
                "the saved retarget was made from take '{}', whose rest pose lies {:.1} mm (RMS \
                 over {n} markers) from this take's at frame {rest}: retarget this take instead",
                r.take,
                rms * 1e3
            ),
        ));
    }
    Ok(())
}

/// Prepares `mesh` for `raw` (a labelled take with the head's own motion in it).
pub fn prepare(
    mesh: Mesh,
    raw: &Take,
    correspondence: &Correspondence,
    correspondence_path: &Path,
    set: &MarkerSet,
    opts: &ChainOptions,
) -> Result<Prepared> {
    let PreparedMarkers {
        take,
        head,
        rigidity,
        retarget,
        notes,
    } = prepare_markers(&mesh, raw, correspondence, correspondence_path, set, opts)?;
    let topo = Topology::new(&mesh);
    let binding = match &opts.saved_binding {
        Some(b) => {
            b.check_mesh(&mesh, &crate::mesh::content_hash(&mesh))?;
            b.check_retarget(&retarget)?;
            if let Some(missing) = b
                .marker_names
                .iter()
                .find(|n| retarget.rest_position(n).is_none())
            {
                return Err(Error::invalid_field(
                    "chain",
                    format!("markers[{missing}]"),
                    format!("the saved binding's marker '{missing}' is not in the retarget"),
                ));
            }
            b.clone()
        }
        None => bind(&mesh, &topo, &retarget, set, &opts.bind)?,
    };
    let rig = head_rig(&mesh, &retarget, set);
    Ok(Prepared {
        mesh,
        topo,
        take,
        head,
        rigidity,
        retarget,
        binding,
        rig,
        notes,
    })
}

/// A note for each rigid marker that moved with the face enough to count for less than half in
/// the head pose.
fn rigidity_notes(rigidity: &Rigidity) -> Vec<String> {
    rigidity
        .labels
        .iter()
        .zip(&rigidity.motion_m)
        .zip(&rigidity.weights)
        .filter(|((_, m), &w)| w < 0.5 && m.is_finite())
        .map(|((label, m), w)| {
            format!(
                "rigid marker {label} moves {:.1} mm RMS with the face, not the skull: weighted {w:.2} in the head pose",
                m * 1000.0
            )
        })
        .collect()
}

/// One note per marker with spikes taken out (they are then followed like any gap).
fn spike_report_notes(report: &SpikeReport) -> Vec<String> {
    // The report lists spikes by marker then frame.
    report
        .spikes
        .chunk_by(|a, b| a.marker == b.marker)
        .map(|mine| {
            let worst = mine.iter().map(|s| s.distance_m).fold(0.0, f64::max);
            format!(
                "marker '{}': {} samples lay up to {:.1} mm from its neighbouring frames (from \
                 frame {}); taken out as spikes",
                mine[0].marker,
                mine.len(),
                worst * 1e3,
                mine[0].frame
            )
        })
        .collect()
}

/// A marker missing in some frames moves there with its neighbours' rigid motion (the gap fill
/// of cleaning, with no length limit); one note per marker names it and the frames.
fn follow_neighbours(take: &mut Take) -> Vec<String> {
    let opts = FillOptions {
        max_gap_s: f64::INFINITY,
        ..FillOptions::default()
    };
    let report = fill_gaps(take, &opts);
    let mut notes = Vec::new();
    for label in &take.labels {
        let fills: Vec<&Fill> = report.fills.iter().filter(|f| &f.marker == label).collect();
        if fills.is_empty() {
            continue;
        }
        let spans: Vec<String> = fills
            .iter()
            .map(|f| format!("{}–{} ({})", f.first_frame, f.last_frame, f.method))
            .collect();
        notes.push(format!(
            "marker '{label}' is missing in frames {}: it follows its neighbours there",
            spans.join(", ")
        ));
    }
    for gap in &report.unresolved {
        notes.push(format!(
            "marker '{}' stays missing in frames {}–{}: {}",
            gap.marker, gap.first_frame, gap.last_frame, gap.reason
        ));
    }
    notes
}
