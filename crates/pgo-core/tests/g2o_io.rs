//! g2o reading and writing: exact parses, round trips, every malformed-input error, the
//! positive-definiteness repair, the initial guess of edges-only files and the real datasets.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Matrix2, Matrix3, Matrix6, Point2, Vector2, Vector3};
use pgo_core::g2o::{
    Dimension, Edge, EdgeKind, G2oError, G2oErrorKind, G2oFileError, G2oGraph, InitialGuess,
    QuaternionSemantics, ReadOptions, Vertex, VertexRole, complete_initial_guess, read_g2o,
    read_g2o_file, to_g2o_string, write_g2o,
};
use proptest::prelude::*;
use slam_core::{LieGroup, Se2, Se3, So3};
use slam_testkit::strategies::{se2, se3, vector2};

// ---------------------------------------------------------------------------------------------
// helpers

fn read(text: &str) -> Result<G2oGraph, G2oError> {
    read_g2o(text, &ReadOptions::default())
}

fn read_ok(text: &str) -> G2oGraph {
    match read(text) {
        Ok(graph) => graph,
        Err(e) => panic!("unexpected error: {e}"),
    }
}

fn read_err(text: &str) -> G2oError {
    match read(text) {
        Ok(graph) => panic!("expected an error, got {graph:?}"),
        Err(e) => e,
    }
}

fn se2_close(a: &Se2, b: &Se2, tol: f64) -> bool {
    (a.translation() - b.translation()).amax() <= tol
        && (a.rotation().cos() - b.rotation().cos()).abs() <= tol
        && (a.rotation().sin() - b.rotation().sin()).abs() <= tol
}

fn se3_close(a: &Se3, b: &Se3, tol: f64) -> bool {
    (a.translation() - b.translation()).amax() <= tol
        && (a.rotation().matrix() - b.rotation().matrix()).amax() <= tol
}

/// Asserts that `b` equals `a` with poses to `tol` and information matrices exactly (line
/// numbers are not compared).
fn assert_same_graph(a: &G2oGraph, b: &G2oGraph, tol: f64) {
    assert_eq!(a.dimension, b.dimension);
    assert_eq!(a.quaternion_semantics, b.quaternion_semantics);
    assert_eq!(a.fixed, b.fixed);
    assert_eq!(a.vertices.len(), b.vertices.len());
    for ((ia, va), (ib, vb)) in a.vertices.iter().zip(&b.vertices) {
        assert_eq!(ia, ib);
        match (va, vb) {
            (Vertex::Se2(x), Vertex::Se2(y)) => assert!(se2_close(x, y, tol), "{x:?} vs {y:?}"),
            (Vertex::Se3(x), Vertex::Se3(y)) => assert!(se3_close(x, y, tol), "{x:?} vs {y:?}"),
            (Vertex::PointXy(x), Vertex::PointXy(y)) => assert_eq!(x, y),
            _ => panic!("vertex {ia}: {va:?} vs {vb:?}"),
        }
    }
    assert_eq!(a.edges.len(), b.edges.len());
    for (ea, eb) in a.edges.iter().zip(&b.edges) {
        match (&ea.kind, &eb.kind) {
            (
                EdgeKind::Se2 { from: f1, to: t1, measurement: m1, information: i1 },
                EdgeKind::Se2 { from: f2, to: t2, measurement: m2, information: i2 },
            ) => {
                assert_eq!((f1, t1), (f2, t2));
                assert!(se2_close(m1, m2, tol), "{m1:?} vs {m2:?}");
                assert_eq!(i1, i2);
            }
            (
                EdgeKind::Se3 { from: f1, to: t1, measurement: m1, information: i1 },
                EdgeKind::Se3 { from: f2, to: t2, measurement: m2, information: i2 },
            ) => {
                assert_eq!((f1, t1), (f2, t2));
                assert!(se3_close(m1, m2, tol), "{m1:?} vs {m2:?}");
                assert_eq!(i1, i2);
            }
            (
                EdgeKind::Se2Xy { pose: p1, point: q1, measurement: m1, information: i1 },
                EdgeKind::Se2Xy { pose: p2, point: q2, measurement: m2, information: i2 },
            ) => {
                assert_eq!((p1, q1), (p2, q2));
                assert_eq!(m1, m2);
                assert_eq!(i1, i2);
            }
            (x, y) => panic!("edge {x:?} vs {y:?}"),
        }
    }
}

fn round_trip(graph: &G2oGraph) -> G2oGraph {
    let text = to_g2o_string(graph);
    let options =
        ReadOptions { quaternion_semantics: graph.quaternion_semantics, repair_non_pd: false };
    match read_g2o(&text, &options) {
        Ok(g) => g,
        Err(e) => panic!("written graph does not read back: {e}\n{text}"),
    }
}

// ---------------------------------------------------------------------------------------------
// exact parses

const FILE_2D: &str = "\
# a small planar graph
VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1.5 -0.25 0.5

VERTEX_XY 7 3.25 4.5
VERTEX_POINT_XY 8 -1 2\r
FIX 0
   # indented comment
EDGE_SE2 0 1 1.5 -0.25 0.5 11 12 13 22 23 33 # trailing comment
EDGE_SE2_XY 1 7 0.75 1.25 5 0.5 6
EDGE_SE2_POINT_XY 0 8 -1 2 7 -0.25 8
";

