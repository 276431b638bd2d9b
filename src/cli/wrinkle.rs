//! `markerskin wrinkle-map` (a line drawing → a tangent-space normal map) and
//! `markerskin compression` (eq. 8.33 per wrinkle pair per frame of a take, as CSV).

use crate::clean::rigid::{estimate_head_motion, stabilise};
use crate::clean::rigid_indices;
use crate::markerset::MarkerSet;
use crate::wrinkle::{compression_track, CompressionOptions, LineOptions, NormalMap};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct WrinkleMapArgs {
    /// Dark wrinkle lines drawn on white (any image format the build reads: PNG).
    lines: PathBuf,
    /// Wrinkle width in pixels (the blur's σ is half of it).
    #[arg(long, default_value_t = 6.0)]
    width: f32,
    /// Steepness of the furrows' walls.
    #[arg(long, default_value_t = 1.0)]
    strength: f32,
    /// Light lines on a dark background.
    #[arg(long)]
    invert: bool,
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run_wrinkle_map(args: WrinkleMapArgs) -> Result<()> {
    super::outputs_ready(&[("-o", Some(&args.output), "png")])?;
    if !(args.width.is_finite() && args.width >= 0.0) {
        bail!(
            "--width {} must be a non-negative number of pixels",
            args.width
        );
    }
    if !args.strength.is_finite() {
        bail!("--strength {} must be a number", args.strength);
    }
    let opts = LineOptions {
        width_px: args.width,
        strength: args.strength,
        invert: args.invert,
    };
    let map = NormalMap::from_line_drawing(&args.lines, &opts)?;
    map.save_png(&args.output)?;
    eprintln!(
        "{}: {}×{} tangent-space normal map (glTF convention, 128 = flat)",
        args.output.display(),
        map.width,
        map.height
    );
    Ok(())
}

#[derive(clap::Args)]
pub struct CompressionArgs {
    /// A labelled take; its head motion is removed first (rigid markers of the marker set).
    #[arg(long)]
    take: PathBuf,
    /// Marker set (preset name or TOML) with the wrinkle pairs.
    #[arg(long, default_value = "animface41")]
    markerset: String,
    /// The neutral frame whose distances are d0 (the thesis used the first).
    #[arg(long, default_value_t = 0)]
    reference_frame: usize,
    /// s of eq. 8.33 (the thesis recommends 5–8).
    #[arg(long, default_value_t = crate::wrinkle::compression::DEFAULT_SCALE)]
    scale: f64,
    /// Measure the markers where an expression amplified by A puts them.
    #[arg(long, default_value_t = 1.0)]
    amplify: f64,
    /// CSV: frame,time_s,<pair>... with p in [0, 1].
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run_compression(args: CompressionArgs) -> Result<()> {
    super::outputs_ready(&[("-o", Some(&args.output), "csv")])?;
    let set = MarkerSet::resolve(&args.markerset)?;
    let raw = super::read_take(&args.take, false)?;
    let context = || args.take.display().to_string();
    let rigid = rigid_indices(&raw, &set).with_context(context)?;
    let head = estimate_head_motion(&raw, &rigid, args.reference_frame).with_context(context)?;
    let take = stabilise(&raw, &head);
    let opts = CompressionOptions {
        reference_frame: args.reference_frame,
        scale: args.scale,
        amplify: args.amplify,
    };
    let track = compression_track(&take, &set, &opts).with_context(context)?;
    track.write_csv(&args.output)?;
    let peak = |i: usize| {
        (0..track.frames())
            .map(|f| track.p[f * track.pairs.len() + i])
            .filter(|p| p.is_finite())
            .fold(0.0, f64::max)
    };
    let peaks: Vec<String> = (0..track.pairs.len())
        .map(|i| format!("{} {:.2}", track.pairs[i], peak(i)))
        .collect();
    eprintln!(
        "{}: {} frames × {} pairs; peaks: {}",
        args.output.display(),
        track.frames(),
        track.pairs.len(),
        peaks.join(", ")
    );
    Ok(())
}
