//! A take's frames read as the markers a retarget expects: its markers' columns found once,
//! each frame then read in the retarget's order with NaN where the take lacks a marker or
//! misses it, as a live source gives them (`Retarget::map_markers`, `FrameMapper::map`).

use super::Retarget;
use crate::error::{Error, Result};
use crate::mocap::Take;
use glam::DVec3;

/// Reads frames of one take in the order of a retarget's markers.
pub struct TakeReader {
    /// Per retarget marker, its column in the take (none: the take lacks it).
    columns: Vec<Option<usize>>,
    seen: Vec<DVec3>,
}

impl TakeReader {
    /// The reader of `take` for `retarget`'s markers.
    pub fn new(retarget: &Retarget, take: &Take) -> TakeReader {
        TakeReader {
            columns: retarget
                .markers
                .iter()
                .map(|m| take.marker_index(&m.name))
                .collect(),
            seen: vec![DVec3::NAN; retarget.markers.len()],
        }
    }

    /// How many of the retarget's markers the take has a column for.
    pub fn found(&self) -> usize {
        self.columns.iter().flatten().count()
    }

    /// A frame given per label of the take the reader was made for (a live frame as
    /// `live::LiveSteadier` gives it), in the retarget's order, NaN where the take lacks one.
    pub fn reorder(&mut self, per_label: &[DVec3]) -> &[DVec3] {
        for (s, c) in self.seen.iter_mut().zip(&self.columns) {
            *s = c
                .and_then(|c| per_label.get(c).copied())
                .unwrap_or(DVec3::NAN);
        }
        &self.seen
    }

    /// Frame `frame` of `take` (the take the reader was made for), metres, NaN where unseen.
    /// A frame past the take's end is an error, not its last frame.
    pub fn frame(&mut self, take: &Take, frame: usize) -> Result<&[DVec3]> {
        if frame >= take.frames() {
            return Err(Error::invalid_field(
                "retarget",
                "frame",
                format!("frame {frame} is past the take's {} frames", take.frames()),
            ));
        }
        for (s, c) in self.seen.iter_mut().zip(&self.columns) {
            *s = c.map_or(DVec3::NAN, |c| DVec3::from(take.position(frame, c)));
        }
        Ok(&self.seen)
    }
}