#[test]
fn parses_a_2d_file_exactly() {
    let g = read_ok(FILE_2D);
    assert_eq!(g.dimension, Dimension::Two);
    assert_eq!(g.vertices.len(), 4);
    assert_eq!(g.n_poses(), 2);
    assert_eq!(g.n_landmarks(), 2);
    assert_eq!(g.fixed.iter().copied().collect::<Vec<_>>(), vec![0]);
    assert_eq!(g.pd_repairs, 0);
    assert_eq!(g.vertices[&0], Vertex::Se2(Se2::new(0.0, 0.0, 0.0)));
    assert_eq!(g.vertices[&1], Vertex::Se2(Se2::new(1.5, -0.25, 0.5)));
    assert_eq!(g.vertices[&7], Vertex::PointXy(Vector2::new(3.25, 4.5)));
    assert_eq!(g.vertices[&8], Vertex::PointXy(Vector2::new(-1.0, 2.0)));

    assert_eq!(g.edges.len(), 3);
    assert_eq!(g.edges[0].line, 9);
    let EdgeKind::Se2 { from, to, measurement, information } = g.edges[0].kind else {
        panic!("{:?}", g.edges[0]);
    };
    assert_eq!((from, to), (0, 1));
    assert_eq!(measurement, Se2::new(1.5, -0.25, 0.5));
    // Upper triangle row-major in (x, y, θ): I11 I12 I13 I22 I23 I33.
    let expected = Matrix3::new(11.0, 12.0, 13.0, 12.0, 22.0, 23.0, 13.0, 23.0, 33.0);
    for i in 0..3 {
        for j in 0..3 {
            assert_eq!(information[(i, j)], expected[(i, j)], "({i}, {j})");
        }
    }
    assert_eq!(g.edges[1].line, 10);
    let EdgeKind::Se2Xy { pose, point, measurement, information } = g.edges[1].kind else {
        panic!("{:?}", g.edges[1]);
    };
    assert_eq!((pose, point), (1, 7));
    assert_eq!(measurement, Vector2::new(0.75, 1.25));
    assert_eq!(information, Matrix2::new(5.0, 0.5, 0.5, 6.0));
    let EdgeKind::Se2Xy { pose, point, measurement, information } = g.edges[2].kind else {
        panic!("{:?}", g.edges[2]);
    };
    assert_eq!((pose, point), (0, 8));
    assert_eq!(measurement, Vector2::new(-1.0, 2.0));
    assert_eq!(information, Matrix2::new(7.0, -0.25, -0.25, 8.0));
}

/// 21 upper-triangle values in the file's (x, y, z, qx, qy, qz) order: diagonal 100.5 … 600.5,
/// off-diagonal `M_ij = (i+1) + (j+1)/10` (diagonally dominant, so positive definite).
const INFO_3D: &str = "100.5 1.2 1.3 1.4 1.5 1.6 200.5 2.3 2.4 2.5 2.6 300.5 3.4 3.5 3.6 \
                       400.5 4.5 4.6 500.5 5.6 600.5";

fn file_3d() -> String {
    format!(
        "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n\
         VERTEX_SE3:QUAT 1 1 2 3 0 0 0 2\n\
         EDGE_SE3:QUAT 0 1 1 2 3 0 0 0.6 0.8 {INFO_3D}\n\
         FIX 0\n"
    )
}

#[test]
fn parses_a_3d_file_with_the_gtsam_permutation() {
    let g = read_ok(&file_3d());
    assert_eq!(g.dimension, Dimension::Three);
    assert_eq!(g.quaternion_semantics, QuaternionSemantics::Gtsam);
    assert_eq!(g.vertices[&0], Vertex::Se3(Se3::identity()));
    // The non-unit quaternion (0, 0, 0, 2) is normalised to the identity.
    let Vertex::Se3(x1) = g.vertices[&1] else { panic!() };
    assert_eq!(*x1.translation(), Vector3::new(1.0, 2.0, 3.0));
    assert_eq!(*x1.rotation().matrix(), *So3::identity().matrix());
    let EdgeKind::Se3 { from, to, measurement, information } = g.edges[0].kind else {
        panic!("{:?}", g.edges[0]);
    };
    assert_eq!((from, to), (0, 1));
    assert_eq!(*measurement.translation(), Vector3::new(1.0, 2.0, 3.0));
    // (qx, qy, qz, qw) = (0, 0, 0.6, 0.8): a rotation about z by 2·atan2(0.6, 0.8).
    let expected_rotation = So3::rz(2.0 * 0.6f64.atan2(0.8));
    assert!((measurement.rotation().matrix() - expected_rotation.matrix()).amax() < 1e-15);
    // Our order [φx φy φz tx ty tz] is the file's [qx qy qz x y z]; nothing is rescaled.
    #[rustfmt::skip]
    let expected = Matrix6::from_row_slice(&[
        400.5, 4.5,   4.6,   1.4,   2.4,   3.4,
        4.5,   500.5, 5.6,   1.5,   2.5,   3.5,
        4.6,   5.6,   600.5, 1.6,   2.6,   3.6,
        1.4,   1.5,   1.6,   100.5, 1.2,   1.3,
        2.4,   2.5,   2.6,   1.2,   200.5, 2.3,
        3.4,   3.5,   3.6,   1.3,   2.3,   300.5,
    ]);
    for i in 0..6 {
        for j in 0..6 {
            assert_eq!(information[(i, j)], expected[(i, j)], "({i}, {j})");
        }
    }
}

