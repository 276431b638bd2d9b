//! `view --live udp://HOST:PORT`: the viewer fed by live marker frames instead of the take.
//! The take the chain was prepared from is the reference: its labels are the markers expected,
//! its rest frame the rest pose the live frames are steadied against (`live::LiveSteadier`),
//! so the live markers land where the retarget expects them; with `--rest-from-live` the
//! performer's own first complete frame is their rest, their motion carried onto the
//! reference's (`LiveSteadier::rebased`).

use crate::deform::frames::{mesh_pose, HeadPose};
use crate::experiment::chain::Prepared;
use crate::live::{LiveSource, LiveStats, LiveSteadier};
use crate::markerset::MarkerSet;
use crate::retarget::TakeReader;
use anyhow::Result;
use glam::DVec3;
use std::time::Duration;

/// Frame `f` of `take`, per label (metres, NaN where unseen): the rest pose live frames are
/// steadied against.
pub(super) fn frame_of(take: &crate::mocap::Take, f: usize) -> Vec<DVec3> {
    (0..take.labels.len())
        .map(|m| DVec3::from(take.position(f, m)))
        .collect()
}

/// The live input of the viewer and the last frame it gave.
pub(super) struct Live {
    source: LiveSource,
    steady: LiveSteadier,
    /// The steadied markers (the live labels, the take's) in the retarget's order.
    reader: TakeReader,
    /// The last frame's steadied markers, in the live labels' order (the wrinkles' input).
    pub markers: Vec<DVec3>,
    /// The last frame's displacements (binding order) and head pose.
    pub deltas: Vec<[f32; 3]>,
    pub head: HeadPose,
    /// Frames handed over and steadied.
    pub frames: u64,
    /// When the viewer last said it is still waiting for a first frame.
    waiting_said: std::time::Instant,
    /// Which labels the frames received so far have never seen (for that line).
    never_seen: Vec<bool>,
}

/// Seconds between the lines a viewer with no live frame to show prints.
const WAITING_EVERY_S: u64 = 5;

impl Live {
    /// Listens on `url` for the markers of `p`'s take; `rest_from_live`: the rest pose is
    /// the first complete live frame, carried onto the take's.
    pub fn new(url: &str, p: &Prepared, set: &MarkerSet, rest_from_live: bool) -> Result<Live> {
        let labels = p.take.labels.clone();
        let rest = p.retarget.rest_frame();
        let reference = frame_of(&p.take, rest);
        let complete = reference.iter().all(|q| q.is_finite());
        let steady = match (rest_from_live, complete) {
            (true, true) => LiveSteadier::rebased(&labels, set, reference)?,
            (true, false) => anyhow::bail!(
                "--rest-from-live: the reference take's rest frame {rest} misses a marker"
            ),
            (false, _) => LiveSteadier::new(&labels, set, complete.then_some(reference))?,
        };
        // The rigid markers weighed as the chain weighed them in the take.
        let steady = match &p.rigidity {
            Some(r) => steady.weighted(r)?,
            None => steady,
        };
        let reader = TakeReader::new(&p.retarget, &p.take);
        let source = LiveSource::bind(url, labels)?;
        eprintln!("listening on {}", source.local_addr()?);
        Ok(Live {
            source,
            steady,
            reader,
            markers: Vec::new(),
            deltas: vec![[0.0; 3]; p.binding.marker_names.len()],
            head: HeadPose::IDENTITY,
            frames: 0,
            waiting_said: std::time::Instant::now(),
            never_seen: vec![true; p.take.labels.len()],
        })
    }

    /// Takes the newest frame waiting, if any, into `deltas` and `head`; whether one came.
    /// With `rig`, the frame is solved for the rig's weights and driven instead.
    pub fn poll(&mut self, scene: &mut super::view_scene::Scene) -> Result<bool> {
        let mut newest = None;
        while let Some(f) = self.source.next_frame(Duration::from_millis(1))? {
            newest = Some(f);
        }
        let Some(frame) = newest else {
            self.say_waiting();
            return Ok(false);
        };
        for (never, p) in self.never_seen.iter_mut().zip(&frame.positions) {
            *never &= !p.is_finite();
        }
        let refused = self.steady.refused_rests();
        let steady = self.steady.frame(&frame.positions)?;
        if self.steady.refused_rests() > refused && refused == 0 {
            eprintln!(
                "warning: view --live: a complete frame's rigid markers could not be fitted to \
                 the reference's; waiting for another as the performer's rest"
            );
        }
        let Some(steady) = steady else {
            self.say_waiting();
            return Ok(false);
        };
        let seen = self.reader.reorder(&steady.markers);
        match (&mut scene.rig, &mut scene.mapper) {
            (Some(rig), _) => rig.frame(seen, &mut self.deltas)?,
            (None, Some(mapper)) => {
                if self.deltas.len() != mapper.markers() {
                    self.deltas = vec![[0.0; 3]; mapper.markers()];
                }
                mapper.map(seen, &mut self.deltas)?;
            }
            (None, None) => anyhow::bail!("view: a scene without --rig lacks its marker mapper"),
        }
        self.head = mesh_pose(
            &scene.p.retarget,
            steady.head.rotation,
            steady.head.translation,
        );
        self.markers = steady.markers;
        self.frames += 1;
        Ok(true)
    }

    /// Until a first frame is shown, one line every few seconds saying what is awaited: any
    /// datagram at all, or a frame complete enough to be the rest pose (the labels never seen).
    fn say_waiting(&mut self) {
        if self.frames > 0 || self.waiting_said.elapsed().as_secs() < WAITING_EVERY_S {
            return;
        }
        self.waiting_said = std::time::Instant::now();
        let st = self.source.stats();
        let addr = self
            .source
            .local_addr()
            .map_or(String::new(), |a| format!(" on {a}"));
        if st.delivered == 0 {
            eprintln!(
                "view --live: no frame received yet{addr} ({} malformed datagrams)",
                st.malformed
            );
            return;
        }
        let never: Vec<&str> = self
            .source
            .labels()
            .iter()
            .zip(&self.never_seen)
            .filter(|(_, &n)| n)
            .map(|(l, _)| l.as_str())
            .collect();
        eprintln!(
            "view --live: {} frames received, none yet complete enough for the rest pose{}",
            st.delivered,
            if never.is_empty() {
                String::new()
            } else {
                format!(" ({} never seen)", never.join(", "))
            }
        );
    }

    /// What the source received and could not use.
    pub fn stats(&self) -> LiveStats {
        self.source.stats()
    }
}
