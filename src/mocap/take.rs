//! The take: labelled marker trajectories in metres, NaN where a sample is missing, with the
//! provenance of every sample (ARCHITECTURE.md "Conventions").

use crate::error::{Error, Result};

/// Where a sample came from. Cleaning never overwrites a `Measured` sample silently: it changes
/// the provenance with the value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum Provenance {
    /// A sample the capture system recorded.
    Measured = 0,
    /// No sample: the marker was lost (position is NaN).
    Missing = 1,
    /// Taken over from a re-registered trajectory (thesis §7.3.1).
    Merged = 2,
    /// Gap filled by moving the marker with its neighbours' rigid motion (Kabsch).
    FilledRigid = 3,
    /// Gap filled by averaging neighbour displacements.
    FilledNeighbours = 4,
    /// Gap filled by linear interpolation.
    FilledLinear = 5,
    /// Leading gap held at the first good sample (as the thesis does).
    FilledHold = 6,
    /// Measured, then low-pass filtered.
    Filtered = 7,
    /// A gap longer than `FillOptions::long_gap_s` filled (the method is in the fill report):
    /// usable, but more made up than a short fill.
    FilledLong = 8,
    /// Gap filled by the marker's learnt relation to its neighbours' deformation (pattern
    /// fill), on top of their rigid motion.
    FilledPattern = 9,
}

/// Length unit a file declared. Readers convert to metres and fail on anything else.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Units {
    /// Metres (m).
    Metres,
    /// Centimetres (cm).
    Centimetres,
    /// Millimetres (mm).
    Millimetres,
    /// Inches (in).
    Inches,
}

impl Units {
    /// Parses a unit string as files write it ("mm", "cm", "m", "in", also "meters" ...).
    pub fn parse(s: &str) -> Option<Units> {
        match s.trim().trim_matches('\0').to_ascii_lowercase().as_str() {
            "m" | "meter" | "meters" | "metre" | "metres" => Some(Units::Metres),
            "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => {
                Some(Units::Centimetres)
            }
            "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => {
                Some(Units::Millimetres)
            }
            "in" | "inch" | "inches" => Some(Units::Inches),
            _ => None,
        }
    }
    /// The short symbol files write for the unit ("m", "cm", "mm", "in").
    pub fn symbol(self) -> &'static str {
        match self {
            Units::Metres => "m",
            Units::Centimetres => "cm",
            Units::Millimetres => "mm",
            Units::Inches => "in",
        }
    }
    /// Metres per one of this unit.
    pub fn to_metres(self) -> f64 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
            Units::Inches => 0.0254,
        }
    }
}

/// A marker take: `frames × markers` samples, frame-major.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Take {
    /// Marker labels, one per marker, in column order; markers are found by label.
    pub labels: Vec<String>,
    /// Capture rate in frames per second (Hz), finite and positive.
    pub rate_hz: f64,
    /// Frame number of the first frame as the file numbered it (C3D and TRC start at 1).
    pub first_frame: u32,
    /// The unit the source file declared; positions are always metres.
    pub source_units: Units,
    positions: Vec<[f64; 3]>,
    provenance: Vec<Provenance>,
    /// What the reader found damaged or read as missing, one line each naming the file, for
    /// the caller to show (the library prints nothing).
    #[serde(skip)]
    pub warnings: Vec<String>,
}

