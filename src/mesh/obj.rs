//! Wavefront OBJ loader (`v`, `vt`, `vn`, `f`; other statements are ignored).
//!
//! Output vertex i is the i-th `v` line: vertices are never split or reordered, so
//! correspondences made against the OBJ stay valid. A vertex takes the UV and normal of the
//! first face corner that gives one; a UV seam (one `v` with different `vt`s in different faces)
//! therefore cannot be represented and the later UVs are dropped. `normals`/`uvs` are `Some`
//! only if every vertex got one.

use super::Mesh;
use crate::error::{Error, Result};
use std::path::Path;

/// Loads an OBJ file as a mesh in its own vertex order.
pub fn load_obj(path: &Path) -> Result<Mesh> {
    let bytes = crate::io::read(path)?;
    let text = String::from_utf8_lossy(&bytes);
    parse_obj(path, &text)
}

/// One face corner: (v, vt, vn) as written, with the line number for errors.
type Corner = (i64, Option<i64>, Option<i64>);

struct Face {
    line: usize,
    corners: Vec<Corner>,
    /// Counts of v/vt/vn defined before this face (negative indices are relative to them).
    seen: [usize; 3],
}

/// Parses OBJ text; `path` names the file in errors and gives the mesh its name when
/// there is no `o` line.
pub fn parse_obj(path: &Path, text: &str) -> Result<Mesh> {
    // A byte-order mark (Windows editors write one) is not part of the first line, whose
    // keyword it would otherwise hide.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut texcoords: Vec<[f32; 2]> = Vec::new();
    let mut normals_in: Vec<[f32; 3]> = Vec::new();
    let mut faces: Vec<Face> = Vec::new();
    let mut name: Option<String> = None;

    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let at = || format!("line {line}");
        let content = raw.split('#').next().unwrap_or("");
        let mut tok = content.split_whitespace();
        let Some(kind) = tok.next() else { continue };
        let mut floats = |min: usize, max: usize| -> Result<Vec<f32>> {
            let v: Vec<f32> = tok
                .by_ref()
                .take(max)
                .map(|t| {
                    t.parse::<f32>()
                        .map_err(|_| Error::format(path, at(), format!("'{t}' is not a number")))
                })
                .collect::<Result<_>>()?;
            if v.len() < min {
                return Err(Error::format(
                    path,
                    at(),
                    format!("'{kind}' needs at least {min} numbers"),
                ));
            }
            Ok(v)
        };
        match kind {
            "v" => {
                let v = floats(3, 3)?; // a trailing w or vertex colour is ignored
                if !v.iter().all(|x| x.is_finite()) {
                    // A NaN or infinite vertex would poison every frame it moves in.
                    return Err(Error::format(
                        path,
                        at(),
                        format!("vertex {} is not finite: {v:?}", positions.len() + 1),
                    ));
                }
                positions.push([v[0], v[1], v[2]]);
            }
            "vt" => {
                let v = floats(1, 2)?;
                texcoords.push([v[0], v.get(1).copied().unwrap_or(0.0)]);
            }
            "vn" => {
                let v = floats(3, 3)?;
                normals_in.push([v[0], v[1], v[2]]);
            }
            "f" => {
                let corners = tok
                    .map(|t| parse_corner(path, line, t))
                    .collect::<Result<Vec<_>>>()?;
                if corners.len() < 3 {
                    return Err(Error::format(
                        path,
                        at(),
                        format!("face has {} vertices, needs 3", corners.len()),
                    ));
                }
                faces.push(Face {
                    line,
                    corners,
                    seen: [positions.len(), texcoords.len(), normals_in.len()],
                });
            }
            "o" if name.is_none() => name = Some(tok.collect::<Vec<_>>().join(" ")),
            _ => {}
        }
    }
    if faces.is_empty() {
        return Err(Error::format(path, "file", "no faces"));
    }

    let nv = positions.len();
    let mut uv: Vec<Option<[f32; 2]>> = vec![None; nv];
    let mut nrm: Vec<Option<[f32; 3]>> = vec![None; nv];
    let mut triangles = Vec::with_capacity(faces.len());
    for face in &faces {
        let at = || format!("line {}", face.line);
        let mut ids = Vec::with_capacity(face.corners.len());
        for &(v, vt, vn) in &face.corners {
            let vi = resolve(v, face.seen[0], nv).ok_or_else(|| bad(path, at(), "v", v, nv))?;
            if let Some(t) = vt {
                let ti = resolve(t, face.seen[1], texcoords.len())
                    .ok_or_else(|| bad(path, at(), "vt", t, texcoords.len()))?;
                uv[vi].get_or_insert(texcoords[ti]);
            }
            if let Some(n) = vn {
                let ni = resolve(n, face.seen[2], normals_in.len())
                    .ok_or_else(|| bad(path, at(), "vn", n, normals_in.len()))?;
                nrm[vi].get_or_insert(normals_in[ni]);
            }
            ids.push(vi as u32);
        }
        for k in 1..ids.len() - 1 {
            triangles.push([ids[0], ids[k], ids[k + 1]]); // fan: fine for the convex polygons scans export
        }
    }
    let name = name
        .filter(|s| !s.is_empty())
        .or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .unwrap_or_default();
    // A vertex no face uses (a scan's stray point, the lips cut apart) has no corner to take a
    // UV or normal from: it takes a placeholder when every vertex a face uses has one, so one
    // stray point does not drop the whole mesh's UVs. Nothing draws or samples it.
    let mut used = vec![false; nv];
    for t in &triangles {
        for &i in t {
            used[i as usize] = true;
        }
    }
    let filled = |values: Vec<Option<[f32; 2]>>| -> Option<Vec<[f32; 2]>> {
        let complete = values.iter().zip(&used).all(|(v, &u)| v.is_some() || !u);
        complete.then(|| values.into_iter().map(|v| v.unwrap_or([0.0; 2])).collect())
    };
    let complete = nrm.iter().zip(&used).all(|(v, &u)| v.is_some() || !u);
    let normals = complete.then(|| {
        nrm.into_iter()
            .map(|v| v.unwrap_or([0.0, 0.0, 1.0]))
            .collect()
    });
    Ok(Mesh {
        name,
        positions,
        normals,
        uvs: filled(uv),
        triangles,
        morph_targets: Vec::new(),
    })
}