#[test]
fn parses_a_3d_file_with_g2o_semantics() {
    let options =
        ReadOptions { quaternion_semantics: QuaternionSemantics::G2o, ..Default::default() };
    let g = read_g2o(&file_3d(), &options).unwrap();
    assert_eq!(g.quaternion_semantics, QuaternionSemantics::G2o);
    let EdgeKind::Se3 { information, .. } = g.edges[0].kind else { panic!() };
    // Ω_φφ = M_qq / 4, Ω_φt = M_qt / 2, Ω_tt = M_tt.
    #[rustfmt::skip]
    let expected = Matrix6::from_row_slice(&[
        100.125, 1.125,   1.15,    0.7,   1.2,   1.7,
        1.125,   125.125, 1.4,     0.75,  1.25,  1.75,
        1.15,    1.4,     150.125, 0.8,   1.3,   1.8,
        0.7,     0.75,    0.8,     100.5, 1.2,   1.3,
        1.2,     1.25,    1.3,     1.2,   200.5, 2.3,
        1.7,     1.75,    1.8,     1.3,   2.3,   300.5,
    ]);
    for i in 0..6 {
        for j in 0..6 {
            assert_eq!(information[(i, j)], expected[(i, j)], "({i}, {j})");
        }
    }
    // Written back, the file's values reappear unchanged.
    let text = to_g2o_string(&g);
    let edge_line = text.lines().find(|l| l.starts_with("EDGE_SE3:QUAT")).unwrap();
    let info: Vec<&str> = edge_line.split_ascii_whitespace().skip(10).collect();
    assert_eq!(info.join(" "), INFO_3D.split_ascii_whitespace().collect::<Vec<_>>().join(" "));
}

#[test]
fn writes_the_documented_format() {
    let g = read_ok(FILE_2D);
    let text = to_g2o_string(&g);
    let expected = "\
VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1.5 -0.25 0.5
VERTEX_XY 7 3.25 4.5
VERTEX_XY 8 -1 2
FIX 0
EDGE_SE2 0 1 1.5 -0.25 0.5 11 12 13 22 23 33
EDGE_SE2_XY 1 7 0.75 1.25 5 0.5 6
EDGE_SE2_XY 0 8 -1 2 7 -0.25 8
";
    assert_eq!(text, expected);
    let mut bytes = Vec::new();
    write_g2o(&g, &mut bytes).unwrap();
    assert_eq!(String::from_utf8(bytes).unwrap(), expected);

    // Quaternions are written qx qy qz qw with qw ≥ 0 (here from a rotation by 3 rad about x,
    // whose quaternion may come out with either sign).
    let mut g3 = G2oGraph::new(Dimension::Three, QuaternionSemantics::Gtsam);
    g3.set_vertex(4, Vertex::Se3(Se3::new(So3::rx(3.0), Vector3::new(1e-7, 2e20, -0.5))));
    let text = to_g2o_string(&g3);
    let fields: Vec<f64> =
        text.split_ascii_whitespace().skip(2).map(|f| f.parse().unwrap()).collect();
    assert!(fields[6] >= 0.0, "{text}");
    assert!(text.starts_with("VERTEX_SE3:QUAT 4 1e-7 2e20 -0.5 "), "{text}");
    assert!((fields[3] - 1.5f64.sin()).abs() < 1e-15 && fields[4] == 0.0 && fields[5] == 0.0);
}

#[test]
fn set_vertex_updates_what_is_written() {
    let mut g = read_ok(FILE_2D);
    let old = g.set_vertex(1, Vertex::Se2(Se2::new(2.0, 3.0, -1.0)));
    assert_eq!(old, Some(Vertex::Se2(Se2::new(1.5, -0.25, 0.5))));
    let back = round_trip(&g);
    assert!(se2_close(back.vertices[&1].as_se2().unwrap(), &Se2::new(2.0, 3.0, -1.0), 1e-15));
}

// ---------------------------------------------------------------------------------------------
// round trips

#[test]
fn round_trips_hand_written_graphs() {
    let g = read_ok(FILE_2D);
    assert_same_graph(&g, &round_trip(&g), 1e-15);
    for semantics in [QuaternionSemantics::Gtsam, QuaternionSemantics::G2o] {
        let options = ReadOptions { quaternion_semantics: semantics, ..Default::default() };
        let g = read_g2o(&file_3d(), &options).unwrap();
        assert_same_graph(&g, &round_trip(&g), 1e-15);
    }
}

/// A diagonally dominant (hence positive-definite) symmetric matrix.
fn dominant<const D: usize>(diag: &[f64], off: &[f64]) -> nalgebra::SMatrix<f64, D, D> {
    let mut m = nalgebra::SMatrix::<f64, D, D>::zeros();
    let mut k = 0;
    for i in 0..D {
        m[(i, i)] = diag[i];
        for j in i + 1..D {
            m[(i, j)] = off[k];
            m[(j, i)] = off[k];
            k += 1;
        }
    }
    m
}

fn pick(ids: &[u32], index: &prop::sample::Index) -> u32 {
    ids[index.index(ids.len())]
}

/// Two different ids of `ids` (which has at least two).
fn pick_pair(ids: &[u32], a: &prop::sample::Index, b: &prop::sample::Index) -> (u32, u32) {
    let i = a.index(ids.len());
    let mut j = b.index(ids.len());
    if i == j {
        j = (j + 1) % ids.len();
    }
    (ids[i], ids[j])
}

type Se2EdgeInput = (prop::sample::Index, prop::sample::Index, Se2, Vec<f64>, Vec<f64>);
type XyEdgeInput = (prop::sample::Index, prop::sample::Index, Vector2<f64>, Vec<f64>, f64);
type Se3EdgeInput = (prop::sample::Index, prop::sample::Index, Se3, Vec<f64>, Vec<f64>);

