use super::*;
use crate::geometry::{build, thirds, Cylinder, Revolution, Sides, StomachShape};
use crate::grid::Grid;

fn cylinder_mesh(around: usize, along: usize, jitter: f64, seed: u64) -> TriMesh {
    tessellate(
        &Cylinder::new(2.0, 9.0),
        Tessellation {
            around,
            along,
            jitter,
            seed,
        },
    )
}

fn plain(origin: V3) -> MeshOptions {
    MeshOptions {
        angle_origin: Some(origin),
        ..Default::default()
    }
}

/// Max node distance and relative volume error of the imported surface against the map's.
fn errors<M: SurfaceMap>(exact: &M, mesh: &TriMesh, opts: &MeshOptions, g: Grid) -> (f64, f64) {
    let imported = MeshSurface::new(mesh, opts).unwrap();
    let a = build(exact, g, &thirds(), Sides::None).unwrap();
    let b = build(&imported, g, &thirds(), Sides::None).unwrap();
    let dx =
        a.x.iter()
            .zip(&b.x)
            .map(|(p, q)| norm(sub(*p, *q)))
            .fold(0.0, f64::max);
    (dx, (b.volume() / a.volume() - 1.0).abs())
}

fn orders(e: &[f64]) -> Vec<f64> {
    e.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

#[test]
fn an_imported_cylinder_converges_to_the_cylinder_at_second_order() {
    let g = Grid::new(32, 24);
    let opts = plain([10.0, 0.0, 4.5]);
    let mut dx = Vec::new();
    let mut dv = Vec::new();
    for k in [1, 2, 4] {
        let mesh = cylinder_mesh(24 * k, 12 * k + 1, 0.3, 7 + k as u64);
        let (x, v) = errors(&Cylinder::new(2.0, 9.0), &mesh, &opts, g);
        dx.push(x);
        dv.push(v);
    }
    let (ox, ov) = (orders(&dx), orders(&dv));
    eprintln!("cylinder: node errors {dx:.3?} (orders {ox:.2?}), volume errors {dv:.3?} (orders {ov:.2?})");
    assert!(dx[2] < 5e-3, "{dx:?}");
    assert!(ox.iter().all(|&o| o > 1.6), "node error orders {ox:?}");
    assert!(ov.iter().all(|&o| o > 1.7), "volume error orders {ov:?}");
}

#[test]
fn an_imported_surface_of_revolution_converges_at_second_order() {
    let profile: Vec<(f64, f64)> = (0..=400)
        .map(|k| {
            let z = 8.0 * k as f64 / 400.0;
            (z, 1.5 + 0.6 * (0.8 * z).sin())
        })
        .collect();
    let rev = Revolution::new(profile).unwrap();
    let g = Grid::new(32, 32);
    let opts = plain([10.0, 0.0, 4.0]);
    let mut dx = Vec::new();
    let mut dv = Vec::new();
    for k in [1, 2, 4] {
        let mesh = tessellate(
            &rev,
            Tessellation {
                around: 24 * k,
                along: 16 * k + 1,
                jitter: 0.3,
                seed: 3 + k as u64,
            },
        );
        let (x, v) = errors(&rev, &mesh, &opts, g);
        dx.push(x);
        dv.push(v);
    }
    let (ox, ov) = (orders(&dx), orders(&dv));
    eprintln!("revolution: node errors {dx:.3?} (orders {ox:.2?}), volume errors {dv:.3?} (orders {ov:.2?})");
    assert!(ox.iter().all(|&o| o > 1.6), "node error orders {ox:?}");
    assert!(ov.iter().all(|&o| o > 1.7), "volume error orders {ov:?}");
}

#[test]
fn orientation_numbering_and_start_loop_do_not_change_the_surface() {
    let g = Grid::new(24, 16);
    let mesh = cylinder_mesh(48, 25, 0.3, 11);
    let opts = plain([10.0, 0.0, 4.5]);
    let base = build(
        &MeshSurface::new(&mesh, &opts).unwrap(),
        g,
        &thirds(),
        Sides::None,
    )
    .unwrap();
    // Every triangle reversed (normals inwards), triangles and vertices renumbered.
    let n = mesh.vertices.len();
    let perm: Vec<usize> = (0..n).map(|v| (v * 7919) % n).collect();
    assert_eq!(
        {
            let mut p = perm.clone();
            p.sort();
            p
        },
        (0..n).collect::<Vec<_>>()
    );
    let mut other = TriMesh {
        vertices: vec![[0.0; 3]; n],
        ..Default::default()
    };
    for (v, &p) in perm.iter().enumerate() {
        other.vertices[p] = mesh.vertices[v];
    }
    for t in mesh.triangles.iter().rev() {
        other.triangles.push([perm[t[0]], perm[t[2]], perm[t[1]]]);
    }
    let opts2 = MeshOptions {
        start: Some([0.0, 0.0, -1.0]),
        ..opts.clone()
    };
    let again = build(
        &MeshSurface::new(&other, &opts2).unwrap(),
        g,
        &thirds(),
        Sides::None,
    )
    .unwrap();
    let d = base
        .x
        .iter()
        .zip(&again.x)
        .map(|(p, q)| norm(sub(*p, *q)))
        .fold(0.0, f64::max);
    assert!(d < 1e-9, "{d}");
    // The start landmark at the other end turns the tube around.
    let flipped = MeshSurface::new(
        &mesh,
        &MeshOptions {
            start: Some([0.0, 0.0, 10.0]),
            ..opts
        },
    )
    .unwrap();
    assert!((flipped.point(0.0, 0.0)[2] - 9.0).abs() < 1e-9);
}

#[test]
fn the_greater_curvature_is_found_on_a_tessellated_stomach() {
    let shape = StomachShape::new(&crate::geometry::DEFAULT_STOMACH_NODES_MM).unwrap();
    let mesh = tessellate(
        &shape,
        Tessellation {
            around: 120,
            along: 121,
            jitter: 0.3,
            seed: 5,
        },
    );
    let imported = MeshSurface::new(
        &mesh,
        &MeshOptions {
            anatomy: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(imported.report().angle_origin.contains("greater curvature"));
    let g = Grid::new(64, 64);
    let a = build(&shape, g, &thirds(), Sides::Quadrants).unwrap();
    // The θ = 0 line of the import runs along the built-in greater curvature: each ring's
    // θ = 0 node's nearest built-in node is in column 0 or next to it (one column is 5.6°).
    let worst_column = |b: &crate::geometry::ReferenceSurface| {
        let mut worst: f64 = 0.0;
        for j in 4..60 {
            let p = b.x[g.idx(0, j)];
            let (mut best, mut at) = (f64::INFINITY, 0);
            for jj in 0..64 {
                for i in 0..64 {
                    let d = norm(sub(a.x[g.idx(i, jj)], p));
                    if d < best {
                        best = d;
                        at = i;
                    }
                }
            }
            worst = worst.max(360.0 * (at.min(64 - at)) as f64 / 64.0);
        }
        worst
    };
    let b = build(&imported, g, &thirds(), Sides::Quadrants).unwrap();
    let dv = b.volume() / a.volume() - 1.0;
    let len = (b.s2_cm[63] / a.s2_cm[63]) - 1.0;
    let worst = worst_column(&b);
    // θ = 90° is anterior (+z) as on the built-in stomach: the direction is not reversed.
    let anterior = (4..60).filter(|&j| b.x[g.idx(16, j)][2] > 0.0).count();
    // A landmark on the fundus's greater curvature, carried along the bent centreline, gives
    // the same line (seen from the antrum that point lies towards the lesser curvature).
    let fundus = a.x[g.idx(0, 16)];
    let c = (0..64).fold([0.0; 3], |s, i| {
        crate::vec3::add(s, scale(1.0 / 64.0, a.x[g.idx(i, 16)]))
    });
    let landmark = axpy(c, 2.0, sub(fundus, c));
    let with_landmark = MeshSurface::new(
        &mesh,
        &MeshOptions {
            anatomy: true,
            angle_origin: Some(landmark),
            ..Default::default()
        },
    )
    .unwrap();
    let worst_landmark =
        worst_column(&build(&with_landmark, g, &thirds(), Sides::Quadrants).unwrap());
    eprintln!(
        "stomach: volume {dv:.2e}, centreline {len:.2e}, θ = 0 within {worst:.1}° ({worst_landmark:.1}° from a fundus landmark); {}",
        imported.report().angle_origin
    );
    assert!(dv.abs() < 5e-3, "{dv}");
    assert!(len.abs() < 2e-2, "{len}");
    assert!(worst <= 6.0, "{worst}");
    assert!(worst_landmark <= 6.0, "{worst_landmark}");
    assert_eq!(anterior, 56, "θ = 90° must be anterior (+z) on every ring");
    assert_eq!(b.words, SurfaceWords::STOMACH);
}

// ---- invalid meshes: one test per check, each with its message ----

fn err(mesh: &TriMesh) -> String {
    MeshSurface::new(mesh, &plain([10.0, 0.0, 4.5]))
        .unwrap_err()
        .to_string()
}

#[test]
fn an_empty_mesh_or_a_bad_index_or_a_non_finite_vertex_is_refused() {
    assert_eq!(err(&TriMesh::default()), "the mesh has no triangles");
    let mut m = cylinder_mesh(8, 3, 0.0, 0);
    m.triangles[4][1] = 1000;
    assert!(
        err(&m).contains("triangle 4 names vertex 1000, but the mesh has 24 vertices"),
        "{}",
        err(&m)
    );
    let mut m = cylinder_mesh(8, 3, 0.0, 0);
    m.vertices[5][2] = f64::NAN;
    assert_eq!(err(&m), "vertex 5 has a non-finite coordinate");
}

#[test]
fn a_degenerate_triangle_is_refused() {
    let mut m = cylinder_mesh(8, 3, 0.0, 0);
    m.triangles[3] = [2, 2, 9];
    assert!(
        err(&m).starts_with("triangle 3 (vertices [2, 2, 9]) is degenerate"),
        "{}",
        err(&m)
    );
    let mut m = cylinder_mesh(8, 3, 0.0, 0);
    let t = m.triangles[6];
    m.vertices[t[2]] = m.vertices[t[0]];
    assert!(
        err(&m).contains("is degenerate: area 0.000e0 cm²"),
        "{}",
        err(&m)
    );
}

#[test]
fn a_non_manifold_edge_is_refused() {
    let mut m = cylinder_mesh(8, 4, 0.0, 0);
    let t = m.triangles[0];
    m.vertices.push([0.0, 0.0, 20.0]);
    let v = m.vertices.len() - 1;
    m.triangles.push([t[0], t[2], v]); // the diagonal, an interior edge
    assert!(
        err(&m).starts_with("non-manifold edge vertex"),
        "{}",
        err(&m)
    );
    assert!(err(&m).contains("shared by 3 triangles"), "{}", err(&m));
}

#[test]
fn a_pinched_vertex_is_refused() {
    // Two tubes' start rings touching at one vertex: a bow tie on the boundary.
    let a = cylinder_mesh(8, 3, 0.0, 0);
    let mut m = a.clone();
    let off = m.vertices.len();
    for p in &a.vertices {
        // The copy mirrored through the x = 2 plane shares the vertex (2, 0, 0) of ring 0.
        m.vertices.push([4.0 - p[0], p[1], p[2]]);
    }
    for t in &a.triangles {
        let map = |v: usize| if v == 0 { 0 } else { v + off };
        m.triangles.push([map(t[0]), map(t[2]), map(t[1])]);
    }
    let e = err(&m);
    assert!(e.starts_with("non-manifold vertex 0"), "{e}");
}

#[test]
fn a_mobius_band_is_not_orientable() {
    let n = 24;
    let mut m = TriMesh::default();
    for i in 0..n {
        let s = 2.0 * PI * i as f64 / n as f64;
        for w in [-0.3, 0.3] {
            let r = 2.0 + w * (0.5 * s).cos();
            m.vertices
                .push([r * s.cos(), r * s.sin(), w * (0.5 * s).sin()]);
        }
    }
    for i in 0..n {
        let (a, b) = (2 * i, 2 * i + 1);
        let (c, d) = if i + 1 < n {
            (2 * i + 2, 2 * i + 3)
        } else {
            (1, 0) // the half twist
        };
        m.triangles.push([a, c, b]);
        m.triangles.push([b, c, d]);
    }
    assert!(
        err(&m).starts_with("the surface is not orientable"),
        "{}",
        err(&m)
    );
}

#[test]
fn an_inverted_triangle_is_refused() {
    let mut m = cylinder_mesh(12, 6, 0.0, 0);
    m.triangles[17].swap(0, 1);
    assert!(
        err(&m).starts_with(
            "1 triangle(s) are inverted against their neighbours (the first: triangle 17)"
        ),
        "{}",
        err(&m)
    );
}

#[test]
fn two_components_are_refused() {
    let a = cylinder_mesh(8, 3, 0.0, 0);
    let mut m = a.clone();
    let off = m.vertices.len();
    m.vertices
        .extend(a.vertices.iter().map(|p| [p[0] + 10.0, p[1], p[2]]));
    m.triangles
        .extend(a.triangles.iter().map(|t| t.map(|v| v + off)));
    m.triangles.pop();
    assert!(
        err(&m).starts_with("the mesh has 2 connected components (triangles in each: [32, 31])"),
        "{}",
        err(&m)
    );
}

#[test]
fn closed_surfaces_cups_and_holes_are_not_tubes() {
    // A closed surface: the cylinder with both ends capped by a fan.
    let mut closed = cylinder_mesh(8, 3, 0.0, 0);
    let (b, t) = (closed.vertices.len(), closed.vertices.len() + 1);
    closed.vertices.push([0.0, 0.0, 0.0]);
    closed.vertices.push([0.0, 0.0, 9.0]);
    for i in 0..8 {
        closed.triangles.push([b, (i + 1) % 8, i]);
        closed.triangles.push([t, 16 + i, 16 + (i + 1) % 8]);
    }
    assert!(
        err(&closed).starts_with("not a tube: the surface is closed"),
        "{}",
        err(&closed)
    );
    // A cup: one end capped.
    let mut cup = closed.clone();
    cup.triangles.retain(|tri| !tri.contains(&t));
    assert!(
        err(&cup).starts_with("not a tube: the surface has one opening"),
        "{}",
        err(&cup)
    );
    // A hole in the wall.
    let mut holed = cylinder_mesh(12, 6, 0.0, 0);
    holed.triangles.remove(30);
    let e = err(&holed);
    assert!(
        e.starts_with("not a tube: the surface has 3 openings"),
        "{e}"
    );
}

#[test]
fn a_tube_with_a_handle_is_refused() {
    // A torus with two quads removed: two openings, Euler characteristic −2.
    let (n, k) = (16, 8);
    let mut m = TriMesh::default();
    for i in 0..n {
        for j in 0..k {
            let (s, t) = (
                2.0 * PI * i as f64 / n as f64,
                2.0 * PI * j as f64 / k as f64,
            );
            let r = 3.0 + t.cos();
            m.vertices.push([r * s.cos(), r * s.sin(), t.sin()]);
        }
    }
    let id = |i: usize, j: usize| (i % n) * k + (j % k);
    for i in 0..n {
        for j in 0..k {
            if (i, j) == (0, 0) || (i, j) == (8, 4) {
                continue;
            }
            m.triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            m.triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    assert!(
        err(&m).contains("the Euler characteristic is -2"),
        "{}",
        err(&m)
    );
}

#[test]
fn a_straight_tube_needs_a_landmark_and_the_landmark_must_be_off_axis() {
    let m = cylinder_mesh(16, 9, 0.0, 0);
    let e = MeshSurface::new(&m, &MeshOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("the tube's centreline is straight"), "{e}");
    assert!(e.contains("geometry.angle_origin_cm"), "{e}");
    let e = MeshSurface::new(&m, &plain([0.0, 0.0, 4.0]))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("geometry.angle_origin_cm lies on the centreline"),
        "{e}"
    );
}

#[test]
fn a_mesh_coarser_than_the_grid_is_refused() {
    let s = MeshSurface::new(&cylinder_mesh(16, 9, 0.0, 0), &plain([10.0, 0.0, 4.5])).unwrap();
    let edge = s.report().median_edge_cm;
    assert!(s.check_spacing(edge).is_ok());
    let e = s.check_spacing(edge / 2.0).unwrap_err().to_string();
    assert!(
        e.starts_with("the mesh is too coarse for the grid: its median edge is"),
        "{e}"
    );
}
