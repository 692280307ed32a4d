//! Surface mesh files: reading triangulated surfaces (STL, OBJ, PLY, VTK PolyData) into a
//! [`TriMesh`] in cm, and writing a grid surface back as STL or VTP for other tools.
//!
//! Readers are the well-kept crates of each format: `stl_io` (binary and ASCII STL), `tobj`
//! (OBJ), `ply-rs-bw` (PLY, ASCII and binary) and `vtkio` (legacy `.vtk` and XML `.vtp`,
//! inline or appended, raw or zlib/LZ4-compressed). Polygons with more than three vertices
//! are split into fans; STL's unshared vertices are merged by the reader where they coincide
//! exactly. The writers are a few lines each, by hand.

use crate::geometry::TriMesh;
use crate::grid::Grid;
use crate::vec3::V3;
use std::io::Write;
use std::path::Path;

/// The largest mesh file read (bytes).
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// A mesh file that cannot be read, with the reason in one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{why}")]
pub struct MeshFileError {
    /// What is wrong.
    pub why: String,
}

fn bad(why: impl std::fmt::Display) -> MeshFileError {
    MeshFileError {
        why: why.to_string().replace('\n', " "),
    }
}

/// The formats read, by file extension.
pub const EXTENSIONS: &[&str] = &["stl", "obj", "ply", "vtp", "vtk"];