fn parse_corner(path: &Path, line: usize, t: &str) -> Result<Corner> {
    let num = |s: &str| -> Result<i64> {
        s.parse::<i64>().map_err(|_| {
            Error::format(
                path,
                format!("line {line}"),
                format!("bad face index '{t}'"),
            )
        })
    };
    let mut parts = t.split('/');
    let v = num(parts.next().unwrap_or(""))?;
    let opt = |s: Option<&str>| -> Result<Option<i64>> {
        match s {
            None | Some("") => Ok(None),
            Some(s) => num(s).map(Some),
        }
    };
    let vt = opt(parts.next())?;
    let vn = opt(parts.next())?;
    Ok((v, vt, vn))
}

/// 1-based or negative (relative to the `seen` elements defined so far) index to 0-based.
fn resolve(i: i64, seen: usize, total: usize) -> Option<usize> {
    let r = if i > 0 { i - 1 } else { seen as i64 + i };
    (i != 0 && r >= 0 && (r as usize) < total).then_some(r as usize)
}

fn bad(path: &Path, at: String, what: &str, i: i64, n: usize) -> Error {
    Error::format(
        path,
        at,
        format!("{what} index {i} out of range ({n} defined)"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<Mesh> {
        parse_obj(Path::new("test.obj"), s)
    }

    #[test]
    fn a_vertex_that_is_not_finite_is_an_error_naming_the_line() {
        for bad in ["nan", "inf", "-inf"] {
            let e = parse(&format!("v 0 0 0\nv 1 {bad} 0\nv 0 1 0\nf 1 2 3\n"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("test.obj") && e.contains("line 2"), "{e}");
            assert!(e.contains("vertex 2"), "{e}");
        }
    }

    #[test]
    fn a_vertex_no_face_uses_does_not_drop_the_uvs() {
        let m =
            parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 9 9 9\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
                .unwrap();
        assert_eq!(m.uvs.unwrap()[..3], [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
        // A vertex a face uses without a UV still leaves the mesh without them.
        let m =
            parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf 2 4 3\n").unwrap();
        assert!(m.uvs.is_none());
    }

    #[test]
    fn quad_fan_and_plain_indices() {
        let m = parse("o quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
        assert_eq!(m.name, "quad");
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert!(m.uvs.is_none() && m.normals.is_none());
    }

    #[test]
    fn negative_indices_and_full_corners() {
        let s = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\nf -3/-3/-1 -2/-2/-1 -1/-1/-1\n\
                 v 1 1 0 # comment\nvt 1 1\nf 2//1 4/4/1 3/3/1\n";
        let m = parse(s).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [1, 3, 2]]);
        assert_eq!(
            m.uvs.unwrap(),
            vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
        );
        assert_eq!(m.normals.unwrap(), vec![[0.0, 0.0, 1.0]; 4]);
    }

    #[test]
    fn vertex_order_kept_and_first_uv_wins() {
        // Vertex 1 is referenced with vt 1 then vt 4 (a seam): first wins, no split.
        let s = "v 5 5 5\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 9 9\n\
                 f 2/1 3/2 4/3\nf 1/2 2/4 4/3\n";
        let m = parse(s).unwrap();
        assert_eq!(m.positions[0], [5.0, 5.0, 5.0]);
        assert_eq!(m.uvs.unwrap()[1], [0.0, 0.0]);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 5") && e.contains("v index 4"), "{e}");
        let e = parse("v 0 0 0\nv 1 x 0\n").unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 4"), "{e}");
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/a 2 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 4"), "{e}");
        assert!(parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n").is_err());
        assert!(parse("v 0 0 0\n").is_err());
    }

    #[test]
    fn a_byte_order_mark_does_not_hide_the_first_vertex() {
        let m = parse("\u{feff}v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        assert_eq!(m.positions.len(), 3);
    }

    #[test]
    fn load_from_file() {
        let dir = std::env::temp_dir().join(format!("markerskin-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("tri.obj");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        let m = load_obj(&p).unwrap();
        assert_eq!(m.name, "tri");
        assert_eq!(m.triangle_count(), 1);
        assert!(load_obj(&dir.join("missing.obj")).is_err());
    }
}
