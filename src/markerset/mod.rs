//! Marker sets: the names of a layout's markers, the facial region of each, the rigid set for
//! head motion, lip and eyelid membership for the surface restriction, and wrinkle compression
//! pairs. Presets ship embedded; any other set is a TOML file of the same shape.

mod correspondence;

pub use correspondence::Correspondence;

use crate::error::{Error, Result};
use crate::mocap::Take;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::Path;

/// Facial regions, as the thesis partitions the face.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Region {
    /// Forehead, above the brows.
    Forehead,
    /// Eyebrows.
    Brows,
    /// Eye corners.
    Eyes,
    /// Upper and lower eyelids.
    Eyelids,
    /// Cheeks.
    Cheeks,
    /// Nose bridge and tip.
    Nose,
    /// Lips and mouth corners.
    Mouth,
    /// Chin and jaw line.
    Chin,
    /// Markers on the ears.
    Ears,
    /// Markers on the head rig (hair-band, diadem or hat), not on the skin.
    HeadRig,
}

/// One marker of a set: its name in the takes and the facial region it sits in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerDef {
    /// The marker's label, as the takes name it.
    pub name: String,
    /// The facial region the marker sits in.
    pub region: Region,
    /// Moves only with the skull: used to estimate rigid head motion.
    #[serde(default)]
    pub rigid: bool,
}

/// Which markers sit on which side of the mouth and eye holes (thesis §8.4.3).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceGroups {
    /// Markers on the upper lip (mouth corners may belong to both lips).
    #[serde(default)]
    pub upper_lip: Vec<String>,
    /// Markers on the lower lip.
    #[serde(default)]
    pub lower_lip: Vec<String>,
    /// Markers on the performer's left upper eyelid.
    #[serde(default)]
    pub left_upper_eyelid: Vec<String>,
    /// Markers on the performer's left lower eyelid.
    #[serde(default)]
    pub left_lower_eyelid: Vec<String>,
    /// Markers on the performer's right upper eyelid.
    #[serde(default)]
    pub right_upper_eyelid: Vec<String>,
    /// Markers on the performer's right lower eyelid.
    #[serde(default)]
    pub right_lower_eyelid: Vec<String>,
}

impl SurfaceGroups {
    fn all(&self) -> impl Iterator<Item = (&'static str, &String)> {
        [
            ("upper_lip", &self.upper_lip),
            ("lower_lip", &self.lower_lip),
            ("left_upper_eyelid", &self.left_upper_eyelid),
            ("left_lower_eyelid", &self.left_lower_eyelid),
            ("right_upper_eyelid", &self.right_upper_eyelid),
            ("right_lower_eyelid", &self.right_lower_eyelid),
        ]
        .into_iter()
        .flat_map(|(field, names)| names.iter().map(move |n| (field, n)))
    }
}

/// Two markers whose compression (thesis eq. 8.33) drives one wrinkle-map area.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrinklePair {
    /// Identifies the pair, e.g. `forehead_L`.
    pub name: String,
    /// The wrinkle-map area it drives (forehead, brow_ridge, frown_lines, crows_feet, ...).
    pub area: String,
    /// The two markers whose distance, against the take's reference frame, gives the compression.
    pub markers: [String; 2],
}

/// A marker layout: its markers, their surface groups and wrinkle pairs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerSet {
    /// Identifies the set (a preset name such as `animface41`); correspondence files refer to it.
    pub name: String,
    /// Free text about the layout (empty when not given).
    #[serde(default)]
    pub description: String,
    /// Every marker of the layout; names are unique.
    pub markers: Vec<MarkerDef>,
    /// Lip and eyelid membership for the surface restriction (thesis §8.4.3).
    #[serde(default)]
    pub surface: SurfaceGroups,
    /// Compression pairs driving the wrinkle maps (empty: no wrinkle maps).
    #[serde(default)]
    pub wrinkle_pairs: Vec<WrinklePair>,
}

const PRESETS: &[(&str, &str)] = &[(
    "animface41",
    include_str!("../../assets/markersets/animface41.toml"),
)];

