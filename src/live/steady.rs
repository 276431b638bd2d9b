//! Live frames made ready for the retarget with no look-ahead, since a live take has no
//! cleaning pass: the rest pose is the first frame with every marker seen (or a reference
//! take's), the head pose of each frame is the rigid fit of the rigid markers to the rest
//! (Arun's method, eq. 7.3–7.10, as `clean::rigid` fits whole takes; `weighted`, with the
//! weights `clean::rigidity` learnt from a take, as the chain fits it), and a marker not seen
//! moves from where it was last with the rigid motion of its nearest seen neighbours since
//! then, or stays there when fewer than three of them are seen.
//!
//! A performer live is seldom the reference take's, nor in its capture volume: `rebased` takes
//! the performer's own first complete frame as their rest and carries their motion from it
//! onto the reference's rest pose, turned into the reference's frame by the rigid fit of the
//! two rests' rigid markers, so the retarget made from the reference sees the motion and not
//! the difference between two faces.

use crate::clean::rigid::{kabsch, kabsch_weighted, RigidTransform};
use crate::clean::rigidity::Rigidity;
use crate::error::{Error, Result};
use crate::markerset::MarkerSet;
use glam::DVec3;

/// Neighbours whose rigid motion carries a marker that was not seen.
const NEIGHBOURS: usize = 6;

/// One live frame, ready: markers with the head motion taken out, and that head motion.
#[derive(Clone, Debug, PartialEq)]
pub struct SteadyFrame {
    /// Per label, metres in the rest pose's head frame (every marker has a place).
    pub markers: Vec<DVec3>,
    /// `p_now ≈ R p_rest + t` for the rigid markers; the last one seen (identity at first)
    /// when fewer than three are seen.
    pub head: RigidTransform,
    /// Markers not seen in this frame and carried by their neighbours.
    pub carried: usize,
    /// Markers not seen that stayed where they were last (too few neighbours seen).
    pub held: usize,
}

/// The causal preparation of live frames for markers named `labels`.
pub struct LiveSteadier {
    labels: usize,
    rigid: Vec<usize>,
    /// Each rigid marker's label and weight in the head pose (1 unless `weighted`).
    rigid_labels: Vec<String>,
    weights: Vec<f64>,
    rest: Option<Vec<DVec3>>,
    neighbours: Vec<Vec<usize>>,
    last: Vec<DVec3>,
    head: RigidTransform,
    /// `rebased`: the reference the motion is carried onto, and once the live rest is known,
    /// the rigid map of it onto the reference.
    onto: Option<(Vec<DVec3>, Option<RigidTransform>)>,
    refused_rests: usize,
}

impl LiveSteadier {
    /// For frames of `labels`; the rigid markers are `set`'s (three or more among the labels),
    /// the rest pose `reference` (per label, metres) or else the first complete frame.
    pub fn new(
        labels: &[String],
        set: &MarkerSet,
        reference: Option<Vec<DVec3>>,
    ) -> Result<LiveSteadier> {
        let rigid: Vec<usize> = set
            .rigid_markers()
            .filter_map(|n| labels.iter().position(|l| l == n))
            .collect();
        if rigid.len() < 3 {
            return Err(Error::invalid(
                "live",
                format!(
                    "{} of the set's rigid markers among the labels; the head pose needs 3",
                    rigid.len()
                ),
            ));
        }
        if let Some(r) = &reference {
            check_reference(r, labels)?;
        }
        let mut s = LiveSteadier {
            labels: labels.len(),
            rigid_labels: rigid.iter().map(|&i| labels[i].clone()).collect(),
            weights: vec![1.0; rigid.len()],
            rigid,
            rest: None,
            neighbours: Vec::new(),
            last: Vec::new(),
            head: RigidTransform::IDENTITY,
            onto: None,
            refused_rests: 0,
        };
        if let Some(r) = reference {
            s.set_rest(r);
        }
        Ok(s)
    }

    /// For frames of `labels` whose rest is their own first complete frame (the first whose
    /// rigid markers fit the reference's), carried onto
    /// `reference` (per label, metres; a reference take's rest): each frame's markers come out
    /// as the reference plus the performer's motion from their rest, turned into the
    /// reference's frame, and the head pose in that frame (module notes).
    pub fn rebased(
        labels: &[String],
        set: &MarkerSet,
        reference: Vec<DVec3>,
    ) -> Result<LiveSteadier> {
        check_reference(&reference, labels)?;
        let mut s = LiveSteadier::new(labels, set, None)?;
        // A reference whose rigid markers lie on a line or a point fits no live rest: refused
        // here, or every complete frame would be turned down as a rest.
        let rigid: Vec<DVec3> = s.rigid.iter().map(|&i| reference[i]).collect();
        if kabsch(&rigid, &rigid).is_none() {
            return Err(Error::invalid_field(
                "live",
                "reference",
                "the reference's rigid markers lie on a line or a point: no rest can be fitted to them",
            ));
        }
        s.onto = Some((reference, None));
        Ok(s)
    }