impl Take {
    /// Builds a take from frame-major positions in metres. NaN samples become `Missing`,
    /// the rest `Measured`.
    pub fn new(labels: Vec<String>, rate_hz: f64, positions: Vec<[f64; 3]>) -> Result<Take> {
        let markers = labels.len();
        if markers == 0 && !positions.is_empty() {
            return Err(Error::invalid("take", "has samples but no marker labels"));
        }
        if markers > 0 && !positions.len().is_multiple_of(markers) {
            return Err(Error::invalid(
                "take",
                format!(
                    "has {} samples, not a multiple of {markers} markers",
                    positions.len()
                ),
            ));
        }
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(Error::invalid_field(
                "take",
                "rate_hz",
                format!("rate {rate_hz} Hz is not a positive number"),
            ));
        }
        let provenance = positions
            .iter()
            .map(|p| {
                if p.iter().all(|v| v.is_finite()) {
                    Provenance::Measured
                } else {
                    Provenance::Missing
                }
            })
            .collect();
        let positions = positions
            .into_iter()
            .map(|p| {
                if p.iter().all(|v| v.is_finite()) {
                    p
                } else {
                    [f64::NAN; 3]
                }
            })
            .collect();
        Ok(Take {
            labels,
            rate_hz,
            first_frame: 1,
            source_units: Units::Metres,
            positions,
            provenance,
            warnings: Vec::new(),
        })
    }

    /// The first frame in which every marker has a sample.
    pub fn first_complete_frame(&self) -> Option<usize> {
        let m = self.markers();
        (0..self.frames())
            .find(|&f| (0..m).all(|k| self.position(f, k).iter().all(|v| v.is_finite())))
    }

    /// The median over markers of each one's distance to its nearest other marker, at the frame
    /// with the most markers seen, and how many were seen there; None with fewer than two.
    pub fn median_spacing(&self) -> Option<(f64, usize)> {
        let seen = |f: usize| {
            (0..self.markers())
                .filter(|&m| !self.is_missing(f, m))
                .count()
        };
        let best = (0..self.frames()).max_by_key(|&f| seen(f))?;
        let points: Vec<glam::DVec3> = (0..self.markers())
            .filter(|&m| !self.is_missing(best, m))
            .map(|m| glam::DVec3::from(self.position(best, m)))
            .filter(|p| p.is_finite())
            .collect();
        Some((crate::markerset::median_spacing(&points)?, points.len()))
    }

    /// A warning when the markers lie too close together or too far apart for a face in the
    /// units the file gave (a face's markers lie 5–60 mm from their nearest neighbour; a CSV
    /// without a units line is read as metres): the units are likely wrong.
    pub fn scale_warning(&self) -> Option<String> {
        let (spacing, seen) = self.median_spacing()?;
        let mm = spacing * 1e3;
        (seen >= 3 && !(0.5..=600.0).contains(&mm)).then(|| {
            format!(
                "the markers lie {mm:.3} mm from their nearest neighbours (median) read as {}; a \
                 face's lie 5–60 mm apart: are the file's units right?",
                self.source_units.symbol()
            )
        })
    }

    /// Number of markers (labels).
    pub fn markers(&self) -> usize {
        self.labels.len()
    }
    /// Number of frames; 0 for a take without markers.
    pub fn frames(&self) -> usize {
        if self.labels.is_empty() {
            0
        } else {
            self.positions.len() / self.labels.len()
        }
    }
    /// Length of the take in seconds (frames / rate).
    pub fn duration_s(&self) -> f64 {
        self.frames() as f64 / self.rate_hz
    }
    /// Index of the marker with this label; `None` if the take has no such marker.
    pub fn marker_index(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }
    /// Position of `marker` at `frame` in metres; NaN when missing.
    pub fn position(&self, frame: usize, marker: usize) -> [f64; 3] {
        self.positions[frame * self.markers() + marker]
    }
    /// Where the sample of `marker` at `frame` came from.
    pub fn provenance(&self, frame: usize, marker: usize) -> Provenance {
        self.provenance[frame * self.markers() + marker]
    }
    /// Whether `marker` has no sample at `frame`.
    pub fn is_missing(&self, frame: usize, marker: usize) -> bool {
        self.provenance(frame, marker) == Provenance::Missing
    }
    /// One frame's samples, one per marker.
    pub fn frame(&self, frame: usize) -> &[[f64; 3]] {
        let m = self.markers();
        &self.positions[frame * m..(frame + 1) * m]
    }
    /// All samples, frame-major.
    pub fn samples(&self) -> &[[f64; 3]] {
        &self.positions
    }
    /// Provenance of all samples, frame-major like `samples`.
    pub fn provenances(&self) -> &[Provenance] {
        &self.provenance
    }
    /// Sets a sample and records where it came from; `None` marks it missing.
    pub fn set(
        &mut self,
        frame: usize,
        marker: usize,
        value: Option<[f64; 3]>,
        provenance: Provenance,
    ) {
        let i = frame * self.markers() + marker;
        match value {
            Some(p) => {
                self.positions[i] = p;
                self.provenance[i] = provenance;
            }
            None => {
                self.positions[i] = [f64::NAN; 3];
                self.provenance[i] = Provenance::Missing;
            }
        }
    }
    /// Fraction of samples that are missing (0 for an empty take).
    pub fn missing_fraction(&self) -> f64 {
        if self.provenance.is_empty() {
            return 0.0;
        }
        let missing = self
            .provenance
            .iter()
            .filter(|p| **p == Provenance::Missing)
            .count();
        missing as f64 / self.provenance.len() as f64
    }
    /// One marker's trajectory over all frames.
    pub fn trajectory(&self, marker: usize) -> Vec<[f64; 3]> {
        (0..self.frames())
            .map(|f| self.position(f, marker))
            .collect()
    }
}

/// The first label that appears twice, with both positions: a take's markers are found by
/// name, so a repeated one would silently hide the other.
pub fn duplicate_label(labels: &[String]) -> Option<(String, usize, usize)> {
    let mut seen = std::collections::HashMap::new();
    for (i, l) in labels.iter().enumerate() {
        if let Some(&first) = seen.get(l.as_str()) {
            return Some((l.clone(), first, i));
        }
        seen.insert(l.as_str(), i);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_samples_are_missing_and_counted() {
        let t = Take::new(
            vec!["a".into(), "b".into()],
            100.0,
            vec![[0.0; 3], [f64::NAN, 0.0, 0.0], [1.0; 3], [2.0; 3]],
        )
        .unwrap();
        assert_eq!(t.frames(), 2);
        assert!(t.is_missing(0, 1));
        assert_eq!(t.provenance(1, 0), Provenance::Measured);
        assert!((t.missing_fraction() - 0.25).abs() < 1e-12);
        assert!(t.position(0, 1).iter().all(|v| v.is_nan()));
    }

    #[test]
    fn ragged_samples_are_rejected() {
        assert!(Take::new(vec!["a".into(), "b".into()], 100.0, vec![[0.0; 3]; 3]).is_err());
        assert!(Take::new(vec!["a".into()], 0.0, vec![[0.0; 3]]).is_err());
    }

    #[test]
    fn units_parse_and_scale() {
        assert_eq!(Units::parse("mm\0"), Some(Units::Millimetres));
        assert_eq!(Units::parse(" cm "), Some(Units::Centimetres));
        assert_eq!(Units::parse("furlong"), None);
        assert_eq!(Units::Millimetres.to_metres(), 0.001);
    }
}