fn graph_2d() -> impl Strategy<Value = G2oGraph> {
    let edge = (
        any::<prop::sample::Index>(),
        any::<prop::sample::Index>(),
        se2(50.0),
        prop::collection::vec(5.0..1e4f64, 3),
        prop::collection::vec(-1.0..1.0f64, 3),
    );
    let xy_edge = (
        any::<prop::sample::Index>(),
        any::<prop::sample::Index>(),
        vector2(20.0),
        prop::collection::vec(5.0..1e3f64, 2),
        -1.0..1.0f64,
    );
    (
        prop::collection::btree_map(0u32..10_000, se2(100.0), 2..8),
        prop::collection::btree_map(10_000u32..20_000, vector2(100.0), 0..4),
        prop::collection::vec(edge, 1..12),
        prop::collection::vec(xy_edge, 0..6),
        prop::collection::vec(any::<prop::sample::Index>(), 0..3),
    )
        .prop_map(|(poses, points, edges, xy_edges, fixed)| {
            build_2d(poses, points, edges, xy_edges, fixed)
        })
}

fn build_2d(
    poses: BTreeMap<u32, Se2>,
    points: BTreeMap<u32, Vector2<f64>>,
    edges: Vec<Se2EdgeInput>,
    xy_edges: Vec<XyEdgeInput>,
    fixed: Vec<prop::sample::Index>,
) -> G2oGraph {
    let mut g = G2oGraph::new(Dimension::Two, QuaternionSemantics::Gtsam);
    let pose_ids: Vec<u32> = poses.keys().copied().collect();
    let point_ids: Vec<u32> = points.keys().copied().collect();
    for (id, p) in poses {
        g.set_vertex(id, Vertex::Se2(p));
    }
    for (id, p) in points {
        g.set_vertex(id, Vertex::PointXy(p));
    }
    for (a, b, measurement, diag, off) in edges {
        let (from, to) = pick_pair(&pose_ids, &a, &b);
        let information = dominant::<3>(&diag, &off);
        g.edges.push(Edge { line: 0, kind: EdgeKind::Se2 { from, to, measurement, information } });
    }
    if !point_ids.is_empty() {
        for (a, b, measurement, diag, off) in xy_edges {
            let (pose, point) = (pick(&pose_ids, &a), pick(&point_ids, &b));
            let information = dominant::<2>(&diag, &[off]);
            let kind = EdgeKind::Se2Xy { pose, point, measurement, information };
            g.edges.push(Edge { line: 0, kind });
        }
    }
    for f in fixed {
        g.fixed.insert(pick(&pose_ids, &f));
    }
    g
}

fn graph_3d() -> impl Strategy<Value = G2oGraph> {
    let edge = (
        any::<prop::sample::Index>(),
        any::<prop::sample::Index>(),
        se3(50.0),
        prop::collection::vec(20.0..1e4f64, 6),
        prop::collection::vec(-1.0..1.0f64, 15),
    );
    (
        prop::collection::btree_map(0u32..10_000, se3(100.0), 2..8),
        prop::collection::vec(edge, 1..12),
        prop::collection::vec(any::<prop::sample::Index>(), 0..3),
        any::<bool>(),
    )
        .prop_map(|(poses, edges, fixed, g2o_semantics)| {
            build_3d(poses, edges, fixed, g2o_semantics)
        })
}

fn build_3d(
    poses: BTreeMap<u32, Se3>,
    edges: Vec<Se3EdgeInput>,
    fixed: Vec<prop::sample::Index>,
    g2o_semantics: bool,
) -> G2oGraph {
    let semantics =
        if g2o_semantics { QuaternionSemantics::G2o } else { QuaternionSemantics::Gtsam };
    let mut g = G2oGraph::new(Dimension::Three, semantics);
    let pose_ids: Vec<u32> = poses.keys().copied().collect();
    for (id, p) in poses {
        g.set_vertex(id, Vertex::Se3(p));
    }
    for (a, b, measurement, diag, off) in edges {
        let (from, to) = pick_pair(&pose_ids, &a, &b);
        let information = dominant::<6>(&diag, &off);
        g.edges.push(Edge { line: 0, kind: EdgeKind::Se3 { from, to, measurement, information } });
    }
    for f in fixed {
        g.fixed.insert(pick(&pose_ids, &f));
    }
    g
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(256))]

    #[test]
    fn random_2d_graphs_round_trip(g in graph_2d()) {
        assert_same_graph(&g, &round_trip(&g), 1e-15);
    }

    #[test]
    fn random_3d_graphs_round_trip(g in graph_3d()) {
        assert_same_graph(&g, &round_trip(&g), 1e-15);
    }
}

// ---------------------------------------------------------------------------------------------
// malformed input: one test per error kind

#[test]
fn error_display_names_the_line() {
    let e = read_err("VERTEX_SE2 0 0 0 0\n\n\nVERTEX_SE2 1 0 zz 0\n");
    assert_eq!(e.line, 4);
    assert_eq!(e.to_string(), "line 4: VERTEX_SE2 field `y` is `zz`, which is not a number");
}

#[test]
fn unknown_token() {
    let e = read_err("VERTEX_SE2 0 0 0 0\nVERTEX_TRACKXYZ 1 0 0 0\n");
    assert_eq!(e.line, 2);
    assert_eq!(e.kind, G2oErrorKind::UnknownToken { token: "VERTEX_TRACKXYZ".into() });
    // Tokens are case-sensitive, as in g2o.
    let e = read_err("vertex_se2 0 0 0 0\n");
    assert_eq!(e.line, 1);
    assert!(matches!(e.kind, G2oErrorKind::UnknownToken { .. }));
}

