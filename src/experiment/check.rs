//! Checking a batch's output tree against its experiment: every stimulus finished, and each
//! finished one's frames and contact sheet still hashing to the SHA-256 its record holds (the
//! renderer hashes the frame PNGs in order, then the contact sheet). What a cluster's final job
//! runs after the shards (`render --check`): it rebuilds the manifest from the finished
//! stimuli, so the shards' manifests merge into one. A finished stimulus rendered with other
//! settings or inputs than the experiment's now is stale, not finished.

use super::batch::{settings_digest, write_manifest, RECORD};
use super::spec::Experiment;
use super::stimulus::StimulusRecord;
use crate::error::Result;
use serde::Serialize;
use sha2::{Digest, Sha256};
use std::path::Path;

/// What `check` found.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CheckReport {
    /// Stimuli finished and intact.
    pub intact: Vec<String>,
    /// Stimuli with no finished folder (never rendered, failed, or still running).
    pub missing: Vec<String>,
    /// Finished stimuli whose files do not hash to their record's SHA-256, each with why.
    pub corrupt: Vec<(String, String)>,
    /// Intact stimuli rendered with other settings or inputs than the experiment's now (a
    /// render run renders them again).
    pub stale: Vec<String>,
    /// Folders left half-written under `.partial/` (a killed or requeued task's).
    pub partial: Vec<String>,
}

impl CheckReport {
    /// Whether every stimulus is there and intact.
    pub fn complete(&self) -> bool {
        self.missing.is_empty() && self.corrupt.is_empty() && self.stale.is_empty()
    }
}

/// Checks `out` against `exp` and rewrites its manifest from the finished stimuli.
pub fn check(exp: &Experiment, out: &Path) -> Result<CheckReport> {
    let all = exp.stimuli();
    let mut report = CheckReport::default();
    let mut files = std::collections::HashMap::new();
    for s in &all {
        let dir = out.join(&s.id);
        let Ok(bytes) = std::fs::read(dir.join(RECORD)) else {
            report.missing.push(s.id.clone());
            continue;
        };
        match verify(&dir, &bytes) {
            Ok(r) if r.settings == settings_digest(exp, s, &mut files)? => {
                report.intact.push(s.id.clone())
            }
            Ok(_) => report.stale.push(s.id.clone()),
            Err(why) => report.corrupt.push((s.id.clone(), why)),
        }
    }
    if let Ok(entries) = std::fs::read_dir(out.join(".partial")) {
        report.partial = entries
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        report.partial.sort();
    }
    write_manifest(out, &all)?;
    Ok(report)
}

/// The record of the stimulus in `dir` (`record`, the bytes of stimulus.json) when its files
/// hash to it, else why not.
pub(super) fn verify(dir: &Path, record: &[u8]) -> std::result::Result<StimulusRecord, String> {
    let r: StimulusRecord = serde_json::from_slice(record).map_err(|e| format!("{RECORD}: {e}"))?;
    let mut hash = Sha256::new();
    let frames = dir.join(&r.frames_dir);
    for f in 0..r.frames {
        let path = frames.join(format!("frame_{f:05}.png"));
        let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        hash.update(&bytes);
    }
    let sheet = dir.join(&r.contact_sheet);
    hash.update(std::fs::read(&sheet).map_err(|e| format!("{}: {e}", sheet.display()))?);
    let got = format!("{:x}", hash.finalize());
    if got == r.sha256 {
        Ok(r)
    } else {
        Err(format!("files hash to {got}, the record says {}", r.sha256))
    }
}
