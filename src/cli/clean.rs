//! `markerskin clean` and `markerskin corrupt`.

use super::read_take;
use crate::clean::corrupt::{corrupt, CorruptionSpec};
use crate::clean::label::Reference;
use crate::clean::{clean_take, CleanOptions, CleanResult};
use crate::markerset::MarkerSet;
use crate::mocap::{write_take, Provenance, Take};
use crate::picture::{draw_trajectories, Series};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct CleanArgs {
    /// The raw take (.c3d, .trc, .csv).
    raw: PathBuf,
    /// Marker set: a preset name (animface41) or a TOML file.
    #[arg(long, default_value = "animface41")]
    markerset: String,
    /// A take whose frame --reference-frame is the performer's neutral pose, labelled with the
    /// marker set's names; needed when the raw labels are not the set's names.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// The reference's neutral frame (0-based).
    #[arg(long, default_value_t = 0, requires = "reference")]
    reference_frame: usize,
    /// The clean take (.trc or .c3d).
    #[arg(short, long)]
    output: PathBuf,
    /// Head track CSV: frame, time, qw, qx, qy, qz, rx, ry, rz, tx, ty, tz.
    #[arg(long)]
    head_track: Option<PathBuf>,
    /// Add the head track to the output as four points (HEAD_ORIGIN, HEAD_X/Y/Z: the rigid
    /// markers' centroid and 5 cm axes, moved as the head moved), for C3D and TRC readers.
    #[arg(long)]
    head_points: bool,
    /// Everything the cleaning decided, as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// A picture of one marker's trajectory before and after cleaning (thesis Fig. 7.10).
    #[arg(long)]
    plot: Option<PathBuf>,
    /// The marker to plot (default: the one with most filled samples).
    #[arg(long)]
    plot_marker: Option<String>,
    /// Keep the rigid head motion in the output.
    #[arg(long)]
    no_head_motion_removal: bool,
    /// Skip the Butterworth low-pass.
    #[arg(long)]
    no_lowpass: bool,
    /// Gaps longer than this stay missing (seconds; default: none, every frame is filled).
    #[arg(long, default_value_t = f64::INFINITY)]
    max_gap_s: f64,
    /// Keep exact 0 0 0 samples of a TRC or CSV take as positions (by default they are lost
    /// samples, as Vicon-era exporters write them).
    #[arg(long)]
    keep_zeros: bool,
}

