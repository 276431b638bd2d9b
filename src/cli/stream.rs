//! `markerskin stream TAKE --to udp://HOST:PORT`: replays a take as live marker frames
//! (`live` module format), the test client of live input and a bridge for recorded takes.

use crate::live::send_take;
use crate::mocap::read_take;
use anyhow::{bail, Result};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct StreamArgs {
    /// The take to send (.c3d, .trc, .csv).
    take: PathBuf,
    /// Where to: udp://HOST:PORT.
    #[arg(long)]
    to: String,
    /// Frames per second (default: the take's rate; 0: as fast as possible).
    #[arg(long)]
    rate: Option<f64>,
    /// First frame of the take to send.
    #[arg(long, default_value_t = 0)]
    first: usize,
    /// Frames to send (default: to the end of the take).
    #[arg(long)]
    frames: Option<usize>,
}

pub fn run_stream(args: StreamArgs) -> Result<()> {
    if !args.to.starts_with("udp://") {
        bail!("--to '{}': expected udp://HOST:PORT", args.to);
    }
    let take = read_take(&args.take)?;
    // Sending nothing is refused, not reported as done.
    if args.first >= take.frames() {
        bail!(
            "--first {}: {} has {} frames (0…{}), so nothing would be sent",
            args.first,
            args.take.display(),
            take.frames(),
            take.frames().saturating_sub(1)
        );
    }
    if args.frames == Some(0) {
        bail!("--frames 0: nothing would be sent");
    }
    let end = args
        .frames
        .map_or(take.frames(), |n| args.first.saturating_add(n));
    let start = Instant::now();
    let sent = send_take(&take, &args.to, args.first..end, args.rate)?;
    println!(
        "sent {sent} frames of {} markers to {} in {:.2} s",
        take.markers(),
        args.to,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
