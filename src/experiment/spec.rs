//! The experiment file (TOML): meshes × takes × conditions → stimuli. Paths are relative to the
//! file. Every combination of the condition lists is one stimulus, named by its condition so
//! the output tree reads as the design:
//!
//! ```toml
//! name = "amplification"
//! [[meshes]]
//! name = "lee"
//! mesh = "../assets/LeePerrySmith.glb"
//! correspondence = "../assets/correspondences/LeePerrySmith.toml"
//! # retarget = "RETARGET.json"  # optional saved stages, made for this mesh
//! # binding = "BINDING.bin"     # (a binding fixes the method: conditions.method must match)
//! [[takes]]
//! name = "cheeks"
//! take = "../assets/takes/CheeksMoCap.trc"
//! seconds = [2.0, 6.0]          # optional: a part of the take
//! [conditions]
//! method = ["biharmonic"]
//! amplify = [1.0, 1.5, 2.0]
//! wrinkles = [true, false]
//! head_motion = [true]
//! morph = ["none"]
//! [chain]                        # optional: the retargeting and binding knobs
//! kernel = "polynomial"          # multiquadric (default), gaussian, polynomial
//! mode = "thesis"                # improved (default) or thesis
//! scaling = "global"             # similarity (default), global or regions
//! k = 8
//! [render]
//! width = 1280
//! height = 720
//! fps = 30
//! ```

use crate::bind::Method;
use crate::error::Result;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One head of the experiment (`[[meshes]]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshEntry {
    /// Mesh name, the first part of its stimuli's ids.
    pub name: String,
    /// The mesh file (.glb, .gltf or .obj).
    pub mesh: PathBuf,
    /// The correspondence file: which mesh vertex each marker sits on.
    pub correspondence: PathBuf,
    /// A saved RETARGET.json for this mesh, used instead of retargeting each take.
    #[serde(default)]
    pub retarget: Option<PathBuf>,
    /// A saved BINDING.bin for this mesh, used instead of binding.
    #[serde(default)]
    pub binding: Option<PathBuf>,
}

/// The retargeting and binding knobs (`[chain]`); absent ones keep the library's defaults.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSettings {
    /// Radial function of the retargeting network.
    pub kernel: Option<crate::retarget::rbf::Kernel>,
    /// Retargeting as the thesis writes it or improved.
    pub mode: Option<crate::retarget::Mode>,
    /// How the marker displacements are scaled onto the mesh.
    pub scaling: Option<crate::retarget::motion::MotionScaling>,
    /// Marker influences kept per vertex by the binding (at least 1).
    pub k: Option<usize>,
}

impl ChainSettings {
    /// The chain's options for one method.
    pub fn options(&self, method: Method) -> crate::experiment::chain::ChainOptions {
        let mut o = crate::experiment::chain::ChainOptions::default();
        o.bind.method = method;
        if let Some(k) = self.k {
            o.bind.k = k;
        }
        if let Some(k) = self.kernel {
            o.retarget.kernel = k;
        }
        if let Some(m) = self.mode {
            o.retarget.mode = m;
        }
        if let Some(s) = self.scaling {
            o.retarget.scaling = s;
        }
        o
    }
}

/// One take of the experiment (`[[takes]]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TakeEntry {
    /// Take name, the second part of its stimuli's ids.
    pub name: String,
    /// The labelled marker take (.c3d, .trc or .csv).
    pub take: PathBuf,
    /// [start, end) in seconds of the take; the whole take when absent. Exactly two numbers:
    /// a third is refused, not dropped.
    #[serde(default, deserialize_with = "two_numbers")]
    pub seconds: Option<[f64; 2]>,
}

/// `[a, b]` and nothing more (serde's fixed arrays from TOML leave extra elements unread).
fn two_numbers<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<Option<[f64; 2]>, D::Error> {
    let v: Option<Vec<f64>> = Deserialize::deserialize(d)?;
    v.map(|v| {
        <[f64; 2]>::try_from(v.as_slice()).map_err(|_| {
            serde::de::Error::invalid_length(v.len(), &"two numbers, [start, end] in seconds")
        })
    })
    .transpose()
}

fn default_methods() -> Vec<String> {
    vec![Method::default_name().into()]
}
fn default_amplify() -> Vec<f64> {
    vec![1.0]
}
fn default_on() -> Vec<bool> {
    vec![true]
}
fn default_morph() -> Vec<String> {
    vec!["none".into()]
}

/// The condition lists (`[conditions]`): every combination of their values is one stimulus.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Conditions {
    /// Binding methods by name (thesis §8.4.2); the default method when absent.
    #[serde(default = "default_methods")]
    pub method: Vec<String>,
    /// Factors on the marker displacements (thesis §12; 1 = as captured, non-negative).
    #[serde(default = "default_amplify")]
    pub amplify: Vec<f64>,
    /// Wrinkle maps on or off (thesis §8.6); on for a mesh without UVs draws none.
    #[serde(default = "default_on")]
    pub wrinkles: Vec<bool>,
    /// Rigid head motion of the take put back onto the mesh, or the head held still.
    #[serde(default = "default_on")]
    pub head_motion: Vec<bool>,
    /// Geometric modification presets (thesis §8.2.2, `markerskin morph`); "none" leaves the
    /// mesh as it is.
    #[serde(default = "default_morph")]
    pub morph: Vec<String>,
}

impl Default for Conditions {
    fn default() -> Self {
        Conditions {
            method: default_methods(),
            amplify: default_amplify(),
            wrinkles: default_on(),
            head_motion: default_on(),
            morph: default_morph(),
        }
    }
}

