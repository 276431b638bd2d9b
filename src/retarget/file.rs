//! RETARGET.json: a retarget saved and read back, and the digest of where it puts the markers
//! that a saved binding is checked against.

use super::Retarget;
use crate::error::{Error, Result};
use std::path::Path;

impl Retarget {
    /// SHA-256 of where the markers sit on the mesh (each one's name and rest position, and
    /// the jaw's hinge and virtual markers): what a binding is computed from, so that a saved
    /// binding is never applied with markers placed elsewhere (`Binding::check_retarget`).
    pub fn marker_layout_hash(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        for m in &self.markers {
            h.update(m.name.as_bytes());
            h.update([0]);
            for x in m.position {
                h.update(x.to_le_bytes());
            }
        }
        // The jaw is placed from the markers and the mesh; its JSON is its whole state.
        h.update(serde_json::to_vec(&self.jaw).unwrap_or_default());
        format!("{:x}", h.finalize())[..16].to_string()
    }

    /// Writes the retarget as pretty JSON (RETARGET.json), atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| Error::invalid("retarget", format!("cannot serialise: {e}")))?;
        crate::io::write_atomic(path, text.as_bytes())
    }

    /// Reads a retarget saved by [`Retarget::save`].
    pub fn load(path: &Path) -> Result<Retarget> {
        let text = crate::io::read_text(path)?;
        serde_json::from_str(&text).map_err(|e| {
            Error::format(
                path,
                format!("line {} column {}", e.line(), e.column()),
                e.to_string(),
            )
        })
    }
}
