//! The C3D parameter section: a chain of group and parameter records, each pointing to the next
//! by a relative offset. Every record is checked against that offset, so a writer that left a byte
//! out (BTK's mocap36.c3d lacks the POINT:LABELS description length) is caught at the record
//! where the chain stops lining up instead of being read as garbage.

use crate::error::{Error, Result};
use std::path::Path;

/// Byte order and float format of a file, from byte 4 of the parameter section header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Processor {
    Intel,
    /// Little-endian integers, VAX F-floats.
    Dec,
    /// SGI/MIPS: big-endian integers and IEEE floats.
    Mips,
}

impl Processor {
    pub fn from_code(code: u8) -> Option<Processor> {
        match code {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Mips),
            _ => None,
        }
    }
    /// Callers pass exactly two bytes.
    pub fn u16(self, b: &[u8]) -> u16 {
        match self {
            Processor::Mips => u16::from_be_bytes([b[0], b[1]]),
            _ => u16::from_le_bytes([b[0], b[1]]),
        }
    }
    pub fn i16(self, b: &[u8]) -> i16 {
        self.u16(b) as i16
    }
    /// Callers pass exactly four bytes.
    pub fn f32(self, b: &[u8]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            Processor::Mips => f32::from_be_bytes([b[0], b[1], b[2], b[3]]),
            Processor::Dec => {
                // A VAX F-float is IEEE-like once its 16-bit words are swapped, with an exponent
                // bias of 129 instead of 127, hence the division by 4. Exponent 0 is zero.
                if b[1] & 0x7f == 0 && b[0] & 0x80 == 0 {
                    return 0.0;
                }
                f32::from_le_bytes([b[2], b[3], b[0], b[1]]) / 4.0
            }
        }
    }
}

/// Element type of a parameter's data.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Char,
    Byte,
    Int,
    Float,
}

impl Kind {
    fn from_code(code: i8) -> Option<Kind> {
        match code {
            -1 => Some(Kind::Char),
            1 => Some(Kind::Byte),
            2 => Some(Kind::Int),
            4 => Some(Kind::Float),
            _ => None,
        }
    }
    fn size(self) -> usize {
        match self {
            Kind::Char | Kind::Byte => 1,
            Kind::Int => 2,
            Kind::Float => 4,
        }
    }
}

pub struct Parameter {
    pub group: String,
    pub name: String,
    pub kind: Kind,
    pub dims: Vec<usize>,
    pub data: Vec<u8>,
}

pub struct Parameters {
    pub processor: Processor,
    pub list: Vec<Parameter>,
}

impl Parameters {
    pub fn get(&self, group: &str, name: &str) -> Option<&Parameter> {
        self.list
            .iter()
            .find(|p| p.group == group && p.name == name)
    }
    /// First element of a numeric parameter as f64, whatever its stored type. Integers are
    /// read unsigned when `unsigned` (counts such as FRAMES go past 32767 that way).
    pub fn number(&self, group: &str, name: &str, unsigned: bool) -> Option<f64> {
        let p = self.get(group, name)?;
        let size = p.kind.size();
        let first = p.data.get(..size)?;
        Some(match p.kind {
            Kind::Char => return None,
            Kind::Byte => f64::from(first[0]),
            Kind::Int if unsigned => f64::from(self.processor.u16(first)),
            Kind::Int => f64::from(self.processor.i16(first)),
            Kind::Float => f64::from(self.processor.f32(first)),
        })
    }
    /// Every element of a float parameter.
    pub fn floats(&self, group: &str, name: &str) -> Option<Vec<f64>> {
        let p = self.get(group, name)?;
        if p.kind != Kind::Float {
            return None;
        }
        Some(
            p.data
                .chunks_exact(4)
                .map(|b| f64::from(self.processor.f32(b)))
                .collect(),
        )
    }
    /// A character parameter as its strings, split along the first dimension, trimmed of
    /// blanks and NULs.
    pub fn strings(&self, group: &str, name: &str) -> Option<Vec<String>> {
        let p = self.get(group, name)?;
        if p.kind != Kind::Char {
            return None;
        }
        let width = p.dims.first().copied().unwrap_or(p.data.len());
        if width == 0 {
            return Some(Vec::new());
        }
        let trim = |s: &[u8]| {
            String::from_utf8_lossy(s)
                .trim_matches(|c: char| c == ' ' || c == '\0')
                .to_string()
        };
        Some(p.data.chunks(width).map(trim).collect())
    }
}

