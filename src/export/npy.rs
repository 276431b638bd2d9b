//! NumPy .npy (format 1.0) for float32 arrays, e.g. positions of shape [frames, vertices, 3].

use crate::error::Result;
use std::io::Write;
use std::path::Path;

/// Writes `data` (C order) with `shape` as a little-endian float32 .npy, atomically.
pub fn write_npy_f32(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_text}, }}");
    // Magic (6) + version (2) + length (2) + header + '\n' is padded to a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    crate::io::write_atomic_with(path, |w| {
        w.write_all(b"\x93NUMPY\x01\x00")?;
        w.write_all(&(header.len() as u16).to_le_bytes())?;
        w.write_all(header.as_bytes())?;
        w.write_all(bytemuck::cast_slice(data))
    })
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
}
