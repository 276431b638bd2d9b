//! `markerskin inspect FILE [--json]` and `markerskin inspect --gpu`.

use crate::mesh::{load_mesh, topology::Topology};
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct InspectArgs {
    /// A take (.c3d, .trc, .csv) or a mesh (.glb, .gltf, .obj).
    file: Option<PathBuf>,
    /// Print JSON instead of text: one object per line, the adapters' (--gpu) then the file's
    /// (with the vertex --nearest finds as its `nearest`).
    #[arg(long)]
    json: bool,
    /// For glTF: the node whose mesh to describe (default: the mesh with most vertices).
    #[arg(long)]
    mesh_node: Option<String>,
    /// List the GPU adapters wgpu can see and their limits.
    #[arg(long)]
    gpu: bool,
    /// Draw the file: a take's markers at --frame, or the mesh (with --correspondence labels).
    #[arg(long, value_name = "OUT.png")]
    picture: Option<PathBuf>,
    /// Marker → vertex file to label on the mesh picture.
    #[arg(long)]
    correspondence: Option<PathBuf>,
    /// Marker set (preset name or TOML) used to colour markers by region.
    #[arg(long, default_value = "animface41")]
    markerset: String,
    /// Frame of a take to draw.
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// Picture axis pointing out of the face towards the viewer (+x, -x, +y, -y, +z, -z).
    #[arg(long, default_value = "+z", allow_hyphen_values = true)]
    forward: String,
    /// Picture up axis.
    #[arg(long, default_value = "+y", allow_hyphen_values = true)]
    up: String,
    /// Draw only the part of a mesh inside this world-space box: x0,x1,y0,y1,z0,z1.
    #[arg(long, value_name = "X0,X1,Y0,Y1,Z0,Z1", allow_hyphen_values = true)]
    window: Option<String>,
    /// Picture size in pixels (16…8192).
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u32).range(16..=8192))]
    size: u32,
    /// Draw a mesh with a grid of vertex indices to read landmarks from (with --window to zoom).
    #[arg(long, value_name = "OUT.png")]
    grid_picture: Option<PathBuf>,
    /// Grid spacing of --grid-picture in pixels (16…1024: closer, the labels overlap).
    #[arg(long, default_value_t = 40, value_parser = clap::value_parser!(u32).range(16..=1024))]
    grid_step: u32,
    /// Keep exact 0 0 0 samples of a TRC or CSV take as positions (by default they are missing).
    #[arg(long)]
    keep_zeros: bool,
    /// Print the mesh vertex nearest to this point.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    nearest: Option<String>,
}

fn numbers(text: &str, n: usize, flag: &str) -> Result<Vec<f32>> {
    let v: Vec<f32> = text
        .split(',')
        .map(|s| s.trim().parse::<f32>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("{flag} '{text}'"))?;
    if v.len() != n || !v.iter().all(|x| x.is_finite()) {
        bail!("{flag} needs {n} comma-separated finite numbers, got '{text}'");
    }
    Ok(v)
}

/// The mesh of `file`, cropped to --window when given.
fn windowed_mesh(args: &InspectArgs, file: &std::path::Path) -> Result<crate::mesh::Mesh> {
    let mut mesh = load_mesh(file, args.mesh_node.as_deref())?;
    if let Some(w) = &args.window {
        let v = numbers(w, 6, "--window")?;
        mesh = crate::picture::crop(
            &mesh,
            glam::Vec3::new(v[0], v[2], v[4]),
            glam::Vec3::new(v[1], v[3], v[5]),
        );
        if mesh.triangles.is_empty() {
            bail!("{}: no triangle lies inside --window {w}", file.display());
        }
    }
    Ok(mesh)
}

fn view(args: &InspectArgs) -> Result<crate::picture::View> {
    let view = crate::picture::View {
        forward: axis(&args.forward)?,
        up: axis(&args.up)?,
    };
    if view.forward.cross(view.up).length() < 0.5 {
        bail!("--forward and --up must be different axes");
    }
    Ok(view)
}

