use super::*;
use crate::geometry::mesh::{tessellate, Tessellation};
use crate::geometry::{build, MeshOptions, MeshSurface, Sides, StomachShape, SurfaceMap};
use crate::vec3::{norm, sub};
use std::fmt::Write as _;

fn stomach() -> StomachShape {
    StomachShape::new(&crate::geometry::DEFAULT_STOMACH_NODES_MM).unwrap()
}

fn stomach_mesh(seed: u64) -> TriMesh {
    tessellate(
        &stomach(),
        Tessellation {
            around: 64,
            along: 65,
            jitter: 0.3,
            seed,
        },
    )
}

/// The reference surface of `mesh` on a 32² grid, with the stomach's regions.
fn surface(mesh: &TriMesh) -> crate::geometry::ReferenceSurface {
    let s = MeshSurface::new(
        mesh,
        &MeshOptions {
            anatomy: true,
            ..Default::default()
        },
    )
    .unwrap();
    build(
        &s,
        Grid::new(32, 32),
        &crate::geometry::thirds(),
        Sides::Quadrants,
    )
    .unwrap()
}

fn max_distance(a: &[V3], b: &[V3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| norm(sub(*p, *q)))
        .fold(0.0, f64::max)
}

/// A vtkio PolyData piece of `mesh`'s triangles on the points `coords` (x, y, z, …).
fn polydata(mesh: &TriMesh, coords: Vec<f64>) -> vtkio::model::PolyDataPiece {
    vtkio::model::PolyDataPiece {
        points: coords.into(),
        polys: Some(vtkio::model::VertexNumbers::Legacy {
            num_cells: mesh.triangles.len() as u32,
            vertices: mesh
                .triangles
                .iter()
                .flat_map(|t| [3, t[0] as u32, t[1] as u32, t[2] as u32])
                .collect(),
        }),
        ..Default::default()
    }
}

