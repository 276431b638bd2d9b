//! Correspondence files: marker name → vertex index of one mesh (the one manual step of the
//! method, thesis §8.3).

use super::{toml_error, MarkerSet};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Which mesh vertex each marker sits on, for one mesh and one marker set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Correspondence {
    /// The mesh file this was made for (informational).
    #[serde(default)]
    pub mesh: String,
    /// glTF node whose mesh the indices refer to, when not the default (largest) one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh_node: Option<String>,
    /// Name of the marker set the names belong to (informational).
    #[serde(default)]
    pub markerset: String,
    /// A point on the jaw's hinge line, mesh units (`retarget::jaw`), where the placement from
    /// the markers does not fit this head's jaw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jaw_hinge: Option<[f64; 3]>,
    /// Vertices of the mesh the indices refer to, where the file records it (a proposal does:
    /// a mesh with another count, or subdivided to another level, is refused by name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vertex_count: Option<usize>,
    /// Marker name → vertex index into the mesh.
    pub vertices: BTreeMap<String, u32>,
}

impl Correspondence {
    /// Reads a correspondence TOML file; indices are checked later by [`Correspondence::validate`].
    pub fn load(path: &Path) -> Result<Correspondence> {
        Correspondence::from_toml(&crate::io::read_text(path)?, path)
    }

    /// Parses correspondence TOML text; `path` only names the source in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Correspondence> {
        let c: Correspondence = toml::from_str(text).map_err(|e| toml_error(path, text, &e))?;
        if c.jaw_hinge
            .is_some_and(|h| !h.iter().all(|x| x.is_finite()))
        {
            return Err(Error::format(
                path,
                "jaw_hinge",
                "must be three finite numbers (a point on the hinge line, mesh units)",
            ));
        }
        Ok(c)
    }

    /// The correspondence as TOML text, as [`Correspondence::load`] reads it.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self)
            .map_err(|e| Error::invalid("correspondence", format!("cannot write as TOML: {e}")))
    }

    /// Checks every index is a vertex of a mesh with `vertex_count` vertices and, given a
    /// marker set, that every name is one of its markers.
    pub fn validate(
        &self,
        path: &Path,
        vertex_count: usize,
        set: Option<&MarkerSet>,
    ) -> Result<()> {
        if let Some(n) = self.vertex_count.filter(|&n| n != vertex_count) {
            return Err(Error::format(
                path,
                "vertex_count",
                format!(
                    "made for a mesh of {n} vertices; this one has {vertex_count} (another mesh, \
                     or another --subdivide-to than the one it was proposed with)"
                ),
            ));
        }
        for (name, &v) in &self.vertices {
            if v as usize >= vertex_count {
                return Err(Error::format(
                    path,
                    format!("vertices.{name}"),
                    format!(
                        "vertex {v} out of range: the mesh has {vertex_count} vertices (a \
                         correspondence made on the mesh subdivided needs the same \
                         --subdivide-to)"
                    ),
                ));
            }
            if let Some(set) = set {
                if set.get(name).is_none() {
                    return Err(Error::format(
                        path,
                        format!("vertices.{name}"),
                        format!("'{name}' is not a marker of set '{}'", set.name),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The marker set to read this correspondence with: the one `named` (a preset or a TOML
    /// file), else the one the file names, else animface41.
    pub fn markerset_to_use<'a>(&'a self, named: Option<&'a str>) -> &'a str {
        match named {
            Some(s) => s,
            None if !self.markerset.is_empty() => &self.markerset,
            None => "animface41",
        }
    }

    /// Refuses a marker on a vertex no triangle uses: it is not on the surface, so a marker
    /// there would drive nothing. (On a bare point set, with no triangles, every point is.)
    pub fn check_on_surface(&self, path: &Path, mesh: &crate::mesh::Mesh) -> Result<()> {
        let mut used = vec![mesh.triangles.is_empty(); mesh.vertex_count()];
        for &v in mesh.triangles.iter().flatten() {
            used[v as usize] = true;
        }
        match self
            .vertices
            .iter()
            .find(|(_, &v)| !used.get(v as usize).copied().unwrap_or(true))
        {
            Some((n, v)) => Err(Error::format(
                path,
                format!("vertices.{n}"),
                format!("vertex {v} is a corner of no triangle of the mesh"),
            )),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jaw_hinge_must_be_finite() {
        let p = Path::new("c.toml");
        let ok = Correspondence::from_toml("jaw_hinge = [0.0, -0.2, -0.1]\n[vertices]\n", p);
        assert_eq!(ok.unwrap().jaw_hinge, Some([0.0, -0.2, -0.1]));
        let bad = Correspondence::from_toml("jaw_hinge = [0.0, nan, 1.0]\n[vertices]\n", p);
        let e = bad.unwrap_err().to_string();
        assert!(e.contains("c.toml") && e.contains("jaw_hinge"), "{e}");
    }

    #[test]
    fn validates_indices_and_names() {
        let p = Path::new("c.toml");
        let c = Correspondence::from_toml("mesh='m.glb'\n[vertices]\nChin = 5\nNoseTop = 12\n", p)
            .unwrap();
        let set = MarkerSet::preset("animface41").unwrap();
        c.validate(p, 13, Some(&set)).unwrap();
        let e = c.validate(p, 12, Some(&set)).unwrap_err().to_string();
        assert!(
            e.contains("vertices.NoseTop") && e.contains("out of range"),
            "{e}"
        );
        let bad = Correspondence::from_toml("[vertices]\nElbow = 1\n", p).unwrap();
        assert!(bad
            .validate(p, 10, Some(&set))
            .unwrap_err()
            .to_string()
            .contains("Elbow"));
        assert!(Correspondence::from_toml("[vertices]\nChin = -1\n", p).is_err());
        let back = Correspondence::from_toml(&c.to_toml().unwrap(), p).unwrap();
        assert_eq!(back, c);
        // A recorded vertex count is checked, by field.
        let counted =
            Correspondence::from_toml("vertex_count = 20\n[vertices]\nChin = 5\n", p).unwrap();
        counted.validate(p, 20, Some(&set)).unwrap();
        let e = counted.validate(p, 13, Some(&set)).unwrap_err().to_string();
        assert!(e.contains("vertex_count") && e.contains("20"), "{e}");
    }

    #[test]
    fn a_marker_on_a_vertex_no_triangle_uses_is_refused() {
        let p = Path::new("c.toml");
        let mesh = crate::mesh::Mesh {
            name: "m".into(),
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [5.0; 3]],
            normals: None,
            uvs: None,
            triangles: vec![[0, 1, 2]],
            morph_targets: Vec::new(),
        };
        let on = Correspondence::from_toml("[vertices]\nChin = 2\n", p).unwrap();
        on.check_on_surface(p, &mesh).unwrap();
        let off = Correspondence::from_toml("[vertices]\nChin = 3\n", p).unwrap();
        let e = off.check_on_surface(p, &mesh).unwrap_err().to_string();
        assert!(
            e.contains("vertices.Chin") && e.contains("no triangle"),
            "{e}"
        );
    }
}