/// Read a triangulated surface; coordinates are multiplied by `cm_per_unit`.
pub fn read_mesh(path: &Path, cm_per_unit: f64) -> Result<TriMesh, MeshFileError> {
    let meta = std::fs::metadata(path).map_err(bad)?;
    if !meta.is_file() {
        return Err(bad("not a file"));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(bad(format!(
            "{} bytes; at most {MAX_FILE_BYTES} (decimate the mesh)",
            meta.len()
        )));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if !EXTENSIONS.contains(&ext.as_str()) {
        return Err(bad(format!(
            "unknown extension '{ext}': the formats read are {}",
            EXTENSIONS.join(", ")
        )));
    }
    if ext == "vtp" || ext == "vtk" {
        check_vtk_counts(path, meta.len())?;
    }
    // The crates' readers may panic on a malformed file: that is an unreadable file too,
    // reported in one line (the panic's own message is not printed).
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let read = std::panic::catch_unwind(|| match ext.as_str() {
        "stl" => read_stl(path),
        "obj" => read_obj(path),
        "ply" => read_ply(path),
        _ => read_vtk(path),
    });
    std::panic::set_hook(hook);
    let read = read.unwrap_or_else(|_| {
        Err(bad(format!(
            "the {} reader failed on this file: it is malformed or truncated",
            ext.to_ascii_uppercase()
        )))
    });
    let mut mesh = merge_coincident(read?);
    for p in &mut mesh.vertices {
        for c in p.iter_mut() {
            *c *= cm_per_unit;
        }
    }
    if mesh.triangles.is_empty() {
        return Err(bad("no triangles in the file"));
    }
    Ok(mesh)
}

/// The counts a VTK file declares, checked before its reader allocates for them: at most
/// [`crate::geometry::mesh::MAX_TRIANGLES`] cells and three times as many points, and (legacy
/// files) no more numbers than the file has room for.
fn check_vtk_counts(path: &Path, bytes: u64) -> Result<(), MeshFileError> {
    use std::io::Read;
    let mut head = Vec::new();
    std::fs::File::open(path)
        .map_err(bad)?
        .take(1 << 20)
        .read_to_end(&mut head)
        .map_err(bad)?;
    let text = String::from_utf8_lossy(&head);
    let limit = crate::geometry::mesh::MAX_TRIANGLES as u64;
    let mut words = text.split_ascii_whitespace().peekable();
    while let Some(w) = words.next() {
        let n: Option<u64> = match w {
            "POINTS" | "POLYGONS" | "TRIANGLE_STRIPS" | "CELLS" | "POINT_DATA" | "CELL_DATA" => {
                words.peek().and_then(|n| n.parse().ok())
            }
            _ => {
                let attr = [
                    "NumberOfPoints=\"",
                    "NumberOfPolys=\"",
                    "NumberOfStrips=\"",
                    "NumberOfCells=\"",
                ];
                attr.iter()
                    .find_map(|a| w.strip_prefix(a))
                    .and_then(|v| v.trim_end_matches(['"', '>', '/']).parse().ok())
            }
        };
        if let Some(n) = n {
            let legacy = !w.contains('=');
            if n > 3 * limit || (legacy && n > bytes) {
                return Err(bad(format!(
                    "{w} {n}: more than the file can hold or than {limit} triangles need (a malformed file, or decimate the mesh)",
                    w = w.trim_end_matches(|c: char| c.is_ascii_digit() || c == '"')
                )));
            }
        }
    }
    Ok(())
}

/// Vertices with bitwise equal coordinates merged (OBJ groups and VTK pieces repeat the
/// vertices they share); each merged vertex keeps the point data of its first copy.
fn merge_coincident(mesh: TriMesh) -> TriMesh {
    let key = |p: &V3| p.map(|c| if c == 0.0 { 0u64 } else { c.to_bits() });
    let mut index: std::collections::HashMap<[u64; 3], usize> = Default::default();
    let mut map = Vec::with_capacity(mesh.vertices.len());
    let mut keep = Vec::new();
    for (v, p) in mesh.vertices.iter().enumerate() {
        let k = *index.entry(key(p)).or_insert_with(|| {
            keep.push(v);
            keep.len() - 1
        });
        map.push(k);
    }
    // Nothing to merge, or an index past the vertices (the checks name it as the file has it).
    let n = mesh.vertices.len();
    if keep.len() == n || mesh.triangles.iter().flatten().any(|&v| v >= n) {
        return mesh;
    }
    TriMesh {
        vertices: keep.iter().map(|&v| mesh.vertices[v]).collect(),
        triangles: mesh.triangles.iter().map(|t| t.map(|v| map[v])).collect(),
        point_data: mesh
            .point_data
            .into_iter()
            .map(|(n, vals)| (n, keep.iter().map(|&v| vals[v]).collect()))
            .collect(),
    }
}

fn read_stl(path: &Path) -> Result<TriMesh, MeshFileError> {
    let mut f = std::io::BufReader::new(std::fs::File::open(path).map_err(bad)?);
    let m = stl_io::read_stl(&mut f).map_err(|e| bad(format!("not a readable STL file: {e}")))?;
    Ok(TriMesh {
        vertices: m.vertices.iter().map(|v| v.0.map(|c| c as f64)).collect(),
        triangles: m.faces.iter().map(|f| f.vertices).collect(),
        point_data: Vec::new(),
    })
}

fn read_obj(path: &Path) -> Result<TriMesh, MeshFileError> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _) =
        tobj::load_obj(path, &opts).map_err(|e| bad(format!("not a readable OBJ file: {e}")))?;
    let mut mesh = TriMesh::default();
    for m in models {
        let off = mesh.vertices.len();
        let p = &m.mesh.positions;
        mesh.vertices
            .extend(p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        mesh.triangles
            .extend(m.mesh.indices.chunks_exact(3).map(|t| {
                [
                    t[0] as usize + off,
                    t[1] as usize + off,
                    t[2] as usize + off,
                ]
            }));
    }
    Ok(mesh)
}

fn read_ply(path: &Path) -> Result<TriMesh, MeshFileError> {
    let mut f = std::io::BufReader::new(std::fs::File::open(path).map_err(bad)?);
    parse_ply(&mut f)
}

