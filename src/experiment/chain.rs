//! The chain every animation runs before its frames: the rigid head motion split off the take
//! (thesis §7.3.2), the markers retargeted onto the mesh, the mesh bound to them, the head rig.
//! One function so `animate`, `render` and `demo` prepare a stimulus the same way.

use crate::bind::{bind, BindOptions, Binding, Method};
use crate::clean::rigid::{estimate_head_motion, stabilise, HeadTrack};
use crate::clean::rigid_indices;
use crate::deform::frames::{frame_batch_at, head_rig, FrameBatch, HeadRig};
use crate::error::Result;
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::{topology::Topology, Mesh};
use crate::mocap::Take;
use crate::retarget::{retarget, Retarget, RetargetOptions};
use std::path::Path;

/// A mesh ready to be animated by a take.
pub struct Prepared {
    pub mesh: Mesh,
    pub topo: Topology,
    /// The take with its head motion removed: the expression alone.
    pub take: Take,
    /// The head motion, put back onto the mesh as a whole-head pose (§8.5).
    pub head: HeadTrack,
    pub retarget: Retarget,
    pub binding: Binding,
    pub rig: HeadRig,
}

impl Prepared {
    /// The marker displacements and head poses of take frames `keys`.
    pub fn frame_batch(&self, keys: &[usize]) -> Result<FrameBatch> {
        frame_batch_at(
            &self.take,
            &self.retarget,
            &self.binding.marker_names,
            Some(&self.head),
            keys.iter().copied(),
        )
    }
}

/// Prepares `mesh` for `raw` (a labelled take with the head's own motion in it).
pub fn prepare(
    mesh: Mesh,
    raw: &Take,
    correspondence: &Correspondence,
    correspondence_path: &Path,
    set: &MarkerSet,
    method: Method,
) -> Result<Prepared> {
    let rigid = rigid_indices(raw, set)?;
    let head = estimate_head_motion(raw, &rigid, 0)?;
    let take = stabilise(raw, &head);
    let retarget = retarget(
        &take,
        &mesh,
        correspondence,
        correspondence_path,
        set,
        &RetargetOptions::default(),
    )?;
    let topo = Topology::new(&mesh);
    let opts = BindOptions {
        method,
        ..BindOptions::default()
    };
    let binding = bind(&mesh, &topo, &retarget, set, &opts)?;
    let rig = head_rig(&mesh, &retarget, set);
    Ok(Prepared {
        mesh,
        topo,
        take,
        head,
        retarget,
        binding,
        rig,
    })
}
