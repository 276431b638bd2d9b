//! The embedded default data (`assets/`): the LeePerrySmith head, its correspondence, the
//! AnimFace takes and the animface41 marker set, and the chain up to a retarget, as the main
//! job, benches, tests and examples use them.

use crate::error::{Error, Result};
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::{load_mesh, subdivide::subdivide_to, Mesh};
use crate::mocap::{read_take, Take};
use crate::retarget::{retarget, Retarget, RetargetOptions};
use std::path::{Path, PathBuf};

/// A file of `assets/`: relative to the working directory when it is there, else to the crate.
pub fn asset(relative: &str) -> PathBuf {
    let here = Path::new(relative);
    if here.exists() {
        here.to_path_buf()
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
    }
}

/// The embedded head and take, retargeted with the default options.
pub struct DefaultScene {
    pub mesh: Mesh,
    pub correspondence: Correspondence,
    pub correspondence_path: PathBuf,
    pub take: Take,
    pub set: MarkerSet,
    pub retarget: Retarget,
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
    let take = read_take(&asset(&format!("assets/takes/{take}")))?;
    let set = MarkerSet::preset("animface41")
        .ok_or_else(|| Error::Invalid("the animface41 preset is missing".into()))?;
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