fn parse_ply(f: &mut impl std::io::Read) -> Result<TriMesh, MeshFileError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let ply = Parser::<DefaultElement>::new()
        .read_ply(f)
        .map_err(|e| bad(format!("not a readable PLY file: {e}")))?;
    let scalar = |p: &Property| -> Option<f64> {
        Some(match *p {
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            Property::Char(v) => v as f64,
            Property::UChar(v) => v as f64,
            Property::Short(v) => v as f64,
            Property::UShort(v) => v as f64,
            Property::Int(v) => v as f64,
            Property::UInt(v) => v as f64,
            _ => return None,
        })
    };
    let list = |p: &Property| -> Option<Vec<i64>> {
        Some(match p {
            Property::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
            _ => return None,
        })
    };
    let verts = ply
        .payload
        .get("vertex")
        .ok_or_else(|| bad("the PLY file has no 'vertex' element"))?;
    let mut mesh = TriMesh::default();
    for (k, v) in verts.iter().enumerate() {
        let mut p = [0.0; 3];
        for (c, name) in ["x", "y", "z"].iter().enumerate() {
            p[c] = v
                .get(*name)
                .and_then(scalar)
                .ok_or_else(|| bad(format!("PLY vertex {k} has no numeric '{name}'")))?;
        }
        mesh.vertices.push(p);
    }
    // Every other scalar vertex property is a per-vertex array (labels, for example).
    if let Some(first) = verts.first() {
        let mut names: Vec<&String> = first
            .iter()
            .filter(|(n, p)| !["x", "y", "z"].contains(&n.as_str()) && scalar(p).is_some())
            .map(|(n, _)| n)
            .collect();
        names.sort();
        for name in names {
            let values: Option<Vec<f64>> =
                verts.iter().map(|v| v.get(name).and_then(scalar)).collect();
            if let Some(values) = values {
                mesh.point_data.push((name.clone(), values));
            }
        }
    }
    let faces = ply
        .payload
        .get("face")
        .ok_or_else(|| bad("the PLY file has no 'face' element"))?;
    let mut poly = Vec::new();
    for (k, f) in faces.iter().enumerate() {
        let idx = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .and_then(list)
            .ok_or_else(|| bad(format!("PLY face {k} has no 'vertex_indices' list")))?;
        poly.clear();
        for i in idx {
            poly.push(usize::try_from(i).map_err(|_| bad(format!("PLY face {k}: index {i}")))?);
        }
        fan(&poly, &mut mesh.triangles);
    }
    Ok(mesh)
}

/// Split a polygon into a triangle fan.
fn fan(poly: &[usize], out: &mut Vec<[usize; 3]>) {
    for k in 1..poly.len().saturating_sub(1) {
        out.push([poly[0], poly[k], poly[k + 1]]);
    }
}

