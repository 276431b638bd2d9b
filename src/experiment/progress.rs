//! What a batch reports while it runs, so the caller decides how to show it: the CLI draws
//! progress bars, an embedder may log it or ignore it.

/// Callbacks from `run_experiment`. Every method has a default that does nothing, except
/// `say`, which writes its line to stderr.
pub trait Progress: Sync {
    /// The batch owns `stimuli` stimuli.
    fn batch(&self, _stimuli: usize) {}
    /// Stimulus `id` is next (rendered, or skipped when an earlier run finished it).
    fn stimulus(&self, _id: &str) {}
    /// The current stimulus renders `frames` frames.
    fn frames(&self, _frames: usize) {}
    /// One more frame of the current stimulus is rendered (possibly from several threads).
    fn frame_done(&self) {}
    /// A line for whoever runs the batch: a stimulus failed, a device was replaced.
    fn say(&self, line: &str) {
        eprintln!("{line}");
    }
    /// The batch is over.
    fn finish(&self) {}
}

/// Lines on stderr and nothing else.
pub struct Lines;

impl Progress for Lines {}
