//! What a reader read past: damage counted per kind, reported once per kind with where it
//! was first seen, so a take with a thousand bad fields gives a few lines, not a thousand.

use std::collections::BTreeMap;
use std::path::Path;

#[derive(Default)]
pub struct Damage {
    /// Kind → (count, where first seen).
    kinds: BTreeMap<&'static str, (usize, String)>,
}

impl Damage {
    pub fn note(&mut self, kind: &'static str, at: impl FnOnce() -> String) {
        let e = self.kinds.entry(kind).or_insert_with(|| (0, at()));
        e.0 += 1;
    }

    /// One line per kind: "FILE: N KIND (first at WHERE)".
    pub fn lines(&self, path: &Path) -> Vec<String> {
        self.kinds
            .iter()
            .map(|(kind, (n, at))| format!("{}: {n} {kind} (first at {at})", path.display()))
            .collect()
    }
}

/// One sample from its three text fields (scaled to metres): empty fields are missing as the
/// format writes them; literal NaN (when `nan_is_damage`), unparseable and infinite fields are
/// missing and counted; an exact (0, 0, 0) is missing unless `keep_zeros`.
pub fn read_sample(
    fields: [&str; 3],
    scale: f64,
    keep_zeros: bool,
    nan_is_damage: bool,
    damage: &mut Damage,
    at: impl Fn(usize) -> String,
) -> [f64; 3] {
    let mut p = [f64::NAN; 3];
    for (k, field) in fields.iter().enumerate() {
        let field = field.trim();
        if field.is_empty() {
            continue;
        }
        if field.eq_ignore_ascii_case("nan") {
            if nan_is_damage {
                damage.note("literal NaN fields read as missing", || at(k));
            }
            continue;
        }
        match field.parse::<f64>() {
            Ok(v) if v.is_finite() => p[k] = v * scale,
            Ok(_) => damage.note("infinite values read as missing", || at(k)),
            Err(_) => damage.note("unparseable fields read as missing", || at(k)),
        }
    }
    if p == [0.0; 3] && !keep_zeros {
        damage.note(
            "samples written as 0 0 0 read as missing (--keep-zeros keeps them)",
            || at(0),
        );
        return [f64::NAN; 3];
    }
    p
}