#[test]
fn too_few_fields() {
    let e = read_err("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0\n");
    assert_eq!(e.line, 2);
    assert_eq!(e.kind, G2oErrorKind::TooFewFields { token: "EDGE_SE2", expected: 11, found: 10 });
    let e = read_err("VERTEX_SE2 0 0 0 0\nFIX\n");
    assert_eq!(e.line, 2);
    assert_eq!(e.kind, G2oErrorKind::TooFewFields { token: "FIX", expected: 1, found: 0 });
}

#[test]
fn too_many_fields() {
    let e = read_err("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1 5\n");
    assert_eq!(e.line, 1);
    assert_eq!(
        e.kind,
        G2oErrorKind::TooManyFields { token: "VERTEX_SE3:QUAT", expected: 8, found: 9 }
    );
}

#[test]
fn unparsable_number() {
    let e = read_err("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1,5\n");
    assert_eq!(e.line, 3);
    assert_eq!(
        e.kind,
        G2oErrorKind::BadNumber { token: "EDGE_SE2", field: "I33", text: "1,5".into() }
    );
}

#[test]
fn non_finite_number() {
    for (text, value) in
        [("nan", "nan"), ("inf", "inf"), ("-infinity", "-infinity"), ("1e999", "1e999")]
    {
        let e = read_err(&format!("VERTEX_XY 3 {text} 0\n"));
        assert_eq!(e.line, 1);
        assert_eq!(
            e.kind,
            G2oErrorKind::NonFinite { token: "VERTEX_XY", field: "x", text: value.into() }
        );
    }
}

#[test]
fn invalid_id() {
    for id in ["-1", "4294967296", "1.5", "x"] {
        let e = read_err(&format!("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 {id} 0 0 0\n"));
        assert_eq!(e.line, 2);
        assert_eq!(
            e.kind,
            G2oErrorKind::InvalidId { token: "VERTEX_SE2", field: "id", text: id.into() }
        );
    }
    let g = read_ok("VERTEX_SE2 4294967295 0 0 0\n");
    assert!(g.vertices.contains_key(&u32::MAX));
    let e = read_err("VERTEX_SE2 0 0 0 0\nFIX 0 -2\n");
    assert_eq!(e.line, 2);
    assert_eq!(e.kind, G2oErrorKind::InvalidId { token: "FIX", field: "id", text: "-2".into() });
}

#[test]
fn bad_quaternion() {
    let e = read_err("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_SE3:QUAT 1 1 2 3 0 0 0 0\n");
    assert_eq!(e.line, 2);
    assert_eq!(
        e.kind,
        G2oErrorKind::BadQuaternion { token: "VERTEX_SE3:QUAT", x: 0.0, y: 0.0, z: 0.0, w: 0.0 }
    );
    let e = read_err(&format!("EDGE_SE3:QUAT 0 1 1 2 3 0 0 0 0 {INFO_3D}\n"));
    assert_eq!(e.line, 1);
    assert!(matches!(e.kind, G2oErrorKind::BadQuaternion { token: "EDGE_SE3:QUAT", .. }));
}

#[test]
fn duplicate_vertex() {
    let e = read_err("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\nVERTEX_XY 1 0 0\n");
    assert_eq!(e.line, 3);
    assert_eq!(e.kind, G2oErrorKind::DuplicateVertex { id: 1, first_line: 2 });
}

#[test]
fn vertex_type_mismatch() {
    let e = read_err("VERTEX_SE2 0 0 0 0\nVERTEX_XY 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n");
    assert_eq!(e.line, 3);
    assert_eq!(
        e.kind,
        G2oErrorKind::VertexTypeMismatch {
            token: "EDGE_SE2",
            id: 1,
            expected: VertexRole::Se2Pose,
            found: VertexRole::PointXy,
            other_line: 2,
        }
    );
    // Without vertices, the first use of an id fixes its role.
    let e = read_err("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2_XY 0 1 1 1 1 0 1\n");
    assert_eq!(e.line, 2);
    assert_eq!(
        e.kind,
        G2oErrorKind::VertexTypeMismatch {
            token: "EDGE_SE2_XY",
            id: 1,
            expected: VertexRole::PointXy,
            found: VertexRole::Se2Pose,
            other_line: 1,
        }
    );
}

#[test]
fn mixed_dimensions() {
    let e = read_err("VERTEX_SE2 0 0 0 0\n# 3-D from here\nVERTEX_SE3:QUAT 1 0 0 0 0 0 0 1\n");
    assert_eq!(e.line, 3);
    assert_eq!(
        e.kind,
        G2oErrorKind::MixedDimensions {
            token: "VERTEX_SE3:QUAT",
            this_dimension: 3,
            first_line: 1,
            first_token: "VERTEX_SE2",
            first_dimension: 2,
        }
    );
}

