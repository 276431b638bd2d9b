//! The retargeting and binding knobs, and saved stages, shared by `animate`, `render` and
//! `fidelity`: the thesis' experiment configuration or any saved stage reproduces without code.

use crate::bind::{Binding, Method};
use crate::experiment::chain::ChainOptions;
use crate::retarget::motion::MotionScaling;
use crate::retarget::rbf::Kernel;
use crate::retarget::{Mode, Retarget};
use anyhow::{Context, Result};
use std::path::PathBuf;

#[derive(clap::Args, Clone, Debug, Default)]
pub struct ChainArgs {
    /// Weighting method (default: biharmonic).
    #[arg(long, value_enum)]
    pub method: Option<Method>,
    /// RBF kernel of the retargeting network (default: multiquadric).
    #[arg(long, value_enum, conflicts_with = "retarget")]
    pub kernel: Option<Kernel>,
    /// thesis: the kernel sum as written; improved: similarity pre-alignment + affine term.
    #[arg(long, value_enum, conflicts_with = "retarget")]
    pub mode: Option<Mode>,
    /// Motion scaling (default: similarity; the thesis' experiments used global).
    #[arg(long, value_enum, conflicts_with = "retarget")]
    pub scaling: Option<MotionScaling>,
    /// Influences kept per vertex.
    #[arg(short, long, conflicts_with = "binding")]
    pub k: Option<usize>,
    /// A saved RETARGET.json (`markerskin retarget`) instead of retargeting.
    #[arg(long)]
    pub retarget: Option<PathBuf>,
    /// A saved BINDING.bin (`markerskin bind`) instead of binding.
    #[arg(long, conflicts_with = "method")]
    pub binding: Option<PathBuf>,
}

impl ChainArgs {
    /// The chain's options, with saved stages loaded.
    pub fn options(&self) -> Result<ChainOptions> {
        let mut o = self.settings().options(self.method.unwrap_or_default());
        if let Some(p) = &self.retarget {
            o.saved_retarget =
                Some(Retarget::load(p).with_context(|| format!("--retarget {}", p.display()))?);
        }
        if let Some(p) = &self.binding {
            o.saved_binding =
                Some(Binding::load(p).with_context(|| format!("--binding {}", p.display()))?);
        }
        Ok(o)
    }

    /// The knobs as an experiment's `[chain]` (saved stages go on the mesh entry).
    pub fn settings(&self) -> crate::experiment::spec::ChainSettings {
        crate::experiment::spec::ChainSettings {
            kernel: self.kernel,
            mode: self.mode,
            scaling: self.scaling,
            k: self.k,
        }
    }

    /// What a saved stage is checked against names its file.
    pub fn context(&self) -> String {
        [("--retarget", &self.retarget), ("--binding", &self.binding)]
            .iter()
            .filter_map(|(flag, p)| p.as_ref().map(|p| format!("{flag} {}", p.display())))
            .collect::<Vec<_>>()
            .join(", ")
    }
}
