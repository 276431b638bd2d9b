//! The embedded default data (`assets/`): the LeePerrySmith head, its correspondence, the
//! AnimFace takes and the animface41 marker set, and the chain up to a retarget, as the main
//! job, benches, tests and examples use them.

use crate::error::{Error, Result};
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::{load_mesh, subdivide::subdivide_to, Mesh};
use crate::mocap::{read_take, Take};
use crate::retarget::{retarget, Retarget, RetargetOptions};
use std::path::{Path, PathBuf};

/// A file of `assets/`: under `MARKERSKIN_DATA` when it is set (the Python package points it at
/// the copy it carries, so an installed package never reads the build machine's source tree),
/// else relative to the working directory when it is there, else to the crate.
pub fn asset(relative: &str) -> PathBuf {
    if let Some(dir) = std::env::var_os("MARKERSKIN_DATA") {
        return Path::new(&dir).join(relative);
    }
    let here = Path::new(relative);
    if here.exists() {
        here.to_path_buf()
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
    }
}

/// The embedded head and take, retargeted with the default options.
pub struct DefaultScene {
    /// The LeePerrySmith head, subdivided when `default_scene` was asked for more vertices.
    pub mesh: Mesh,
    /// The head's correspondence: which mesh vertex each marker sits on.
    pub correspondence: Correspondence,
    /// Where the correspondence was read from (`assets/correspondences/LeePerrySmith.toml`).
    pub correspondence_path: PathBuf,
    /// The AnimFace take, as read (head motion still in it).
    pub take: Take,
    /// The animface41 marker set.
    pub set: MarkerSet,
    /// The take's markers retargeted onto the head with the default options.
    pub retarget: Retarget,
}

/// The embedded AnimFace take `name` of `assets/takes/`, read.
pub fn take(name: &str) -> Result<Take> {
    read_take(&asset(&format!("assets/takes/{name}")))
}

/// The head (subdivided to at least `vertices` when given; subdivision keeps the original
/// vertices first, so the correspondence stays valid) with `take` of `assets/takes/`.
pub fn default_scene(take: &str, vertices: Option<usize>) -> Result<DefaultScene> {
    let head = load_mesh(&asset("assets/LeePerrySmith.glb"), None)?;
    let mesh = match vertices {
        Some(v) => subdivide_to(&head, v),
        None => head,
    };
    let correspondence_path = asset("assets/correspondences/LeePerrySmith.toml");
    let correspondence = Correspondence::load(&correspondence_path)?;
    let take = self::take(take)?;
    let set = MarkerSet::preset("animface41")
        .ok_or_else(|| Error::invalid("defaults", "the animface41 preset is missing"))?;
    let retarget = retarget(
        &take,
        &mesh,
        &correspondence,
        &correspondence_path,
        &set,
        &RetargetOptions::default(),
    )?;
    Ok(DefaultScene {
        mesh,
        correspondence,
        correspondence_path,
        take,
        set,
        retarget,
    })
}