#[test]
fn non_positive_definite_information() {
    // Eigenvalues of [[1, 2], [2, 1]] ⊕ [1]: −1, 1, 3.
    let text = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 2 0 1 0 1\n";
    let e = read_err(text);
    assert_eq!(e.line, 3);
    let G2oErrorKind::NonPositiveDefinite { smallest, largest } = e.kind else { panic!("{e}") };
    assert!((smallest + 1.0).abs() < 1e-14 && (largest - 3.0).abs() < 1e-14, "{e}");
    assert!(e.to_string().contains("smallest eigenvalue -1"), "{e}");

    // With the repair: eigenvalues clamped to max(λ, 1e-9 λ_max), counted.
    let options = ReadOptions { repair_non_pd: true, ..Default::default() };
    let g = read_g2o(text, &options).unwrap();
    assert_eq!(g.pd_repairs, 1);
    let EdgeKind::Se2 { information, .. } = g.edges[0].kind else { panic!() };
    let floor = 3e-9;
    let expected = Matrix3::new(
        1.5 + floor / 2.0,
        1.5 - floor / 2.0,
        0.0,
        1.5 - floor / 2.0,
        1.5 + floor / 2.0,
        0.0,
        0.0,
        0.0,
        1.0,
    );
    assert!((information - expected).amax() < 1e-14, "{information}");
    assert_eq!(information, information.transpose());
    let eigen = information.symmetric_eigenvalues();
    assert!(eigen.min() > 1e-12 * eigen.max());
    // The repaired graph is written and read back without a repair.
    let back = round_trip(&g);
    assert_eq!(back.pd_repairs, 0);
    assert_same_graph(&g, &back, 1e-15);

    // 3-D (checked in our tangent order) and 2-D landmark edges too; PD ones are untouched.
    let text3 = format!(
        "EDGE_SE3:QUAT 0 1 1 2 3 0 0 0 1 {INFO_3D}\n\
         EDGE_SE3:QUAT 1 2 1 2 3 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 -1 0 0 1 0 1\n"
    );
    let e = read_err(&text3);
    assert_eq!(e.line, 2);
    assert!(
        matches!(e.kind, G2oErrorKind::NonPositiveDefinite { smallest, .. } if smallest == -1.0)
    );
    let g = read_g2o(&text3, &options).unwrap();
    assert_eq!(g.pd_repairs, 1);
    let e = read_err("EDGE_SE2_XY 0 1 1 1 1 0 0\n");
    assert_eq!(e.line, 1);
    assert!(
        matches!(e.kind, G2oErrorKind::NonPositiveDefinite { smallest, largest } if smallest == 0.0 && largest == 1.0)
    );
    // A positive but numerically singular matrix (λ_min = 1e-13 λ_max) is rejected as well;
    // a weak one (1e-11) is kept.
    let e = read_err("EDGE_SE2_XY 0 1 1 1 1 0 1e-13\n");
    assert!(matches!(e.kind, G2oErrorKind::NonPositiveDefinite { .. }), "{e}");
    read_ok("EDGE_SE2_XY 0 1 1 1 1 0 1e-11\n");
}

#[test]
fn unrepairable_information() {
    let text = "EDGE_SE2 0 1 1 0 0 0 0 0 0 0 0\n";
    let e = read_err(text);
    assert!(matches!(e.kind, G2oErrorKind::NonPositiveDefinite { .. }));
    let options = ReadOptions { repair_non_pd: true, ..Default::default() };
    let e = read_g2o(text, &options).unwrap_err();
    assert_eq!(e.line, 1);
    assert_eq!(e.kind, G2oErrorKind::UnrepairableInformation { largest: 0.0 });
}

#[test]
fn dangling_id() {
    let e = read_err(
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n",
    );
    assert_eq!(e.line, 4);
    assert_eq!(e.kind, G2oErrorKind::DanglingId { token: "EDGE_SE2", id: 2 });
    let e = read_err("VERTEX_SE2 0 0 0 0\nFIX 0 5\n");
    assert_eq!(e.line, 2);
    assert_eq!(e.kind, G2oErrorKind::DanglingId { token: "FIX", id: 5 });
    // Edges only: no vertex is dangling, but FIX must name an id of an edge.
    let g = read_ok("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nFIX 0\n");
    assert!(g.vertices.is_empty());
    let e = read_err("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nFIX 9\n");
    assert_eq!(e.line, 2);
    assert_eq!(e.kind, G2oErrorKind::DanglingId { token: "FIX", id: 9 });
}

#[test]
fn self_loop() {
    let e = read_err("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 0 1 0 0 1 0 0 1 0 1\n");
    assert_eq!(e.line, 2);
    assert_eq!(e.kind, G2oErrorKind::SelfLoop { token: "EDGE_SE2", id: 0 });
}

#[test]
fn empty_file() {
    let e = read_err("# nothing\n\n");
    assert_eq!(e.line, 2);
    assert_eq!(e.kind, G2oErrorKind::Empty);
    assert_eq!(read_err("").line, 0);
}