/// Parses the parameter section that starts at `start` (a byte offset) in `bytes`.
pub fn parse(bytes: &[u8], start: usize, path: &Path) -> Result<Parameters> {
    let header = bytes.get(start..start + 4).ok_or_else(|| {
        Error::format(
            path,
            format!("byte {start}"),
            "file ends before the parameter section",
        )
    })?;
    let processor = Processor::from_code(header[3]).ok_or_else(|| {
        Error::format(
            path,
            format!("byte {}", start + 3),
            format!(
                "processor type {} is not 84 (Intel), 85 (DEC) or 86 (SGI/MIPS)",
                header[3]
            ),
        )
    })?;
    let mut groups: Vec<(u8, String)> = Vec::new();
    let mut raw: Vec<(u8, Parameter)> = Vec::new();
    let mut at = start + 4;
    loop {
        let Some(&[name_len, id]) = bytes.get(at..at + 2) else {
            return Err(Error::format(
                path,
                format!("byte {at}"),
                "parameter section runs past the end of the file",
            ));
        };
        if name_len == 0 {
            break; // an empty name ends the chain, as does a zero offset
        }
        // Groups usually precede their parameters, so errors can name both.
        let owner = groups
            .iter()
            .find(|(g, _)| *g == id)
            .map(|(_, n)| n.as_str());
        let record = read_record(bytes, at, processor, owner, path)?;
        let (name, next) = (record.name.clone(), record.next);
        let id_signed = id as i8;
        if id_signed < 0 {
            if groups.iter().any(|(g, _)| *g == id_signed.unsigned_abs()) {
                return Err(Error::format(
                    path,
                    name,
                    format!("group id {} appears twice", -id_signed),
                ));
            }
            groups.push((id_signed.unsigned_abs(), name));
        } else if id_signed > 0 {
            raw.push((id, record.parameter));
        } else {
            return Err(Error::format(
                path,
                format!("{name} (byte {at})"),
                "group id is 0",
            ));
        }
        match next {
            None => break,
            Some(n) => at = n,
        }
    }
    let mut list = Vec::with_capacity(raw.len());
    for (id, mut p) in raw {
        // Parameters of a group that has no record are unreachable by name: drop them.
        if let Some((_, g)) = groups.iter().find(|(g, _)| *g == id) {
            p.group = g.clone();
            list.push(p);
        }
    }
    Ok(Parameters { processor, list })
}

struct Record {
    name: String,
    /// Byte offset of the next record, `None` for the last.
    next: Option<usize>,
    parameter: Parameter,
}

/// Reads one group or parameter record at `at`, checking that it fits within its own
/// next-record offset.
fn read_record(
    bytes: &[u8],
    at: usize,
    proc: Processor,
    owner: Option<&str>,
    path: &Path,
) -> Result<Record> {
    let past_end = |what: &str| {
        Error::format(
            path,
            format!("byte {at}"),
            format!("{what} runs past the end of the file"),
        )
    };
    let name_len = usize::from((bytes[at] as i8).unsigned_abs()); // negative length = locked
    let is_group = (bytes[at + 1] as i8) < 0;
    let name_bytes = bytes
        .get(at + 2..at + 2 + name_len)
        .ok_or_else(|| past_end("parameter name"))?;
    // Qualisys writes names with blanks ("Uncropped Measurement Length"), so blanks pass.
    if !name_bytes
        .iter()
        .all(|b| b.is_ascii_graphic() || *b == b' ')
    {
        return Err(Error::format(
            path,
            format!("byte {at}"),
            format!(
                "parameter name {:?} is not printable ASCII",
                String::from_utf8_lossy(name_bytes)
            ),
        ));
    }
    let name = String::from_utf8_lossy(name_bytes).into_owned();
    let offset_at = at + 2 + name_len;
    let offset = proc.i16(
        bytes
            .get(offset_at..offset_at + 2)
            .ok_or_else(|| past_end("parameter record"))?,
    );
    let full_name = match owner {
        Some(group) => format!("{group}:{name}"),
        None => name.clone(),
    };
    let field = |message: String| Error::format(path, full_name.clone(), message);
    if offset < 0 {
        return Err(field(format!("negative next-parameter offset {offset}")));
    }
    let mut pos = offset_at + 2;
    let mut byte = |n: usize| -> Result<&[u8]> {
        let s = bytes
            .get(pos..pos + n)
            .ok_or_else(|| field("parameter record runs past the end of the file".into()))?;
        pos += n;
        Ok(s)
    };
    let mut parameter = Parameter {
        group: String::new(),
        name: name.clone(),
        kind: Kind::Byte,
        dims: Vec::new(),
        data: Vec::new(),
    };
    if !is_group {
        let code = byte(1)?[0] as i8;
        parameter.kind = Kind::from_code(code)
            .ok_or_else(|| field(format!("data type {code} is not -1, 1, 2 or 4")))?;
        let ndims = usize::from(byte(1)?[0]);
        parameter.dims = byte(ndims)?.iter().map(|d| usize::from(*d)).collect();
        // At most 7 dims of at most 255 each: bounded by the file length through `byte`.
        let count = parameter
            .dims
            .iter()
            .try_fold(1usize, |a, d| a.checked_mul(*d));
        let size = count
            .and_then(|c| c.checked_mul(parameter.kind.size()))
            .ok_or_else(|| field("parameter dimensions overflow".into()))?;
        parameter.data = byte(size)?.to_vec();
    }
    let desc_len = usize::from(byte(1)?[0]);
    byte(desc_len)?;
    let used = pos - offset_at;
    if offset != 0 && used > offset as usize {
        let group = if is_group { "group" } else { "parameter" };
        return Err(field(format!(
            "{group} record runs past the next-parameter offset ({used} bytes parsed, offset says {offset})"
        )));
    }
    let next = (offset != 0).then(|| offset_at + offset as usize);
    Ok(Record {
        name,
        next,
        parameter,
    })
}
