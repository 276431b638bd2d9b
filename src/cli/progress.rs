//! The batch's progress as terminal bars (indicatif): one over the stimuli, one over the
//! current stimulus' frames; lines print above them, or plainly when stderr is no terminal.

use crate::experiment::Progress;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

/// Two bars: stimuli, and frames of the current one.
pub(crate) struct Bars {
    bars: MultiProgress,
    stimuli: ProgressBar,
    frames: ProgressBar,
}

fn styled(bar: ProgressBar, template: &str) -> ProgressBar {
    bar.with_style(
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()),
    )
}

impl Bars {
    pub(crate) fn new() -> Bars {
        let bars = MultiProgress::new();
        let stimuli = bars.add(styled(
            ProgressBar::new(0),
            "{pos}/{len} stimuli {wide_bar} {elapsed}",
        ));
        let frames = bars.add(styled(
            ProgressBar::new(0),
            "{msg} {pos}/{len} frames {wide_bar} {per_sec}",
        ));
        Bars {
            bars,
            stimuli,
            frames,
        }
    }
}

impl Progress for Bars {
    fn batch(&self, stimuli: usize) {
        self.stimuli.set_length(stimuli as u64);
    }
    fn stimulus(&self, id: &str) {
        self.stimuli.inc(1);
        self.frames.set_message(id.to_string());
    }
    fn frames(&self, frames: usize) {
        self.frames.set_length(frames as u64);
        self.frames.set_position(0);
    }
    fn frame_done(&self) {
        self.frames.inc(1);
    }
    fn say(&self, line: &str) {
        if self.bars.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bars.println(line).ok();
        }
    }
    fn finish(&self) {
        self.stimuli.finish_and_clear();
        self.frames.finish_and_clear();
    }
}
