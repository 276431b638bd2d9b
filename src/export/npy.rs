//! NumPy .npy (format 1.0) for float32 arrays, e.g. positions of shape [frames, vertices, 3].

use crate::error::{Error, Result};
use crate::io::AtomicFile;
use std::io::Write;
use std::path::Path;

/// Writes `data` (C order) with `shape` as a little-endian float32 .npy, atomically.
pub fn write_npy_f32(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    let mut w = NpyWriter::create(path, shape)?;
    w.write(data)?;
    w.finish()
}

/// A float32 .npy written a slab at a time (frames of positions as they are deformed), so
/// arrays larger than memory stream to disk; it appears only once `finish` has every value.
pub struct NpyWriter {
    file: AtomicFile,
    expected: usize,
    written: usize,
}

impl NpyWriter {
    /// Starts the file at `path` for an array of `shape`, writing its header.
    pub fn create(path: &Path, shape: &[usize]) -> Result<NpyWriter> {
        let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        let shape_text = if dims.len() == 1 {
            format!("({},)", dims[0])
        } else {
            format!("({})", dims.join(", "))
        };
        let mut header =
            format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_text}, }}");
        // Magic (6) + version (2) + length (2) + header + '\n' is padded to a multiple of 64.
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut file = AtomicFile::create(path)?;
        let w = file.writer();
        let io = |e| Error::io(path, e);
        w.write_all(b"\x93NUMPY\x01\x00").map_err(io)?;
        w.write_all(&(header.len() as u16).to_le_bytes())
            .map_err(io)?;
        w.write_all(header.as_bytes()).map_err(io)?;
        Ok(NpyWriter {
            file,
            expected: shape.iter().product(),
            written: 0,
        })
    }

    /// Appends the next values in C order.
    pub fn write(&mut self, data: &[f32]) -> Result<()> {
        self.written += data.len();
        if self.written > self.expected {
            return Err(self.count_error());
        }
        let path = self.file.path().to_path_buf();
        self.file
            .writer()
            .write_all(bytemuck::cast_slice(data))
            .map_err(|e| Error::io(&path, e))
    }

    /// More or fewer values than the shape holds.
    fn count_error(&self) -> Error {
        Error::invalid(
            "npy",
            format!(
                "{}: {} values for a shape of {}",
                self.file.path().display(),
                self.written,
                self.expected
            ),
        )
    }

    /// Checks every value came and puts the file in place.
    pub fn finish(self) -> Result<()> {
        if self.written != self.expected {
            return Err(self.count_error());
        }
        self.file.commit()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn header_is_aligned_and_data_follows() {
        let path = std::env::temp_dir().join(format!("markerskin-{}.npy", std::process::id()));
        super::write_npy_f32(&path, &[2, 3, 3], &[1.5; 18]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).ok();
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        assert!(header.contains("'shape': (2, 3, 3)"), "{header}");
        assert_eq!(bytes.len(), 10 + len + 18 * 4);
        assert_eq!(&bytes[10 + len..10 + len + 4], &1.5f32.to_le_bytes());
    }

    #[test]
    fn a_streamed_array_appears_only_when_whole() {
        let dir = std::env::temp_dir().join(format!("markerskin-npy-{}", std::process::id()));
        let path = dir.join("p.npy");
        let mut w = super::NpyWriter::create(&path, &[3, 2]).unwrap();
        w.write(&[1.0; 4]).unwrap();
        assert!(!path.exists(), "not in place before finish");
        assert!(w.finish().is_err(), "two values short");
        assert!(!path.exists());
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            0,
            "no temp file left"
        );
        let mut w = super::NpyWriter::create(&path, &[3, 2]).unwrap();
        w.write(&[1.0; 4]).unwrap();
        w.write(&[2.0; 2]).unwrap();
        assert!(w.write(&[3.0]).is_err(), "past the shape");
        std::fs::remove_dir_all(&dir).ok();
    }
}