pub fn run_clean(args: CleanArgs) -> Result<()> {
    let outputs = [
        ("-o", Some(args.output.as_path()), ""),
        ("--head-track", args.head_track.as_deref(), "csv"),
        ("--report", args.report.as_deref(), "json"),
        ("--plot", args.plot.as_deref(), "png"),
    ];
    super::outputs_ready(&outputs)?;
    super::outputs_apart(
        &[
            ("RAW", Some(&args.raw)),
            ("--reference", args.reference.as_deref()),
        ],
        &outputs,
    )?;
    let set = MarkerSet::resolve(&args.markerset)?;
    // The clean take is labelled with the set's names: a name outside it is refused before
    // the work, not after the outputs are written.
    if let Some(name) = &args.plot_marker {
        if !set.markers.iter().any(|m| m.name == *name) {
            bail!(
                "--plot-marker {name}: marker set '{}' has no such marker",
                set.name
            );
        }
    }
    if args.max_gap_s.is_nan() || args.max_gap_s < 0.0 {
        bail!(
            "--max-gap-s {}: a gap's length in seconds, 0 or more",
            args.max_gap_s
        );
    }
    let raw = read_take(&args.raw, args.keep_zeros)?;
    let reference = match &args.reference {
        Some(path) => {
            let take = read_take(path, args.keep_zeros)?;
            Some(
                Reference::from_take_frame(&take, args.reference_frame)
                    .with_context(|| path.display().to_string())?,
            )
        }
        None => None,
    };
    let mut opts = CleanOptions::default();
    opts.fill.max_gap_s = args.max_gap_s;
    opts.remove_head_motion = !args.no_head_motion_removal;
    if args.no_lowpass {
        opts.lowpass = None;
    }
    let result = clean_take(&raw, &set, reference.as_ref(), &opts)
        .with_context(|| args.raw.display().to_string())?;
    let cleaned = match (&result.head_track, args.head_points) {
        (Some(track), true) => {
            let rigid = crate::clean::rigid_indices(&result.take, &set)?;
            crate::clean::rigid::with_head_points(&result.take, track, &rigid)?
        }
        (None, true) => anyhow::bail!(
            "--head-points draws the head motion the cleaning removes: it cannot go with \
             --no-head-motion-removal"
        ),
        _ => result.take.clone(),
    };
    write_take(&cleaned, &args.output)?;
    if let (Some(path), Some(track)) = (&args.head_track, &result.head_track) {
        crate::clean::rigid::write_head_track_csv(track, path)?;
    }
    if let Some(path) = &args.report {
        crate::io::write_atomic(
            path,
            serde_json::to_string_pretty(&result.report)?.as_bytes(),
        )?;
    }
    if let Some(path) = &args.plot {
        plot(&result, &raw, args.plot_marker.as_deref(), path)?;
    }
    let r = &result.report;
    eprintln!(
        "{}: {} markers in, {} out, {} merges, {} spikes taken out, {} fills, {} unresolved",
        args.output.display(),
        r.markers_in,
        r.markers_out,
        r.merge.merges.len(),
        r.spikes.spikes.len(),
        r.fill.fills.len(),
        r.unresolved.len()
    );
    if let Some(worst) = r
        .spikes
        .spikes
        .iter()
        .max_by(|a, b| a.distance_m.total_cmp(&b.distance_m))
    {
        eprintln!(
            "warning: {} samples lay more than {:.1} mm from their marker's neighbouring frames \
             and were refilled (worst {} at frame {}, {:.1} mm; --report lists them)",
            r.spikes.spikes.len(),
            r.spikes.floor_m * 1e3,
            worst.marker,
            worst.frame,
            worst.distance_m * 1e3
        );
    }
    for note in r.integrity.notes() {
        eprintln!("warning: {note}");
    }
    let long: Vec<&crate::clean::gaps::Fill> = r.fill.fills.iter().filter(|f| f.long).collect();
    if !long.is_empty() {
        let samples: usize = long.iter().map(|f| f.last_frame + 1 - f.first_frame).sum();
        eprintln!(
            "warning: {} gaps longer than {} s filled ({samples} samples, provenance FilledLong{})",
            long.len(),
            opts.fill.long_gap_s,
            match crate::mocap::extension(&args.output).as_str() {
                "c3d" => "; the C3D lists them in MARKERSKIN:LONG_FILLS".to_string(),
                ext => format!(
                    "; a {} file cannot flag them: --report lists them",
                    ext.to_uppercase()
                ),
            }
        );
    }
    Ok(())
}

fn plot(result: &CleanResult, raw: &Take, marker: Option<&str>, path: &Path) -> Result<()> {
    let labelled = &result.labelled;
    let m = match marker {
        Some(name) => labelled
            .marker_index(name)
            .with_context(|| format!("--plot-marker {name}: no such marker in the clean take"))?,
        None => (0..labelled.markers())
            .max_by_key(|&m| {
                (0..labelled.frames())
                    .filter(|&f| {
                        !matches!(
                            labelled.provenance(f, m),
                            Provenance::Measured | Provenance::Merged | Provenance::Missing
                        )
                    })
                    .count()
            })
            .context("the clean take has no markers")?,
    };
    let before = labelled.trajectory(m);
    // Measured and merged samples in one series, filled ones in another, so fills stand out.
    let split = |keep: bool| -> Vec<[f64; 3]> {
        (0..labelled.frames())
            .map(|f| {
                let measured = matches!(
                    labelled.provenance(f, m),
                    Provenance::Measured | Provenance::Merged
                );
                if measured == keep {
                    before[f]
                } else {
                    [f64::NAN; 3]
                }
            })
            .collect()
    };
    let (measured, filled) = (split(true), split(false));
    // The raw samples the cleaning took out (spikes, mislabelled stretches) where the raw take
    // has the marker under its clean name: drawn clipped to the panel, so a 30 cm spike shows
    // at the edge and does not flatten the rest.
    let taken_out: Vec<[f64; 3]> = match raw.marker_index(&labelled.labels[m]) {
        Some(r) if raw.frames() == labelled.frames() => (0..raw.frames())
            .map(|f| match (raw.is_missing(f, r), filled[f][0].is_finite()) {
                (false, true) => raw.position(f, r),
                _ => [f64::NAN; 3],
            })
            .collect(),
        _ => Vec::new(),
    };
    let after = result.take.trajectory(m);
    let title = format!(
        "{}: raw (black), taken out (orange), filled (red), clean without head motion (blue)",
        labelled.labels[m]
    );
    let series = [
        Series {
            name: "raw",
            colour: [0, 0, 0],
            values: &measured,
            clipped: false,
        },
        Series {
            name: "taken out",
            colour: [240, 140, 0],
            values: &taken_out,
            clipped: true,
        },
        Series {
            name: "filled",
            colour: [220, 0, 0],
            values: &filled,
            clipped: false,
        },
        Series {
            name: "clean",
            colour: [0, 90, 220],
            values: &after,
            clipped: false,
        },
    ];
    draw_trajectories(&title, labelled.rate_hz, &series, 1000, 600).save_png(path)?;
    Ok(())
}