impl MarkerSet {
    /// Names of the built-in presets.
    pub fn preset_names() -> impl Iterator<Item = &'static str> {
        PRESETS.iter().map(|(n, _)| *n)
    }

    /// The built-in preset of that name; None when there is none.
    pub fn preset(name: &str) -> Option<MarkerSet> {
        let (_, text) = PRESETS.iter().find(|(n, _)| *n == name)?;
        // Presets are validated by a unit test, so this parse cannot fail at run time.
        MarkerSet::from_toml(text, Path::new(name)).ok()
    }

    /// A preset name (`animface41`) or the path of a marker-set TOML file.
    pub fn resolve(spec: &str) -> Result<MarkerSet> {
        match MarkerSet::preset(spec) {
            Some(set) => Ok(set),
            None if Path::new(spec).exists() => MarkerSet::load(Path::new(spec)),
            None => Err(Error::invalid(
                "marker set",
                format!(
                    "'{spec}' is neither a preset ({}) nor a file",
                    MarkerSet::preset_names().collect::<Vec<_>>().join(", ")
                ),
            )),
        }
    }

    /// Reads and validates a marker-set TOML file.
    pub fn load(path: &Path) -> Result<MarkerSet> {
        MarkerSet::from_toml(&crate::io::read_text(path)?, path)
    }

    /// Parses and validates marker-set TOML text; `path` only names the source in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<MarkerSet> {
        let set: MarkerSet = toml::from_str(text).map_err(|e| toml_error(path, text, &e))?;
        set.validate(path)?;
        Ok(set)
    }

    /// Checks names are unique and every reference names a marker of the set.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let mut seen = HashSet::new();
        for (i, m) in self.markers.iter().enumerate() {
            if m.name.trim().is_empty() {
                return Err(Error::format(
                    path,
                    format!("markers[{i}].name"),
                    "empty marker name",
                ));
            }
            if !seen.insert(m.name.as_str()) {
                return Err(Error::format(
                    path,
                    format!("markers[{i}].name"),
                    format!("duplicate marker '{}'", m.name),
                ));
            }
        }
        for (field, name) in self.surface.all() {
            if !seen.contains(name.as_str()) {
                return Err(Error::format(
                    path,
                    format!("surface.{field}"),
                    format!("'{name}' is not a marker of this set"),
                ));
            }
        }
        for (i, p) in self.wrinkle_pairs.iter().enumerate() {
            for name in &p.markers {
                if !seen.contains(name.as_str()) {
                    return Err(Error::format(
                        path,
                        format!("wrinkle_pairs[{i}].markers"),
                        format!("'{name}' is not a marker of this set"),
                    ));
                }
            }
            if p.markers[0] == p.markers[1] {
                return Err(Error::format(
                    path,
                    format!("wrinkle_pairs[{i}].markers"),
                    "a pair needs two different markers",
                ));
            }
        }
        Ok(())
    }

    /// Marker names, in the set's order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.markers.iter().map(|m| m.name.as_str())
    }
    /// The marker of that name; None when the set has none.
    pub fn get(&self, name: &str) -> Option<&MarkerDef> {
        self.markers.iter().find(|m| m.name == name)
    }
    /// Names of the rigid markers, which carry the head motion.
    pub fn rigid_markers(&self) -> impl Iterator<Item = &str> {
        self.markers
            .iter()
            .filter(|m| m.rigid)
            .map(|m| m.name.as_str())
    }
    /// Names of the markers in one facial region.
    pub fn in_region(&self, region: Region) -> impl Iterator<Item = &str> {
        self.markers
            .iter()
            .filter(move |m| m.region == region)
            .map(|m| m.name.as_str())
    }

    /// Markers of the set that the take lacks (empty when the take covers the set).
    pub fn missing_from(&self, take: &Take) -> Vec<String> {
        self.names()
            .filter(|n| take.marker_index(n).is_none())
            .map(String::from)
            .collect()
    }
}

/// A TOML reader's error at the line and column it points to (`text` is what was read), so
/// a wrong type or a syntax error is found in an editor.
pub(crate) fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> Error {
    let at = match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!("line {line} column {column}")
        }
        None => "toml".into(),
    };
    Error::format(path, at, e.message().to_string())
}

/// The median over `points` of each one's distance to its nearest other point: the marker
/// spacing that distances in the stages are measured in. `None` for fewer than two points (or
/// none apart).
pub fn median_spacing(points: &[glam::DVec3]) -> Option<f64> {
    let mut d: Vec<f64> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            points
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, q)| p.distance(*q))
                .fold(f64::INFINITY, f64::min)
        })
        .filter(|d| d.is_finite())
        .collect();
    d.sort_by(f64::total_cmp);
    d.get(d.len() / 2).copied().filter(|&s| s > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn animface41_preset_is_complete() {
        let set = MarkerSet::preset("animface41").expect("preset parses and validates");
        assert_eq!(set.markers.len(), 41);
        assert_eq!(set.rigid_markers().count(), 6);
        assert_eq!(set.wrinkle_pairs.len(), 10);
        assert_eq!(set.in_region(Region::Mouth).count(), 8);
        assert_eq!(set.surface.upper_lip.len(), 3);
        assert_eq!(set.get("Leye_Up").unwrap().region, Region::Eyelids);
    }

    #[test]
    fn bad_sets_name_the_field() {
        let p = Path::new("set.toml");
        let dup = "name='x'\nmarkers=[{name='a',region='chin'},{name='a',region='chin'}]";
        assert!(MarkerSet::from_toml(dup, p)
            .unwrap_err()
            .to_string()
            .contains("markers[1].name"));
        let dangling = "name='x'\nmarkers=[{name='a',region='chin'}]\n[surface]\nupper_lip=['b']";
        assert!(MarkerSet::from_toml(dangling, p)
            .unwrap_err()
            .to_string()
            .contains("surface.upper_lip"));
        let region = "name='x'\nmarkers=[{name='a',region='elbow'}]";
        let e = MarkerSet::from_toml(region, p).unwrap_err().to_string();
        assert!(e.contains("set.toml") && e.contains("line 2 column"), "{e}");
        assert!(MarkerSet::resolve("no-such-preset").is_err());
    }
}
