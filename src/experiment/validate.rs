//! Checking an experiment before anything is rendered: names safe as folder names, spans,
//! conditions and render settings in range, every named file there, and no two stimuli of
//! one name. Each refusal names the spec file and the field.

use super::spec::Experiment;
use crate::bind::Method;
use crate::error::{Error, Result};
use std::path::Path;

impl Experiment {
    /// Checks names, spans, conditions, chain and render settings; an error names `file` and
    /// the field at fault.
    pub fn validate(&self, file: &Path) -> Result<()> {
        checked_name("name", &self.name, file)?;
        if self.meshes.is_empty() || self.takes.is_empty() {
            return Err(Error::format(
                file,
                "meshes/takes",
                "an experiment needs a mesh and a take",
            ));
        }
        for (i, m) in self.meshes.iter().enumerate() {
            checked_name(&format!("meshes[{i}].name"), &m.name, file)?;
            // A retarget holds one take's rest pose: it cannot serve several takes.
            if m.retarget.is_some() && self.takes.len() > 1 {
                return Err(Error::format(
                    file,
                    format!("meshes[{i}].retarget"),
                    format!(
                        "a saved retarget holds one take's rest pose; this experiment has {} takes",
                        self.takes.len()
                    ),
                ));
            }
            // A saved stage is used as it was made: `[chain]` settings it would ignore are
            // refused, as the command line refuses them beside `--retarget` / `--binding`.
            let ch = &self.chain;
            let ignored = [
                (
                    "kernel",
                    ch.kernel.is_some(),
                    "retarget",
                    m.retarget.is_some(),
                ),
                ("mode", ch.mode.is_some(), "retarget", m.retarget.is_some()),
                (
                    "scaling",
                    ch.scaling.is_some(),
                    "retarget",
                    m.retarget.is_some(),
                ),
                ("k", ch.k.is_some(), "binding", m.binding.is_some()),
            ];
            if let Some((knob, _, stage, _)) =
                ignored.iter().find(|(_, set, _, saved)| *set && *saved)
            {
                return Err(Error::format(
                    file,
                    format!("chain.{knob}"),
                    format!("meshes[{i}] names a saved {stage}, which chain.{knob} cannot change"),
                ));
            }
        }
        for (i, t) in self.takes.iter().enumerate() {
            checked_name(&format!("takes[{i}].name"), &t.name, file)?;
            if let Some([a, b]) = t.seconds {
                if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b) {
                    return Err(Error::format(
                        file,
                        format!("takes[{i}].seconds"),
                        format!("[{a}, {b}] is not a span of time"),
                    ));
                }
            }
        }
        let c = &self.conditions;
        for (i, m) in c.method.iter().enumerate() {
            if Method::parse(m).is_none() {
                return Err(Error::format(
                    file,
                    format!("conditions.method[{i}]"),
                    format!("unknown method '{m}'"),
                ));
            }
        }
        if let Some(a) = c.amplify.iter().find(|a| !(a.is_finite() && **a >= 0.0)) {
            return Err(Error::format(
                file,
                "conditions.amplify",
                format!("{a} is not a non-negative number"),
            ));
        }
        if let Some(m) = c
            .morph
            .iter()
            .find(|m| crate::mesh::morph::MorphParams::preset(m).is_none())
        {
            return Err(Error::format(
                file,
                "conditions.morph",
                format!(
                    "unknown morph preset '{m}' (the presets: {})",
                    crate::mesh::morph::MorphParams::PRESETS.join(", ")
                ),
            ));
        }
        for (field, empty) in [
            ("method", c.method.is_empty()),
            ("amplify", c.amplify.is_empty()),
            ("wrinkles", c.wrinkles.is_empty()),
            ("head_motion", c.head_motion.is_empty()),
            ("morph", c.morph.is_empty()),
        ] {
            if empty {
                return Err(Error::format(
                    file,
                    format!("conditions.{field}"),
                    "an empty list makes no stimuli",
                ));
            }
        }
        if self.chain.k == Some(0) {
            return Err(Error::format(
                file,
                "chain.k",
                "at least one influence per vertex",
            ));
        }
        let r = &self.render;
        if r.width == 0 || r.height == 0 || r.width > 8192 || r.height > 8192 {
            return Err(Error::format(
                file,
                "render",
                format!("{}×{} is outside 1…8192", r.width, r.height),
            ));
        }
        if !(r.fps.is_finite() && r.fps > 0.0) {
            return Err(Error::format(
                file,
                "render.fps",
                format!("{} is not a frame rate", r.fps),
            ));
        }
        if !(16..=8192).contains(&r.wrinkle_resolution) {
            return Err(Error::format(
                file,
                "render.wrinkle_resolution",
                format!("{} is outside 16…8192", r.wrinkle_resolution),
            ));
        }
        self.check_unique_stimuli(file)
    }

    /// Every file the entries name is there, said by field before anything is rendered
    /// (`Experiment::load` checks it; `validate` alone reads no file, for a spec built or
    /// parsed in memory).
    pub fn check_files(&self, file: &Path) -> Result<()> {
        let mut named: Vec<(String, &Path)> = Vec::new();
        for (i, m) in self.meshes.iter().enumerate() {
            named.push((format!("meshes[{i}].mesh"), &m.mesh));
            named.push((format!("meshes[{i}].correspondence"), &m.correspondence));
            if let Some(p) = &m.retarget {
                named.push((format!("meshes[{i}].retarget"), p));
            }
            if let Some(p) = &m.binding {
                named.push((format!("meshes[{i}].binding"), p));
            }
        }
        for (i, t) in self.takes.iter().enumerate() {
            named.push((format!("takes[{i}].take"), &t.take));
        }
        if let Some((field, p)) = named.into_iter().find(|(_, p)| !p.is_file()) {
            return Err(Error::format(
                file,
                field,
                format!("{}: no such file", p.display()),
            ));
        }
        // A span past its take's end would fail each of its stimuli after the batch began.
        for (i, t) in self.takes.iter().enumerate() {
            let Some([_, end]) = t.seconds else { continue };
            let take = crate::mocap::read_take(&t.take)?;
            let length = take.frames() as f64 / take.rate_hz;
            if end > length + 0.5 / take.rate_hz {
                return Err(Error::format(
                    file,
                    format!("takes[{i}].seconds"),
                    format!(
                        "the span ends at {end} s, take '{}' at {length:.3} s",
                        t.name
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Two stimuli of one name would be rendered into one folder, the second over the first
    /// (two meshes or takes of one name, a condition listed twice, amplifications the name's
    /// two decimals cannot tell apart): refused, naming the first pair.
    fn check_unique_stimuli(&self, file: &Path) -> Result<()> {
        for (what, names) in [
            (
                "meshes",
                self.meshes.iter().map(|m| &m.name).collect::<Vec<_>>(),
            ),
            ("takes", self.takes.iter().map(|t| &t.name).collect()),
        ] {
            if let Some((i, j)) = first_repeat(&names) {
                return Err(Error::format(
                    file,
                    format!("{what}[{j}].name"),
                    format!("'{}' is also {what}[{i}]'s name", names[j]),
                ));
            }
        }
        let ids: Vec<String> = self.stimuli().into_iter().map(|s| s.id).collect();
        if let Some((_, j)) = first_repeat(&ids) {
            return Err(Error::format(
                file,
                "conditions",
                format!(
                    "two stimuli would both be '{}' (a value listed twice, or amplifications \
                     equal to two decimals): each needs a name of its own",
                    ids[j]
                ),
            ));
        }
        Ok(())
    }
}

/// A name safe as one path component: letters, digits, '-', '_' and '.'.
fn checked_name(kind: &str, name: &str, file: &Path) -> Result<()> {
    let ok = !name.is_empty()
        && name != "."
        && name != ".."
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
    if ok {
        Ok(())
    } else {
        Err(Error::format(
            file,
            kind,
            format!("name '{name}' must be letters, digits, '-', '_' or '.'"),
        ))
    }
}

/// The first (i, j), i < j, with `items[i] == items[j]`.
fn first_repeat<T: PartialEq>(items: &[T]) -> Option<(usize, usize)> {
    (0..items.len()).find_map(|j| (0..j).find(|&i| items[i] == items[j]).map(|i| (i, j)))
}

#[cfg(test)]
mod tests {
    use super::Experiment;
    use std::path::Path;

    /// The repo's head and `take` (with `take_lines` in its entry), then `extra`.
    fn spec(take: &str, take_lines: &str, extra: &str) -> crate::error::Result<Experiment> {
        let root = env!("CARGO_MANIFEST_DIR");
        let text = format!(
            "name = \"x\"\n[[meshes]]\nname = \"lee\"\nmesh = \"{root}/assets/LeePerrySmith.glb\"\n\
             correspondence = \"{root}/assets/correspondences/LeePerrySmith.toml\"\n\
             [[takes]]\nname = \"nose\"\ntake = \"{root}/assets/takes/{take}\"\n{take_lines}\n{extra}"
        );
        Experiment::from_toml(&text, Path::new("x.toml"))
    }

    fn refused(take: &str, take_lines: &str, extra: &str) -> String {
        match spec(take, take_lines, extra) {
            Ok(_) => panic!("accepted: {take} {take_lines} {extra}"),
            Err(e) => e.to_string(),
        }
    }

    /// Mistakes found before anything renders, each by its field: two stimuli of one name, a
    /// file that is not there, a span of three numbers; the morph presets are conditions.
    #[test]
    fn a_spec_is_refused_by_field_before_rendering() {
        let nose = "NoseMoCap.trc";
        assert!(spec(nose, "", "").is_ok());
        let e = refused(nose, "", "[conditions]\namplify = [1.001, 1.004]\n");
        assert!(
            e.contains("x.toml: conditions") && e.contains("amp1.00"),
            "{e}"
        );
        let e = refused(nose, "", "[conditions]\nmethod = [\"gauss\", \"gauss\"]\n");
        assert!(e.contains("two stimuli"), "{e}");
        let e = spec("NoSuch.trc", "", "")
            .and_then(|x| x.check_files(Path::new("x.toml")))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("takes[0].take") && e.contains("NoSuch.trc"),
            "{e}"
        );
        let e = refused(nose, "seconds = [1.0, 2.0, 3.0]", "");
        assert!(
            e.contains("line 9") && e.contains("invalid length 3"),
            "{e}"
        );
        assert!(spec(nose, "", "[conditions]\nmorph = [\"none\", \"child\"]\n").is_ok());
        let e = refused(nose, "", "[conditions]\nmorph = [\"elf\"]\n");
        assert!(e.contains("conditions.morph") && e.contains("child"), "{e}");
        let e = refused(nose, "", "[render]\nwrinkle_resolution = 0\n");
        assert!(e.contains("render.wrinkle_resolution"), "{e}");
    }
}