/// The mesh in every format the readers take, written by other writers than ours where a
/// crate has one (stl_io, vtkio) and by hand for the text formats.
fn write_all_formats(mesh: &TriMesh, dir: &Path, mm: f64) -> Vec<std::path::PathBuf> {
    let mut files = Vec::new();
    let v = |p: &V3| p.map(|c| c * mm);
    // Binary STL (stl_io's writer).
    let tris: Vec<stl_io::Triangle> = mesh
        .triangles
        .iter()
        .map(|t| stl_io::Triangle {
            normal: stl_io::Normal::new([0.0, 0.0, 0.0]),
            vertices: t.map(|k| stl_io::Vertex::new(v(&mesh.vertices[k]).map(|c| c as f32))),
        })
        .collect();
    let p = dir.join("binary.stl");
    stl_io::write_stl(&mut std::fs::File::create(&p).unwrap(), tris.iter()).unwrap();
    files.push(p);
    // ASCII STL.
    let mut s = String::from("solid test\n");
    for t in &mesh.triangles {
        s.push_str("facet normal 0 0 0\nouter loop\n");
        for &k in t {
            let q = v(&mesh.vertices[k]);
            // f32 values, as binary STL holds them.
            let _ = writeln!(s, "vertex {} {} {}", q[0] as f32, q[1] as f32, q[2] as f32);
        }
        s.push_str("endloop\nendfacet\n");
    }
    s.push_str("endsolid test\n");
    let p = dir.join("ascii.stl");
    std::fs::write(&p, s).unwrap();
    files.push(p);
    // OBJ, triangles.
    let mut s = String::from("# test\no stomach\n");
    for q in &mesh.vertices {
        let q = v(q);
        let _ = writeln!(s, "v {:.9e} {:.9e} {:.9e}", q[0], q[1], q[2]);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    let p = dir.join("mesh.obj");
    std::fs::write(&p, s).unwrap();
    files.push(p);
    // Binary PLY (ours), ASCII PLY (by hand, doubles).
    let p = dir.join("binary.ply");
    write_ply(&mut std::fs::File::create(&p).unwrap(), mesh, mm).unwrap();
    files.push(p);
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    for q in &mesh.vertices {
        let q = v(q);
        let _ = writeln!(s, "{:.9e} {:.9e} {:.9e}", q[0], q[1], q[2]);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
    let p = dir.join("ascii.ply");
    std::fs::write(&p, s).unwrap();
    files.push(p);
    // VTK legacy (ASCII) and XML PolyData (binary, base64), both by vtkio.
    let piece = polydata(mesh, mesh.vertices.iter().flat_map(v).collect());
    for (name, legacy) in [("legacy.vtk", true), ("mesh.vtp", false)] {
        let vtk = vtkio::Vtk {
            version: vtkio::model::Version::new((
                if legacy { 4 } else { 1 },
                if legacy { 2 } else { 0 },
            )),
            title: "test".into(),
            byte_order: vtkio::model::ByteOrder::LittleEndian,
            data: vtkio::model::DataSet::inline(piece.clone()),
            file_path: None,
        };
        let p = dir.join(name);
        if legacy {
            vtk.export_ascii(&p).unwrap();
        } else {
            vtk.export(&p).unwrap();
        }
        files.push(p);
    }
    files
}

#[test]
fn every_format_in_mm_or_cm_gives_the_same_surface() {
    let mesh = stomach_mesh(5);
    let reference = surface(&mesh);
    let dir = tempfile::tempdir().unwrap();
    for (unit_per_cm, cm_per_unit) in [(10.0, 0.1), (1.0, 1.0)] {
        for f in write_all_formats(&mesh, dir.path(), unit_per_cm) {
            let read =
                read_mesh(&f, cm_per_unit).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert_eq!(
                read.triangles.len(),
                mesh.triangles.len(),
                "{}",
                f.display()
            );
            let d = max_distance(&surface(&read).x, &reference.x);
            // f32 coordinates (STL, binary PLY): 6e-8 relative of 10 cm.
            assert!(d < 2e-5, "{}: {d:e} cm", f.display());
        }
    }
}

#[test]
fn other_triangulations_and_vertex_noise_give_the_same_surface_within_tolerance() {
    let reference = surface(&stomach_mesh(5));
    let vol = reference.volume();
    // Another triangulation of the same shape.
    let other = surface(&stomach_mesh(77));
    let d = max_distance(&other.x, &reference.x);
    let dv = (other.volume() / vol - 1.0).abs();
    // Noise: every vertex moved by up to 0.2 mm in each direction, a tenth of the mesh edge.
    let mut noisy = stomach_mesh(5);
    let mut rng = crate::rng::SplitMix64(9);
    for p in &mut noisy.vertices {
        for c in p.iter_mut() {
            *c += 0.02 * rng.symmetric();
        }
    }
    let n = surface(&noisy);
    let dn = max_distance(&n.x, &reference.x);
    let dvn = (n.volume() / vol - 1.0).abs();
    eprintln!("other triangulation: {d:.3e} cm, volume {dv:.2e}; noise 0.2 mm: {dn:.3e} cm, volume {dvn:.2e}");
    // The grid spacing here is about 0.8 cm; the mesh edge about 0.4 cm.
    assert!(d < 0.05 && dv < 2e-3, "{d} {dv}");
    assert!(dn < 0.05 && dvn < 2e-3, "{dn} {dvn}");
}

#[test]
fn unreadable_files_say_why() {
    let dir = tempfile::tempdir().unwrap();
    let e = read_mesh(&dir.path().join("none.stl"), 1.0)
        .unwrap_err()
        .why;
    assert!(e.contains("No such file"), "{e}");
    let p = dir.path().join("mesh.xyz");
    std::fs::write(&p, "1 2 3").unwrap();
    let e = read_mesh(&p, 1.0).unwrap_err().why;
    assert_eq!(
        e,
        "unknown extension 'xyz': the formats read are stl, obj, ply, vtp, vtk"
    );
    for (name, text) in [
        (
            "bad.ply",
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
        ),
        ("bad.vtp", "<VTKFile type=\"PolyData\">"),
        ("bad.obj", "v 1 2\nf 1 2 3\n"),
    ] {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        let e = read_mesh(&p, 1.0).unwrap_err().why;
        assert!(!e.contains('\n') && !e.is_empty(), "{name}: {e}");
    }
    let e = builtin_mesh("liver", 0.1).unwrap_err().why;
    assert_eq!(
        e,
        "no built-in mesh 'liver' (there is builtin:segmented-stomach)"
    );
}

#[test]
fn the_example_mesh_is_the_documented_tessellation() {
    let mesh = tessellate(&stomach(), EXAMPLE_TESSELLATION);
    let mut bytes = Vec::new();
    write_ply(&mut bytes, &mesh, 10.0).unwrap();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/meshes/segmented-stomach.ply"
    );
    if std::env::var_os("GASTROSIM_WRITE_EXAMPLE_MESH").is_some() {
        std::fs::write(path, &bytes).unwrap();
    }
    assert!(
        BUILTIN_MESHES[0].1 == bytes.as_slice(),
        "examples/meshes/segmented-stomach.ply is not the tessellation of EXAMPLE_TESSELLATION: regenerate it with GASTROSIM_WRITE_EXAMPLE_MESH=1 cargo test -p gastrosim --lib the_example_mesh"
    );
    let read = builtin_mesh("segmented-stomach", 0.1).unwrap();
    assert_eq!(read.triangles, mesh.triangles);
}

#[test]
fn a_grid_surface_written_as_stl_and_vtp_reads_back() {
    let s = build(
        &stomach(),
        Grid::new(24, 20),
        &crate::geometry::thirds(),
        Sides::None,
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let stl = dir.path().join("s.stl");
    write_stl(
        &mut std::fs::File::create(&stl).unwrap(),
        s.grid,
        &s.x,
        10.0,
    )
    .unwrap();
    let vtp = dir.path().join("s.vtp");
    let ids: Vec<f64> = (0..s.x.len()).map(|k| k as f64).collect();
    write_vtp(
        &mut std::fs::File::create(&vtp).unwrap(),
        s.grid,
        &s.x,
        10.0,
        &[("node", &ids)],
    )
    .unwrap();
    for (p, tol) in [(&stl, 1e-5), (&vtp, 1e-8)] {
        let m = read_mesh(p, 0.1).unwrap();
        assert_eq!(m.triangles.len(), 2 * 24 * 19);
        // Every grid node is a vertex of the file (STL merges its repeated corners).
        for x in &s.x {
            let best = m
                .vertices
                .iter()
                .map(|v| norm(sub(*v, *x)))
                .fold(f64::INFINITY, f64::min);
            assert!(best < tol, "{}: {best}", p.display());
        }
        // And it imports as the same tube.
        let back = MeshSurface::new(&m, &MeshOptions::default()).unwrap();
        let mid = back.point(0.0, 0.5);
        assert!(mid.iter().all(|c| c.is_finite()));
        assert!((back.along_cm(1.0) / s.s2_cm[19] - 1.0).abs() < 0.05);
    }
}

#[test]
fn labels_are_read_from_ply_and_vtp_and_become_the_regions() {
    use crate::geometry::Cylinder;
    // A cylinder of 9 cm labelled by thirds along: 10, 20, 30.
    let mesh = tessellate(
        &Cylinder::new(2.0, 9.0),
        Tessellation {
            around: 48,
            along: 37,
            jitter: 0.3,
            seed: 3,
        },
    );
    let label = |p: &V3| 10.0 * (1.0 + (p[2] / 3.0).floor().min(2.0));
    let dir = tempfile::tempdir().unwrap();
    let mut text = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty int label\nproperty float quality\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    for p in &mesh.vertices {
        let _ = writeln!(text, "{} {} {} {} 0.5", p[0], p[1], p[2], label(p));
    }
    for t in &mesh.triangles {
        let _ = writeln!(text, "3 {} {} {}", t[0], t[1], t[2]);
    }
    let ply = dir.path().join("labelled.ply");
    std::fs::write(&ply, text).unwrap();
    let labels: Vec<f64> = mesh.vertices.iter().map(label).collect();
    let mut piece = polydata(&mesh, mesh.vertices.iter().flatten().copied().collect());
    piece
        .data
        .point
        .push(vtkio::model::Attribute::scalars("label", 1).with_data(labels.clone()));
    let vtp = dir.path().join("labelled.vtp");
    vtkio::Vtk {
        version: vtkio::model::Version::new((1, 0)),
        title: "labels".into(),
        byte_order: vtkio::model::ByteOrder::LittleEndian,
        data: vtkio::model::DataSet::inline(piece),
        file_path: None,
    }
    .export(&vtp)
    .unwrap();

    for f in [&ply, &vtp] {
        let m = read_mesh(f, 1.0).unwrap();
        let names: Vec<&String> = m.point_data.iter().map(|(n, _)| n).collect();
        let arr = &m
            .point_data
            .iter()
            .find(|(n, _)| n == "label")
            .unwrap_or_else(|| panic!("{}: {names:?}", f.display()))
            .1;
        assert_eq!(arr, &labels, "{}", f.display());
        let s = MeshSurface::new(
            &m,
            &MeshOptions {
                angle_origin: Some([10.0, 0.0, 4.5]),
                region_array: Some("label".into()),
                ..Default::default()
            },
        )
        .unwrap();
        let g = Grid::new(24, 19);
        let surf = build(&s, g, &crate::geometry::thirds(), Sides::None).unwrap();
        let (region, names) = s.label_regions(&surf.x).unwrap();
        assert_eq!(names, ["label-10", "label-20", "label-30"]);
        // Every node more than a mesh edge (0.26 cm) from a band boundary has its band.
        let mut checked = 0;
        for (k, p) in surf.x.iter().enumerate() {
            let z = p[2];
            if (z - 3.0).abs() > 0.3 && (z - 6.0).abs() > 0.3 {
                assert_eq!(
                    region[k] as usize,
                    (z / 3.0).floor().min(2.0) as usize,
                    "z = {z}"
                );
                checked += 1;
            }
        }
        assert!(checked > 300, "{checked}");
    }

    // Through a scenario: named regions, and the errors.
    let base = format!(
        "name = \"l\"\n[geometry]\nkind = \"mesh\"\nfile = \"{}\"\nunits = \"cm\"\nangle_origin_cm = [10.0, 0.0, 4.5]\nregion_array = \"label\"\n[grid]\naround = 24\nalong = 19\n",
        vtp.display()
    );
    let scn = crate::scenario::Scenario::from_toml(&base, None, &[]).unwrap();
    let surf = scn.reference_surface().unwrap();
    assert_eq!(surf.region_names, ["label-10", "label-20", "label-30"]);
    let named = crate::scenario::Scenario::from_toml(
        &base,
        None,
        &["geometry.region_names=[\"fundus\", \"body\", \"antrum\"]".into()],
    )
    .unwrap();
    assert_eq!(
        named.reference_surface().unwrap().region_names,
        ["fundus", "body", "antrum"]
    );
    let surface_error = |set: &str| {
        crate::scenario::Scenario::from_toml(&base, None, &[set.into()])
            .unwrap()
            .reference_surface()
            .unwrap_err()
            .to_string()
    };
    let e = surface_error("geometry.region_names=[\"a\"]");
    assert!(
        e.contains(
            "geometry.region_names = 1 names: the labels of geometry.region_array are 3 values"
        ),
        "{e}"
    );
    let e = surface_error("geometry.region_array=\"tissue\"");
    assert!(
        e.contains(
            "geometry.region_array = tissue: the file has no such per-vertex array (it has: label)"
        ),
        "{e}"
    );
    let e = crate::scenario::Scenario::from_toml(&base, None, &["geometry.quadrants=true".into()])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("not with geometry.bands or geometry.quadrants"),
        "{e}"
    );
    // A label that is not an integer.
    let e = MeshSurface::new(
        &TriMesh {
            point_data: vec![("label".into(), vec![0.5; mesh.vertices.len()])],
            ..mesh.clone()
        },
        &MeshOptions {
            angle_origin: Some([10.0, 0.0, 4.5]),
            region_array: Some("label".into()),
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("has the label 0.5, not an integer"), "{e}");
}

#[test]
fn obj_groups_and_quads_are_one_surface() {
    // A cylinder of quads in two OBJ groups: tobj gives each group its own vertices, which
    // the reader merges; the quads are split into triangles.
    let (n1, n2) = (16, 9);
    let mut s = String::new();
    for j in 0..n2 {
        for i in 0..n1 {
            let th = 2.0 * std::f64::consts::PI * i as f64 / n1 as f64;
            let _ = writeln!(s, "v {} {} {}", 2.0 * th.cos(), 2.0 * th.sin(), j as f64);
        }
    }
    for j in 0..n2 - 1 {
        if j == 0 || j == 4 {
            let _ = writeln!(s, "g part{j}");
        }
        for i in 0..n1 {
            let v = |i: usize, j: usize| (i % n1) + n1 * j + 1;
            let _ = writeln!(
                s,
                "f {} {} {} {}",
                v(i, j),
                v(i + 1, j),
                v(i + 1, j + 1),
                v(i, j + 1)
            );
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("groups.obj");
    std::fs::write(&p, s).unwrap();
    let m = read_mesh(&p, 1.0).unwrap();
    assert_eq!(m.vertices.len(), n1 * n2);
    assert_eq!(m.triangles.len(), 2 * n1 * (n2 - 1));
    MeshSurface::new(
        &m,
        &MeshOptions {
            angle_origin: Some([10.0, 0.0, 4.0]),
            ..Default::default()
        },
    )
    .unwrap();
}

#[test]
fn malformed_vtk_files_are_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        // Counts that no file of this size holds: refused before the reader allocates.
        (
            "huge.vtk",
            "# vtk DataFile Version 4.2\nx\nASCII\nDATASET POLYDATA\nPOINTS 1000000000 float\n0 0 0\n",
            "POINTS 1000000000: more than the file can hold",
        ),
        (
            "huge.vtp",
            "<VTKFile type=\"PolyData\"><PolyData><Piece NumberOfPoints=\"99999999999\" NumberOfPolys=\"1\">",
            "NumberOfPoints=",
        ),
        // Inconsistent cell counts, which panic inside the reader.
        (
            "cells.vtk",
            "# vtk DataFile Version 4.2\nx\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 0 1 0\nPOLYGONS 2 4\n3 0 1 2\n",
            "",
        ),
    ];
    for (name, text, needle) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        let e = read_mesh(&p, 1.0).unwrap_err().why;
        assert!(
            e.contains(needle) && !e.contains('\n') && !e.is_empty(),
            "{name}: {e}"
        );
    }
}