/// The vertex nearest to --nearest X,Y,Z.
fn nearest(file: &std::path::Path, node: Option<&str>, text: &str) -> Result<serde_json::Value> {
    let p = glam::Vec3::from_slice(&numbers(text, 3, "--nearest")?);
    let mesh = load_mesh(file, node)?;
    let (v, d) = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(i, q)| (i, glam::Vec3::from(*q).distance(p)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or_else(|| anyhow::anyhow!("{}: the mesh has no vertices", file.display()))?;
    Ok(json!({
        "kind": "nearest vertex",
        "point": p.to_array(),
        "vertex": v,
        "position": mesh.positions[v],
        "distance": d,
    }))
}

fn axis(text: &str) -> Result<glam::Vec3> {
    Ok(match text.trim() {
        "+x" | "x" => glam::Vec3::X,
        "-x" => -glam::Vec3::X,
        "+y" | "y" => glam::Vec3::Y,
        "-y" => -glam::Vec3::Y,
        "+z" | "z" => glam::Vec3::Z,
        "-z" => -glam::Vec3::Z,
        other => bail!("axis '{other}' is not one of +x -x +y -y +z -z"),
    })
}

fn draw(args: &InspectArgs, file: &std::path::Path, out: &std::path::Path) -> Result<()> {
    let view = view(args)?;
    let set = crate::markerset::MarkerSet::resolve(&args.markerset)?;
    let canvas = match crate::mocap::extension(file).as_str() {
        "c3d" | "trc" | "csv" => {
            let take = super::read_take(file, args.keep_zeros)?;
            if args.frame >= take.frames() {
                bail!(
                    "{}: --frame {} but the take has {} frames",
                    file.display(),
                    args.frame,
                    take.frames()
                );
            }
            crate::picture::draw_take_frame(&take, args.frame, Some(&set), view, args.size)
        }
        _ => {
            let mesh = windowed_mesh(args, file)?;
            match &args.correspondence {
                Some(c) => {
                    let corr = crate::markerset::Correspondence::load(c)?;
                    corr.validate(c, mesh.vertex_count(), Some(&set))?;
                    crate::picture::draw_correspondence(&mesh, &corr, Some(&set), view, args.size)
                }
                None => {
                    crate::picture::MeshPicture::render(&mesh, view, args.size, args.size).canvas
                }
            }
        }
    };
    canvas.save_png(out)?;
    Ok(())
}

pub fn run(args: InspectArgs) -> Result<()> {
    super::outputs_ready(&[
        ("--picture", args.picture.as_deref(), "png"),
        ("--grid-picture", args.grid_picture.as_deref(), "png"),
    ])?;
    let mut reports = Vec::new();
    if args.gpu {
        let adapters = crate::gpu::list_adapters();
        if adapters.is_empty() && crate::gpu::gpu_required() {
            bail!("no GPU adapter found and {}=1", crate::gpu::REQUIRE_GPU_ENV);
        }
        reports.push(json!({ "kind": "gpu", "adapters": adapters }));
    }
    if let Some(file) = &args.file {
        let mut report = describe(file, args.mesh_node.as_deref(), args.keep_zeros)?;
        let near = match &args.nearest {
            Some(p) => Some(nearest(file, args.mesh_node.as_deref(), p)?),
            None => None,
        };
        if let Some(out) = &args.picture {
            draw(&args, file, out)?;
            eprintln!("picture: {}", out.display());
        }
        if let Some(out) = &args.grid_picture {
            let mesh = windowed_mesh(&args, file)?;
            crate::picture::draw_vertex_grid(&mesh, view(&args)?, args.size, args.grid_step)
                .save_png(out)?;
            eprintln!("grid picture: {}", out.display());
        }
        match near {
            // JSON: one object for the file, the vertex found inside it.
            Some(n) if args.json => report["nearest"] = n,
            Some(n) => {
                reports.push(report);
                report = n;
            }
            None => {}
        }
        reports.push(report);
    } else if !args.gpu {
        bail!("inspect needs a FILE (or --gpu)");
    }
    for r in &reports {
        if args.json {
            println!("{}", serde_json::to_string(r)?);
        } else {
            print_text(r);
        }
    }
    Ok(())
}

fn describe(
    file: &std::path::Path,
    mesh_node: Option<&str>,
    keep_zeros: bool,
) -> Result<serde_json::Value> {
    let ext = crate::mocap::extension(file);
    Ok(match ext.as_str() {
        "c3d" | "trc" | "csv" => {
            let take =
                crate::mocap::read_take_with(file, &crate::mocap::ReadOptions { keep_zeros })?;
            json!({
                "kind": "take",
                "file": file.display().to_string(),
                "markers": take.markers(),
                "frames": take.frames(),
                "rate_hz": take.rate_hz,
                "duration_s": take.duration_s(),
                "units": take.source_units.symbol(),
                "missing_fraction": take.missing_fraction(),
                "labels": take.labels,
                "warnings": take.warnings,
            })
        }
        _ => {
            let mesh = load_mesh(file, mesh_node)?;
            let topology = Topology::new(&mesh);
            let (lo, hi) = mesh.bounds();
            json!({
                "kind": "mesh",
                "file": file.display().to_string(),
                "name": mesh.name,
                "vertices": mesh.vertex_count(),
                "triangles": mesh.triangle_count(),
                "has_uv": mesh.uvs.is_some(),
                "has_normals": mesh.normals.is_some(),
                "boundary_loops": topology.boundary_loops().iter().map(|l| l.len()).collect::<Vec<_>>(),
                "morph_targets": mesh.morph_targets.len(),
                "bounds_min": lo,
                "bounds_max": hi,
            })
        }
    })
}

fn print_text(report: &serde_json::Value) {
    let Some(map) = report.as_object() else {
        return;
    };
    for (key, value) in map {
        let text = match value {
            serde_json::Value::String(s) => s.clone(),
            serde_json::Value::Array(items) if items.iter().all(|i| i.is_string()) => items
                .iter()
                .filter_map(|i| i.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            serde_json::Value::Array(items) if items.iter().any(|i| i.is_object()) => {
                items.iter().map(|i| format!("\n  {i}")).collect::<String>()
            }
            other => other.to_string(),
        };
        println!("{key}: {text}");
    }
}