fn read_vtk(path: &Path) -> Result<TriMesh, MeshFileError> {
    use vtkio::model::{DataSet, PolyDataPiece, VertexNumbers};
    let vtk = vtkio::Vtk::import(path).map_err(|e| bad(format!("not a readable VTK file: {e}")))?;
    let pieces =
        match vtk.data {
            DataSet::PolyData { pieces, .. } => pieces,
            _ => return Err(bad(
                "not PolyData: give the surface (in ParaView: Extract Surface, then save as .vtp)",
            )),
        };
    let mut mesh = TriMesh::default();
    let mut arrays: Option<Vec<(String, Vec<f64>)>> = None;
    for piece in pieces {
        let p: PolyDataPiece = piece
            .into_loaded_piece_data(Some(path))
            .map_err(|e| bad(format!("a piece of the file: {e}")))?;
        let off = mesh.vertices.len();
        let pts: Vec<f64> = p
            .points
            .cast_into::<f64>()
            .ok_or_else(|| bad("the points are not numbers"))?;
        mesh.vertices
            .extend(pts.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        // One-component point arrays; kept when every piece has them.
        let n = pts.len() / 3;
        let mut here: Vec<(String, Vec<f64>)> = Vec::new();
        for a in &p.data.point {
            if let vtkio::model::Attribute::DataArray(d) = a {
                if d.elem.num_comp() == 1 {
                    if let Some(v) = d.data.clone().cast_into::<f64>() {
                        if v.len() == n {
                            here.push((d.name.clone(), v));
                        }
                    }
                }
            }
        }
        arrays = Some(match arrays {
            None => here,
            Some(before) => before
                .into_iter()
                .filter_map(|(name, mut v)| {
                    let more = here.iter().find(|(n2, _)| *n2 == name)?;
                    v.extend_from_slice(&more.1);
                    Some((name, v))
                })
                .collect(),
        });
        let cells = |v: VertexNumbers| -> Vec<Vec<usize>> {
            let (conn, offs) = v.into_xml();
            let mut out = Vec::with_capacity(offs.len());
            let mut start = 0usize;
            for &end in &offs {
                let end = (end as usize).min(conn.len());
                out.push(
                    conn[start.min(end)..end]
                        .iter()
                        .map(|&i| i as usize + off)
                        .collect(),
                );
                start = end;
            }
            out
        };
        if let Some(polys) = p.polys {
            for c in cells(polys) {
                fan(&c, &mut mesh.triangles);
            }
        }
        if let Some(strips) = p.strips {
            for c in cells(strips) {
                for k in 0..c.len().saturating_sub(2) {
                    mesh.triangles.push(if k % 2 == 0 {
                        [c[k], c[k + 1], c[k + 2]]
                    } else {
                        [c[k + 1], c[k], c[k + 2]]
                    });
                }
            }
        }
    }
    mesh.point_data = arrays.unwrap_or_default();
    Ok(mesh)
}

/// The built-in example meshes, by name: `segmented-stomach`, a jittered triangulation of
/// the built-in stomach (`examples/meshes/segmented-stomach.ply`, mm).
pub const BUILTIN_MESHES: &[(&str, &[u8])] = &[(
    "segmented-stomach",
    include_bytes!("../../../examples/meshes/segmented-stomach.ply"),
)];

/// The tessellation of the built-in stomach that `segmented-stomach` holds.
pub const EXAMPLE_TESSELLATION: crate::geometry::mesh::Tessellation =
    crate::geometry::mesh::Tessellation {
        around: 96,
        along: 97,
        jitter: 0.35,
        seed: 2026,
    };

/// A built-in example mesh, coordinates multiplied by `cm_per_unit`.
pub fn builtin_mesh(name: &str, cm_per_unit: f64) -> Result<TriMesh, MeshFileError> {
    let (_, bytes) = BUILTIN_MESHES
        .iter()
        .find(|(n, _)| *n == name)
        .ok_or_else(|| {
            let names: Vec<String> = BUILTIN_MESHES
                .iter()
                .map(|(n, _)| format!("builtin:{n}"))
                .collect();
            bad(format!(
                "no built-in mesh '{name}' (there is {})",
                names.join(", ")
            ))
        })?;
    let mut mesh = parse_ply(&mut std::io::Cursor::new(bytes))?;
    for p in &mut mesh.vertices {
        for c in p.iter_mut() {
            *c *= cm_per_unit;
        }
    }
    Ok(mesh)
}

/// Write a mesh (cm) as a binary little-endian PLY in `unit_per_cm` units (10 for mm),
/// coordinates in f32.
pub fn write_ply(out: &mut impl Write, mesh: &TriMesh, unit_per_cm: f64) -> std::io::Result<()> {
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment gastrosim\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    )?;
    for p in &mesh.vertices {
        for c in p {
            out.write_all(&((c * unit_per_cm) as f32).to_le_bytes())?;
        }
    }
    for t in &mesh.triangles {
        out.write_all(&[3u8])?;
        for &v in t {
            out.write_all(&(v as i32).to_le_bytes())?;
        }
    }
    Ok(())
}

/// A frame of a run (`fields/frame_NNNN.vts`): the grid, the node positions (cm) and the
/// one-component point arrays.
pub type Frame = (Grid, Vec<V3>, Vec<(String, Vec<f64>)>);

/// Read a run's frame ([`crate::output::vtk::read_vts`]).
pub fn read_frame(path: &Path) -> Result<Frame, MeshFileError> {
    let f = crate::output::vtk::read_vts(path).map_err(bad)?;
    if f.n1 < Grid::MIN_AROUND || f.n2 < Grid::MIN_ALONG {
        return Err(bad(format!(
            "a {} × {} grid: not a frame of a gastrosim run",
            f.n1, f.n2
        )));
    }
    let arrays = f
        .arrays
        .into_iter()
        .filter(|(_, c, _)| *c == 1)
        .map(|(n, _, v)| (n, v))
        .collect();
    Ok((Grid::new(f.n1, f.n2), f.points, arrays))
}