    /// The head pose fitted with `rigidity`'s weights (a take's, `clean::rigidity`), matched by
    /// label, as the chain fits that take: a "rigid" marker that moved with the face there
    /// counts for less live too. A rigid marker it does not name keeps weight 1. Refused: a
    /// weight per label missing, or one that is not a positive number.
    pub fn weighted(mut self, rigidity: &Rigidity) -> Result<LiveSteadier> {
        if rigidity.weights.len() != rigidity.labels.len() {
            return Err(Error::invalid_field(
                "live",
                "rigidity.weights",
                format!(
                    "rigidity: {} weights for {} labels",
                    rigidity.weights.len(),
                    rigidity.labels.len()
                ),
            ));
        }
        if let Some(i) = rigidity
            .weights
            .iter()
            .position(|w| !(w.is_finite() && *w > 0.0))
        {
            return Err(Error::invalid_field(
                "live",
                format!("rigidity.weights[{i}]"),
                format!(
                    "rigidity weight {i} ({}) is {}, not a positive number",
                    rigidity.labels[i], rigidity.weights[i]
                ),
            ));
        }
        for (w, label) in self.weights.iter_mut().zip(&self.rigid_labels) {
            if let Some(j) = rigidity.labels.iter().position(|r| r == label) {
                *w = rigidity.weights[j];
            }
        }
        Ok(self)
    }

    /// The rest pose, once known (the live one for `rebased`).
    pub fn rest(&self) -> Option<&[DVec3]> {
        self.rest.as_deref()
    }

    fn set_rest(&mut self, rest: Vec<DVec3>) {
        self.neighbours = (0..rest.len())
            .map(|i| {
                let mut by: Vec<usize> = (0..rest.len()).filter(|&j| j != i).collect();
                by.sort_by(|&a, &b| {
                    rest[a]
                        .distance_squared(rest[i])
                        .total_cmp(&rest[b].distance_squared(rest[i]))
                });
                by.truncate(NEIGHBOURS);
                by
            })
            .collect();
        self.last = rest.clone();
        self.rest = Some(rest);
    }

    /// Complete frames refused as the live rest pose (`rebased`): their rigid markers could not
    /// be fitted to the reference's.
    pub fn refused_rests(&self) -> usize {
        self.refused_rests
    }

    /// Frame `seen` (per label, metres, NaN where not seen), ready; `None` until the rest
    /// pose is known (no reference and no complete frame yet).
    /// A frame of another length than the labels' is refused.
    pub fn frame(&mut self, seen: &[DVec3]) -> Result<Option<SteadyFrame>> {
        if seen.len() != self.labels {
            return Err(Error::invalid(
                "live",
                format!(
                    "a frame of {} markers for {} labels",
                    seen.len(),
                    self.labels
                ),
            ));
        }
        if self.rest.is_none() {
            if seen.iter().any(|p| !p.is_finite()) {
                return Ok(None);
            }
            if let Some((reference, align)) = &mut self.onto {
                let (from, to): (Vec<DVec3>, Vec<DVec3>) =
                    self.rigid.iter().map(|&i| (seen[i], reference[i])).unzip();
                *align = kabsch(&from, &to);
                if align.is_none() {
                    // Rigid markers in a line or on one point (a bridge's placeholder frame):
                    // not a rest pose; the next complete frame is tried instead.
                    self.refused_rests += 1;
                    return Ok(None);
                }
            }
            self.set_rest(seen.to_vec());
        }
        let Some(rest) = self.rest.as_ref() else {
            return Ok(None);
        };
        let ((from, to), weights): ((Vec<DVec3>, Vec<DVec3>), Vec<f64>) = self
            .rigid
            .iter()
            .zip(&self.weights)
            .filter(|(&i, _)| seen[i].is_finite())
            .map(|(&i, &w)| ((rest[i], seen[i]), w))
            .unzip();
        if let Some(h) = kabsch_weighted(&from, &to, &weights) {
            self.head = h;
        }
        let back = self.head.inverse();
        let steady: Vec<DVec3> = seen
            .iter()
            .map(|p| {
                if p.is_finite() {
                    back.apply(*p)
                } else {
                    DVec3::NAN
                }
            })
            .collect();
        let (mut carried, mut held) = (0, 0);
        let mut markers = steady.clone();
        for (i, m) in markers.iter_mut().enumerate() {
            if m.is_finite() {
                continue;
            }
            let (from, to): (Vec<DVec3>, Vec<DVec3>) = self.neighbours[i]
                .iter()
                .filter(|&&j| steady[j].is_finite())
                .map(|&j| (self.last[j], steady[j]))
                .unzip();
            *m = match kabsch(&from, &to) {
                Some(local) => {
                    carried += 1;
                    local.apply(self.last[i])
                }
                None => {
                    held += 1;
                    self.last[i]
                }
            };
        }
        self.last.clone_from(&markers);
        let mut head = self.head;
        if let Some((reference, Some(align))) = &self.onto {
            // Motion from the live rest, turned by T onto the reference; the head's
            // p ↦ R p + t conjugated by T (q = T p): T ∘ H ∘ T⁻¹.
            for ((m, r), &p) in markers.iter_mut().zip(reference).zip(rest) {
                *m = *r + align.rotation * (*m - p);
            }
            head = align.compose(&head).compose(&align.inverse());
        }
        Ok(Some(SteadyFrame {
            markers,
            head,
            carried,
            held,
        }))
    }
}

/// A reference rest pose: one finite position per label.
fn check_reference(reference: &[DVec3], labels: &[String]) -> Result<()> {
    if reference.len() != labels.len() || reference.iter().any(|p| !p.is_finite()) {
        return Err(Error::invalid(
            "live",
            format!(
                "a reference of {} positions for {} labels, each seen",
                reference.len(),
                labels.len()
            ),
        ));
    }
    Ok(())
}