/// How stimuli are rendered (`[render]`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderSettings {
    /// Frame width, pixels (1…8192, default 1280).
    #[serde(default = "RenderSettings::default_width")]
    pub width: u32,
    /// Frame height, pixels (1…8192, default 720).
    #[serde(default = "RenderSettings::default_height")]
    pub height: u32,
    /// Stimulus frame rate: stimulus frame k shows the take frame nearest k / fps into the span
    /// (`stimulus::key_frames`), so any rate keeps the take's timing.
    #[serde(default = "RenderSettings::default_fps")]
    pub fps: f64,
    /// Side of the generated wrinkle maps.
    #[serde(default = "RenderSettings::default_wrinkle_resolution")]
    pub wrinkle_resolution: u32,
    /// Encode an MP4 when an ffmpeg binary is on PATH.
    #[serde(default = "RenderSettings::default_video")]
    pub video: bool,
}

impl RenderSettings {
    fn default_width() -> u32 {
        1280
    }
    fn default_height() -> u32 {
        720
    }
    fn default_fps() -> f64 {
        30.0
    }
    fn default_wrinkle_resolution() -> u32 {
        1024
    }
    fn default_video() -> bool {
        true
    }
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 1280,
            height: 720,
            fps: 30.0,
            wrinkle_resolution: 1024,
            video: true,
        }
    }
}

/// An experiment file: meshes × takes × conditions, and how its stimuli are made.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Experiment name (letters, digits, '-', '_' or '.').
    pub name: String,
    /// The heads, at least one.
    pub meshes: Vec<MeshEntry>,
    /// The takes, at least one.
    pub takes: Vec<TakeEntry>,
    /// The condition lists; an absent list holds its one default value.
    #[serde(default)]
    pub conditions: Conditions,
    /// The retargeting and binding knobs.
    #[serde(default)]
    pub chain: ChainSettings,
    /// The render settings.
    #[serde(default)]
    pub render: RenderSettings,
}

/// One stimulus: a mesh, a take and one value of every condition.
#[derive(Clone, Debug, PartialEq)]
pub struct Stimulus {
    /// The stimulus' name from its mesh, take and conditions, used as its folder name.
    pub id: String,
    /// Index into `Experiment::meshes`.
    pub mesh: usize,
    /// Index into `Experiment::takes`.
    pub take: usize,
    /// Binding method.
    pub method: Method,
    /// Factor on the marker displacements (1 = as captured).
    pub amplify: f64,
    /// Whether wrinkle maps are drawn.
    pub wrinkles: bool,
    /// Whether the take's rigid head motion moves the head.
    pub head_motion: bool,
    /// Geometric modification preset ("none" for the mesh as it is).
    pub morph: String,
}

fn on_off(b: bool) -> &'static str {
    if b {
        "on"
    } else {
        "off"
    }
}

impl Experiment {
    /// Reads an experiment file; its relative paths become relative to the file's folder.
    pub fn load(path: &Path) -> Result<Experiment> {
        let text = crate::io::read_text(path)?;
        let e = Experiment::from_toml(&text, path)?;
        e.check_files(path)?;
        Ok(e)
    }

    /// As `load`, from the file's text.
    pub fn from_toml(text: &str, path: &Path) -> Result<Experiment> {
        let mut e: Experiment =
            toml::from_str(text).map_err(|err| crate::markerset::toml_error(path, text, &err))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        for m in &mut e.meshes {
            m.mesh = dir.join(&m.mesh);
            m.correspondence = dir.join(&m.correspondence);
            m.retarget = m.retarget.as_ref().map(|p| dir.join(p));
            m.binding = m.binding.as_ref().map(|p| dir.join(p));
        }
        for t in &mut e.takes {
            t.take = dir.join(&t.take);
        }
        e.validate(path)?;
        Ok(e)
    }

    /// Every stimulus, in a fixed order (mesh, take, then the conditions as listed).
    pub fn stimuli(&self) -> Vec<Stimulus> {
        let c = &self.conditions;
        let mut out = Vec::new();
        for (mi, m) in self.meshes.iter().enumerate() {
            for (ti, t) in self.takes.iter().enumerate() {
                for method in &c.method {
                    for &amplify in &c.amplify {
                        for &wrinkles in &c.wrinkles {
                            for &head_motion in &c.head_motion {
                                for morph in &c.morph {
                                    let method = Method::parse(method).unwrap_or_default();
                                    let id = format!(
                                        "{}_{}_{}_amp{amplify:.2}_wrinkles-{}_head-{}_morph-{morph}",
                                        m.name,
                                        t.name,
                                        method.name(),
                                        on_off(wrinkles),
                                        on_off(head_motion)
                                    );
                                    out.push(Stimulus {
                                        id,
                                        mesh: mi,
                                        take: ti,
                                        method,
                                        amplify,
                                        wrinkles,
                                        head_motion,
                                        morph: morph.clone(),
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
        out
    }
}

/// `--shard I/N`: stimulus k belongs to shard k mod N (1-based I in the text).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 0-based shard number (I − 1).
    pub index: usize,
    /// Number of shards N (at least 1).
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Shard, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("'{s}' is not I/N"))?;
        let (i, n): (usize, usize) = (
            i.trim()
                .parse()
                .map_err(|_| format!("'{i}' is not a shard number"))?,
            n.trim()
                .parse()
                .map_err(|_| format!("'{n}' is not a shard count"))?,
        );
        if n == 0 || i == 0 || i > n {
            return Err(format!(
                "shard {i}/{n}: N must be 1 or more and I one of 1…N (shards count from 1)"
            ));
        }
        Ok(Shard {
            index: i - 1,
            count: n,
        })
    }
}

impl Shard {
    /// The one shard that owns every stimulus.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Whether stimulus `k` (its index in `Experiment::stimuli`) belongs to this shard.
    pub fn owns(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}
