//! Atomic output: every file is written to a temporary sibling and renamed into place, so a
//! failed or killed run never leaves a half-written file.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The temporary files being written now, so a command stopped by a signal can take them
/// away (`remove_unfinished`): a killed process runs no destructor.
static UNFINISHED: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn unfinished() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while the list was held leaves it as it was: still a list of paths.
    UNFINISHED.lock().unwrap_or_else(|p| p.into_inner())
}

/// Removes every temporary file still being written, for a command that is about to exit on
/// a signal (the CLI's handler); the outputs they were for are not in place, so none is left
/// half-written and no temporary file stays behind.
pub fn remove_unfinished() {
    for tmp in unfinished().drain(..) {
        let _ = std::fs::remove_file(tmp);
    }
}

fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes `image` to `path` as PNG, atomically.
pub fn write_png(path: &Path, image: &image::DynamicImage) -> Result<()> {
    let mut bytes = Vec::new();
    image
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|e| Error::format(path, "png", e.to_string()))?;
    write_atomic(path, &bytes)
}

/// Writes `bytes` to `path` atomically (temp file + fsync + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Streams into a temporary file through `fill`, then renames it to `path`.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    let mut file = AtomicFile::create(path)?;
    fill(file.writer()).map_err(|e| Error::io(path, e))?;
    file.commit()
}

/// A file being written in pieces: a temporary sibling until `commit` renames it into place;
/// dropped uncommitted (an error, a panic), it is removed.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<std::io::BufWriter<std::fs::File>>,
    committed: bool,
}

impl AtomicFile {
    /// Opens the temporary sibling of `path` for writing, creating `path`'s folder if needed.
    pub fn create(path: &Path) -> Result<AtomicFile> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let tmp = temp_sibling(path);
        unfinished().push(tmp.clone());
        let file = std::fs::File::create(&tmp).map_err(|e| {
            unfinished().retain(|t| *t != tmp);
            Error::io(path, e)
        })?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            writer: Some(std::io::BufWriter::with_capacity(1 << 20, file)),
            committed: false,
        })
    }

    /// The final path, where `commit` puts the file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The buffered writer into the temporary file.
    pub fn writer(&mut self) -> &mut std::io::BufWriter<std::fs::File> {
        self.writer
            .as_mut()
            .expect("an AtomicFile is written until committed")
    }

    /// Flushes, syncs and renames the file into place.
    pub fn commit(mut self) -> Result<()> {
        let w = self.writer.take().expect("committed once");
        let result = (|| {
            let file = w.into_inner().map_err(|e| e.into_error())?;
            file.sync_all()?;
            std::fs::rename(&self.tmp, &self.path)
        })();
        self.committed = result.is_ok();
        if self.committed {
            unfinished().retain(|t| *t != self.tmp);
        }
        result.map_err(|e| Error::io(&self.path, e))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.committed {
            self.writer = None;
            let _ = std::fs::remove_file(&self.tmp);
            unfinished().retain(|t| *t != self.tmp);
        }
    }
}

/// Reads a whole file, naming it on failure.
pub fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Reads a whole text file; a byte that is not UTF-8 is an error naming its offset.
pub fn read_text(path: &Path) -> Result<String> {
    let text = String::from_utf8(read(path)?).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        Error::format(path, format!("byte {at}"), "not UTF-8 text")
    })?;
    // A byte-order mark (as Windows editors write one) says the text is UTF-8; it is not part
    // of the first line.
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_string(),
        None => text,
    })
}

/// The refusal of `path` by its extension, for a reader of `expected` formats: a folder, or a
/// name without an extension, said as such.
pub fn unknown_format(path: &Path, what: &str, expected: &str) -> Error {
    let message = if path.is_dir() {
        format!("a folder, not a {what} file ({expected})")
    } else {
        match path.extension().and_then(|e| e.to_str()) {
            Some(ext) => format!("unknown {what} format '.{ext}' ({expected})"),
            None => format!("no extension to tell the {what} format by ({expected})"),
        }
    };
    Error::format(path, "extension", message)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_nothing_behind() {
        let dir = std::env::temp_dir().join(format!("markerskin-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("out.bin");
        let r = write_atomic_with(&target, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("boom"))
        });
        assert!(r.is_err());
        assert!(!target.exists());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        write_atomic(&target, b"whole").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