#[derive(clap::Args)]
pub struct CorruptArgs {
    /// A clean, labelled take.
    clean: PathBuf,
    /// The raw take to write (.c3d writes gaps as zeros with residual -1, as Vicon does).
    #[arg(short, long)]
    output: PathBuf,
    /// What was done, for checking a cleaning against.
    #[arg(long)]
    truth: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Fraction of samples dropped.
    #[arg(long, default_value_t = 0.10)]
    dropout: f64,
    /// Rigid head motion added, degrees.
    #[arg(long, default_value_t = 4.0)]
    head_rotation_deg: f64,
    /// Gaussian jitter, millimetres.
    #[arg(long, default_value_t = 0.2)]
    jitter_mm: f64,
    /// Keep names and order (no shuffling, no re-registration).
    #[arg(long)]
    keep_labels: bool,
    /// Longest dropout in frames (the shortest is 3).
    #[arg(long, default_value_t = 60)]
    max_gap_frames: usize,
    /// Dropouts of one marker may overlap, making longer gaps.
    #[arg(long)]
    overlapping: bool,
    /// Make the rigid markers exactly rigid before the head motion is added, so the truth's
    /// head rotation is exact.
    #[arg(long)]
    rigid_head: bool,
    /// Marker set naming the rigid markers for --rigid-head.
    #[arg(long, default_value = "animface41")]
    markerset: String,
    /// For .trc output: write lost samples as 0 0 0 (as Vicon-era exporters do).
    #[arg(long)]
    zeros: bool,
}

pub fn run_corrupt(args: CorruptArgs) -> Result<()> {
    if !(0.0..0.9).contains(&args.dropout) {
        bail!("--dropout {} must be in [0, 0.9)", args.dropout);
    }
    let mut clean = read_take(&args.clean, false)?;
    if args.rigid_head {
        let set = MarkerSet::resolve(&args.markerset)?;
        let rigid = crate::clean::rigid_indices(&clean, &set)?;
        clean = crate::clean::corrupt::rigid_head(&clean, &rigid);
    }
    if args.zeros && crate::mocap::extension(&args.output) != "trc" {
        bail!("--zeros is for .trc output (C3D marks lost samples by a negative residual)");
    }
    let spec = CorruptionSpec {
        seed: args.seed,
        dropout_fraction: args.dropout,
        head_rotation_deg: args.head_rotation_deg,
        jitter_m: args.jitter_mm / 1000.0,
        reregister: !args.keep_labels,
        shuffle: !args.keep_labels,
        gap_frames: (3, args.max_gap_frames.max(3)),
        overlapping: args.overlapping,
        ..CorruptionSpec::default()
    };
    let (raw, truth) = corrupt(&clean, &spec);
    if args.zeros {
        crate::mocap::trc::write_trc_zeros(&raw, &args.output)?;
    } else {
        write_take(&raw, &args.output)?;
    }
    if let Some(path) = &args.truth {
        crate::io::write_atomic(path, truth.to_json().as_bytes())?;
    }
    eprintln!(
        "{}: {} markers, {:.1} % missing",
        args.output.display(),
        raw.markers(),
        100.0 * raw.missing_fraction()
    );
    Ok(())
}