/// The triangles of a grid surface: two per cell, counter-clockwise seen from outside.
pub fn grid_triangles(grid: Grid) -> Vec<[usize; 3]> {
    let mut t = Vec::with_capacity(2 * grid.n1 * (grid.n2 - 1));
    for j in 0..grid.n2 - 1 {
        for i in 0..grid.n1 {
            let (a, b) = (grid.idx(i, j), grid.idx(i + 1, j));
            let (c, d) = (grid.idx(i + 1, j + 1), grid.idx(i, j + 1));
            t.push([a, b, c]);
            t.push([a, c, d]);
        }
    }
    t
}

/// Write `x` (cm) on `grid` as a binary STL in `unit_per_cm` units (10 for mm).
pub fn write_stl(
    out: &mut impl Write,
    grid: Grid,
    x: &[V3],
    unit_per_cm: f64,
) -> std::io::Result<()> {
    let tris = grid_triangles(grid);
    let mut header = [0u8; 80];
    let text = b"gastrosim surface";
    header[..text.len()].copy_from_slice(text);
    out.write_all(&header)?;
    out.write_all(&(tris.len() as u32).to_le_bytes())?;
    for t in &tris {
        let p = t.map(|v| crate::vec3::scale(unit_per_cm, x[v]));
        let n = crate::vec3::cross(crate::vec3::sub(p[1], p[0]), crate::vec3::sub(p[2], p[0]));
        let len = crate::vec3::norm(n).max(1e-300);
        for c in n {
            out.write_all(&((c / len) as f32).to_le_bytes())?;
        }
        for q in p {
            for c in q {
                out.write_all(&(c as f32).to_le_bytes())?;
            }
        }
        out.write_all(&[0u8; 2])?;
    }
    Ok(())
}

/// Write `x` (cm) on `grid` as an ASCII VTK PolyData (`.vtp`) in `unit_per_cm` units, with
/// optional point arrays `(name, values)`.
pub fn write_vtp(
    out: &mut impl Write,
    grid: Grid,
    x: &[V3],
    unit_per_cm: f64,
    arrays: &[(&str, &[f64])],
) -> std::io::Result<()> {
    let tris = grid_triangles(grid);
    writeln!(out, "<?xml version=\"1.0\"?>")?;
    writeln!(
        out,
        "<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>"
    )?;
    writeln!(
        out,
        "<Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{}\">",
        x.len(),
        tris.len()
    )?;
    if !arrays.is_empty() {
        writeln!(out, "<PointData>")?;
        for (name, v) in arrays {
            let name = name
                .replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('>', "&gt;")
                .replace('"', "&quot;");
            writeln!(
                out,
                "<DataArray type=\"Float64\" Name=\"{name}\" format=\"ascii\">"
            )?;
            for chunk in v.chunks(8) {
                let line: Vec<String> = chunk.iter().map(|c| format!("{c:.9e}")).collect();
                writeln!(out, "{}", line.join(" "))?;
            }
            writeln!(out, "</DataArray>")?;
        }
        writeln!(out, "</PointData>")?;
    }
    writeln!(
        out,
        "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">"
    )?;
    for p in x {
        let p = crate::vec3::scale(unit_per_cm, *p);
        writeln!(out, "{:.9e} {:.9e} {:.9e}", p[0], p[1], p[2])?;
    }
    writeln!(out, "</DataArray>\n</Points>\n<Polys>")?;
    writeln!(
        out,
        "<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">"
    )?;
    for t in &tris {
        writeln!(out, "{} {} {}", t[0], t[1], t[2])?;
    }
    writeln!(out, "</DataArray>")?;
    writeln!(
        out,
        "<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">"
    )?;
    for k in 0..tris.len() {
        writeln!(out, "{}", 3 * (k + 1))?;
    }
    writeln!(
        out,
        "</DataArray>\n</Polys>\n</Piece>\n</PolyData>\n</VTKFile>"
    )?;
    Ok(())
}

#[cfg(test)]
mod tests;