#[test]
fn unreadable_file() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/no-such-file.g2o");
    let e = read_g2o_file(&path, &ReadOptions::default()).unwrap_err();
    assert!(matches!(e, G2oFileError::Io { .. }), "{e}");
    assert!(e.to_string().contains("no-such-file.g2o"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// initial guess

fn se2_edge(from: u32, to: u32, z: Se2) -> String {
    let v = z.to_xytheta();
    format!("EDGE_SE2 {from} {to} {} {} {} 1 0 0 1 0 1\n", v.x, v.y, v.z)
}

#[test]
fn edges_only_chain() {
    let z01 = Se2::new(1.0, 0.5, 0.3);
    let z12 = Se2::new(0.7, -0.2, -1.1);
    let z02 = Se2::new(1.5, 0.5, -0.7); // a loop closure: not used for the guess
    let text = [se2_edge(0, 1, z01), se2_edge(0, 2, z02), se2_edge(1, 2, z12)].concat();
    let mut g = read_ok(&text);
    let report = complete_initial_guess(&mut g).unwrap();
    assert_eq!(report, InitialGuess { poses_from_odometry: 3, ..InitialGuess::default() });
    // Exact: the same compositions in the same order, of the measurements as read.
    let z = |i: usize| match g.edges[i].kind {
        EdgeKind::Se2 { measurement, .. } => measurement,
        _ => unreachable!(),
    };
    let x1 = Se2::identity().compose(&z(0));
    let x2 = x1.compose(&z(2));
    assert_eq!(g.vertices[&0], Vertex::Se2(Se2::identity()));
    assert_eq!(g.vertices[&1], Vertex::Se2(x1));
    assert_eq!(g.vertices[&2], Vertex::Se2(x2));
    // Complete graphs are left alone.
    let before = g.clone();
    let report = complete_initial_guess(&mut g).unwrap();
    assert_eq!(report, InitialGuess { poses_from_file: 3, ..InitialGuess::default() });
    assert_eq!(g, before);
}

#[test]
fn broken_chain_falls_back_to_breadth_first_tree() {
    // Poses 10..=14; the chain 10 → 11 holds, 11 → 12 is missing, 13 → 14 holds.
    // Edges in file order: 10→11, 13→14, 11→13, 12→13 (to be traversed backwards), 10→13.
    let z_10_11 = Se2::new(1.0, 0.0, 0.1);
    let z_13_14 = Se2::new(0.5, 0.5, 0.2);
    let z_11_13 = Se2::new(2.0, 0.1, 0.3);
    let z_12_13 = Se2::new(1.0, -0.1, 0.4);
    let z_10_13 = Se2::new(3.0, 0.2, 0.5);
    let text = [
        se2_edge(10, 11, z_10_11),
        se2_edge(13, 14, z_13_14),
        se2_edge(11, 13, z_11_13),
        se2_edge(12, 13, z_12_13),
        se2_edge(10, 13, z_10_13),
    ]
    .concat();
    let mut g = read_ok(&text);
    let report = complete_initial_guess(&mut g).unwrap();
    // 10 (at the origin) and 11 by the chain. The tree from 10 visits its neighbours in
    // ascending id: 11 (known), then 13 through 10→13, whose chain gives 14. From 11 nothing is
    // new; from 13 (neighbours 10, 11, 12, 14) pose 12 is reached through 12→13 backwards.
    assert_eq!(
        report,
        InitialGuess { poses_from_odometry: 3, poses_from_spanning_tree: 2, ..Default::default() }
    );
    let read_z = |i: usize| match g.edges[i].kind {
        EdgeKind::Se2 { measurement, .. } => measurement,
        _ => unreachable!(),
    };
    let (z_10_11, z_13_14, z_12_13, z_10_13) = (read_z(0), read_z(1), read_z(3), read_z(4));
    let x10 = Se2::identity();
    let x11 = x10.compose(&z_10_11);
    let x13 = x10.compose(&z_10_13);
    let x14 = x13.compose(&z_13_14);
    let x12 = x13.compose(&z_12_13.inverse());
    for (id, x) in [(10, x10), (11, x11), (12, x12), (13, x13), (14, x14)] {
        assert_eq!(g.vertices[&id], Vertex::Se2(x), "pose {id}");
    }
}

#[test]
fn unreachable_pose_is_an_error() {
    let text = [
        se2_edge(0, 1, Se2::new(1.0, 0.0, 0.0)),
        se2_edge(5, 6, Se2::new(1.0, 0.0, 0.0)),
        se2_edge(1, 2, Se2::new(1.0, 0.0, 0.0)),
    ]
    .concat();
    let mut g = read_ok(&text);
    let e = complete_initial_guess(&mut g).unwrap_err();
    assert_eq!(e.line, 2);
    assert_eq!(e.kind, G2oErrorKind::Unreachable { id: 5, root: 0 });
    assert!(e.to_string().starts_with("line 2: pose 5 has no vertex"), "{e}");
}

#[test]
fn landmarks_start_at_their_first_observation() {
    let text = format!(
        "{}EDGE_SE2_XY 1 100 2 1 1 0 1\nEDGE_SE2_XY 0 100 9 9 1 0 1\n",
        se2_edge(0, 1, Se2::new(1.0, 2.0, 0.5))
    );
    let mut g = read_ok(&text);
    let report = complete_initial_guess(&mut g).unwrap();
    assert_eq!(
        report,
        InitialGuess {
            poses_from_odometry: 2,
            landmarks_from_observations: 1,
            ..Default::default()
        }
    );
    let x1 = *g.vertices[&1].as_se2().unwrap();
    let expected = x1.transform_point(&Point2::new(2.0, 1.0)).coords;
    assert_eq!(g.vertices[&100], Vertex::PointXy(expected));
}

#[test]
fn edges_only_3d_chain() {
    let text = format!(
        "EDGE_SE3:QUAT 0 1 1 2 3 0 0 0.6 0.8 {INFO_3D}\nEDGE_SE3:QUAT 2 1 0 1 0 0.6 0 0 0.8 {INFO_3D}\n"
    );
    let mut g = read_ok(&text);
    let report = complete_initial_guess(&mut g).unwrap();
    assert_eq!(
        report,
        InitialGuess { poses_from_odometry: 2, poses_from_spanning_tree: 1, ..Default::default() }
    );
    let z = |i: usize| match g.edges[i].kind {
        EdgeKind::Se3 { measurement, .. } => measurement,
        _ => unreachable!(),
    };
    let x1 = Se3::identity().compose(&z(0));
    let x2 = x1.compose(&z(1).inverse());
    assert_eq!(g.vertices[&1], Vertex::Se3(x1));
    assert_eq!(g.vertices[&2], Vertex::Se3(x2));
}

// ---------------------------------------------------------------------------------------------
// the real datasets

fn g2o_dir() -> Option<PathBuf> {
    let root = match std::env::var_os("SLAM_DATA") {
        Some(dir) => PathBuf::from(dir),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
    };
    let dir = root.join("g2o");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipping: no g2o datasets at {} (set SLAM_DATA)", dir.display());
        None
    }
}

fn g2o_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "g2o") {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

/// (file stem, poses, edges, whether the file has vertex lines).
const DATASETS: [(&str, usize, usize, bool); 11] = [
    ("M3500", 3500, 5453, true),
    ("manhattan", 3500, 5453, false),
    ("intel", 1728, 2512, true),
    ("CSAIL", 1045, 1172, false),
    ("MIT", 808, 827, true),
    ("kitti_00", 4541, 4677, false),
    ("sphere2500", 2500, 4949, true),
    ("parking-garage", 1661, 6275, true),
    ("torus3D", 5000, 9048, true),
    ("smallGrid3D", 125, 297, true),
    ("tinyGrid3D", 9, 11, true),
];

/// The largest deviation from a rotation among the vertices (`|c² + s² − 1|` in 2-D,
/// `max |RᵀR − I|` in 3-D).
fn rotation_drift(g: &G2oGraph) -> f64 {
    g.vertices
        .values()
        .map(|v| match v {
            Vertex::Se2(x) => (x.rotation().cos().hypot(x.rotation().sin()) - 1.0).abs(),
            Vertex::Se3(x) => {
                let r = x.rotation().matrix();
                (r.transpose() * r - Matrix3::identity()).amax()
            }
            Vertex::PointXy(_) => 0.0,
        })
        .fold(0.0, f64::max)
}

/// The smallest `λ_min / λ_max` over the information matrices.
fn min_ratio(g: &G2oGraph) -> f64 {
    fn ratio<const D: usize>(m: &nalgebra::SMatrix<f64, D, D>) -> f64 {
        let e = nalgebra::DMatrix::from_fn(D, D, |i, j| m[(i, j)]).symmetric_eigenvalues();
        e.min() / e.max()
    }
    g.edges
        .iter()
        .map(|e| match &e.kind {
            EdgeKind::Se2 { information, .. } => ratio(information),
            EdgeKind::Se3 { information, .. } => ratio(information),
            EdgeKind::Se2Xy { information, .. } => ratio(information),
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn parses_every_dataset() {
    let Some(dir) = g2o_dir() else { return };
    let files = g2o_files(&dir);
    for (stem, _, _, _) in DATASETS {
        assert!(
            files.iter().any(|f| f.file_stem().is_some_and(|s| s == stem)),
            "{stem}.g2o is missing under {}",
            dir.display()
        );
    }
    for path in &files {
        let mut g = read_g2o_file(path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let stem = path.file_stem().unwrap().to_string_lossy();
        let n_file_vertices = g.vertices.len();
        assert_eq!(g.pd_repairs, 0, "{stem}");
        println!("{stem}: smallest λ_min/λ_max of an information matrix {:e}", min_ratio(&g));
        // Every dataset round-trips as read.
        assert_same_graph(&g, &round_trip(&g), 1e-15);
        let report = complete_initial_guess(&mut g).unwrap_or_else(|e| panic!("{stem}: {e}"));
        println!(
            "{stem}: {n_file_vertices} vertices in the file, {} poses, {} edges, {report:?}",
            g.n_poses(),
            g.edges.len()
        );
        if let Some(&(_, poses, edges, has_vertices)) =
            DATASETS.iter().find(|(name, ..)| *name == stem)
        {
            assert_eq!(g.n_poses(), poses, "{stem}: poses");
            assert_eq!(g.edges.len(), edges, "{stem}: edges");
            assert_eq!(n_file_vertices > 0, has_vertices, "{stem}: vertex lines");
            if !has_vertices {
                // The odometry chain is complete in these files.
                assert_eq!(report.poses_from_odometry, poses, "{stem}");
            }
        }
        // With the guessed poses too; composing thousands of edges lets the rotations drift
        // from unit norm by round-off, which writing the angle (or quaternion) removes.
        let drift = rotation_drift(&g);
        println!("{stem}: max rotation round-off drift after the guess {drift:e}");
        assert_same_graph(&g, &round_trip(&g), 1e-15_f64.max(4.0 * drift));
    }
}

#[test]
fn parse_time_of_the_largest_dataset() {
    let Some(dir) = g2o_dir() else { return };
    let Some(largest) =
        g2o_files(&dir).into_iter().max_by_key(|p| std::fs::metadata(p).map_or(0, |m| m.len()))
    else {
        return;
    };
    let text = std::fs::read_to_string(&largest).unwrap();
    let mut times = Vec::new();
    for _ in 0..7 {
        let start = Instant::now();
        let g = read_g2o(&text, &ReadOptions::default()).unwrap();
        times.push(start.elapsed().as_secs_f64());
        assert!(!g.edges.is_empty());
    }
    times.sort_by(f64::total_cmp);
    println!(
        "parse of {} ({} lines, {} bytes): median {:.2} ms, min {:.2} ms ({} build)",
        largest.display(),
        text.lines().count(),
        text.len(),
        times[3] * 1e3,
        times[0] * 1e3,
        if cfg!(debug_assertions) { "debug" } else { "release" }
    );
}
