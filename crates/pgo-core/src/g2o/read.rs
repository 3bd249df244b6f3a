//! The g2o reader.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use nalgebra::{Matrix2, Matrix3, Matrix6, SMatrix, Vector2, Vector3};
use slam_core::{Se2, Se3, So3};

use super::error::{G2oError, G2oErrorKind, G2oFileError};
use super::information::{PdCheck, QuaternionSemantics, check_pd2, check_pd3, check_pd6};
use super::types::{Dimension, Edge, EdgeKind, G2oGraph, Vertex};
use super::validate::check_references;

/// How to read a g2o file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// How the quaternion block of `EDGE_SE3:QUAT` information is interpreted (GTSAM's
    /// reading by default).
    pub quaternion_semantics: QuaternionSemantics,
    /// Replace a non-positive-definite information matrix by the nearest positive-definite one
    /// (see [`PD_REPAIR_RELATIVE_FLOOR`](super::PD_REPAIR_RELATIVE_FLOOR)) and count it in
    /// [`G2oGraph::pd_repairs`], instead of failing. Off by default.
    pub repair_non_pd: bool,
}

/// The most fields any fixed-size token takes (`EDGE_SE3:QUAT`: 2 ids, 7 pose values, 21
/// information values).
const MAX_FIELDS: usize = 30;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    VertexSe2,
    EdgeSe2,
    VertexSe3,
    EdgeSe3,
    VertexXy,
    EdgeSe2Xy,
    Fix,
}

/// A recognised token: its kind and its spelling in the file (for messages).
#[derive(Clone, Copy, Debug)]
struct Token {
    kind: Kind,
    name: &'static str,
}

const EDGE_SE2_FIELDS: [&str; 11] =
    ["i", "j", "dx", "dy", "dtheta", "I11", "I12", "I13", "I22", "I23", "I33"];
const EDGE_SE3_FIELDS: [&str; 30] = [
    "i", "j", "x", "y", "z", "qx", "qy", "qz", "qw", "I11", "I12", "I13", "I14", "I15", "I16",
    "I22", "I23", "I24", "I25", "I26", "I33", "I34", "I35", "I36", "I44", "I45", "I46", "I55",
    "I56", "I66",
];

impl Token {
    fn parse(text: &str) -> Option<Self> {
        let (kind, name) = match text {
            "VERTEX_SE2" => (Kind::VertexSe2, "VERTEX_SE2"),
            "EDGE_SE2" => (Kind::EdgeSe2, "EDGE_SE2"),
            "VERTEX_SE3:QUAT" => (Kind::VertexSe3, "VERTEX_SE3:QUAT"),
            "EDGE_SE3:QUAT" => (Kind::EdgeSe3, "EDGE_SE3:QUAT"),
            "VERTEX_XY" => (Kind::VertexXy, "VERTEX_XY"),
            "VERTEX_POINT_XY" => (Kind::VertexXy, "VERTEX_POINT_XY"),
            "EDGE_SE2_XY" => (Kind::EdgeSe2Xy, "EDGE_SE2_XY"),
            "EDGE_SE2_POINT_XY" => (Kind::EdgeSe2Xy, "EDGE_SE2_POINT_XY"),
            "FIX" => (Kind::Fix, "FIX"),
            _ => return None,
        };
        Some(Self { kind, name })
    }

    /// The names of the fields after the token (the number of fields is their count; `FIX`
    /// takes one or more ids).
    fn field_names(self) -> &'static [&'static str] {
        match self.kind {
            Kind::VertexSe2 => &["id", "x", "y", "theta"],
            Kind::EdgeSe2 => &EDGE_SE2_FIELDS,
            Kind::VertexSe3 => &["id", "x", "y", "z", "qx", "qy", "qz", "qw"],
            Kind::EdgeSe3 => &EDGE_SE3_FIELDS,
            Kind::VertexXy => &["id", "x", "y"],
            Kind::EdgeSe2Xy => &["i", "j", "zx", "zy", "I11", "I12", "I22"],
            Kind::Fix => &["id"],
        }
    }

    fn dimension(self) -> Option<Dimension> {
        match self.kind {
            Kind::VertexSe2 | Kind::EdgeSe2 | Kind::VertexXy | Kind::EdgeSe2Xy => {
                Some(Dimension::Two)
            }
            Kind::VertexSe3 | Kind::EdgeSe3 => Some(Dimension::Three),
            Kind::Fix => None,
        }
    }
}

fn dimension_number(dimension: Dimension) -> u8 {
    match dimension {
        Dimension::Two => 2,
        Dimension::Three => 3,
    }
}

/// The fields of one line after the token, with their parsers.
struct Fields<'a> {
    token: Token,
    line: usize,
    values: [&'a str; MAX_FIELDS],
}

impl Fields<'_> {
    fn error(&self, kind: G2oErrorKind) -> G2oError {
        G2oError::new(self.line, kind)
    }

    fn number(&self, index: usize) -> Result<f64, G2oError> {
        let text = self.values[index];
        let field = self.token.field_names()[index];
        match text.parse::<f64>() {
            Ok(value) if value.is_finite() => Ok(value),
            Ok(_) => Err(self.error(G2oErrorKind::NonFinite {
                token: self.token.name,
                field,
                text: text.to_owned(),
            })),
            Err(_) => Err(self.error(G2oErrorKind::BadNumber {
                token: self.token.name,
                field,
                text: text.to_owned(),
            })),
        }
    }

    fn id(&self, index: usize) -> Result<u32, G2oError> {
        parse_id(self.token, self.line, self.token.field_names()[index], self.values[index])
    }

    /// A symmetric matrix from the upper triangle, row by row, starting at field `first`.
    fn upper_triangle<const D: usize>(&self, first: usize) -> Result<SMatrix<f64, D, D>, G2oError> {
        let mut m = SMatrix::<f64, D, D>::zeros();
        let mut index = first;
        for i in 0..D {
            for j in i..D {
                let v = self.number(index)?;
                m[(i, j)] = v;
                m[(j, i)] = v;
                index += 1;
            }
        }
        Ok(m)
    }

    /// A rotation from the quaternion in fields `first..first + 4` (`qx qy qz qw`), normalised.
    fn quaternion(&self, first: usize) -> Result<So3, G2oError> {
        let x = self.number(first)?;
        let y = self.number(first + 1)?;
        let z = self.number(first + 2)?;
        let w = self.number(first + 3)?;
        So3::from_quaternion_wxyz(w, x, y, z).map_err(|_| {
            self.error(G2oErrorKind::BadQuaternion { token: self.token.name, x, y, z, w })
        })
    }
}

fn parse_id(token: Token, line: usize, field: &'static str, text: &str) -> Result<u32, G2oError> {
    text.parse::<u32>().map_err(|_| {
        G2oError::new(
            line,
            G2oErrorKind::InvalidId { token: token.name, field, text: text.to_owned() },
        )
    })
}

/// The state of one read.
struct Reader {
    options: ReadOptions,
    vertices: BTreeMap<u32, Vertex>,
    vertex_lines: HashMap<u32, usize>,
    edges: Vec<Edge>,
    fixes: Vec<(usize, u32)>,
    /// The dimension, with the first line and token that set it.
    dimension: Option<(Dimension, usize, &'static str)>,
    pd_repairs: usize,
}

impl Reader {
    fn note_dimension(&mut self, token: Token, line: usize) -> Result<(), G2oError> {
        let Some(dimension) = token.dimension() else { return Ok(()) };
        match self.dimension {
            None => self.dimension = Some((dimension, line, token.name)),
            Some((first, first_line, first_token)) if first != dimension => {
                return Err(G2oError::new(
                    line,
                    G2oErrorKind::MixedDimensions {
                        token: token.name,
                        this_dimension: dimension_number(dimension),
                        first_line,
                        first_token,
                        first_dimension: dimension_number(first),
                    },
                ));
            }
            Some(_) => {}
        }
        Ok(())
    }

    fn add_vertex(&mut self, fields: &Fields<'_>, id: u32, vertex: Vertex) -> Result<(), G2oError> {
        if let Some(&first_line) = self.vertex_lines.get(&id) {
            return Err(fields.error(G2oErrorKind::DuplicateVertex { id, first_line }));
        }
        self.vertex_lines.insert(id, fields.line);
        self.vertices.insert(id, vertex);
        Ok(())
    }

    /// Applies the positive-definiteness rule to an information matrix.
    fn information<M>(
        &mut self,
        fields: &Fields<'_>,
        matrix: M,
        check: PdCheck<M>,
    ) -> Result<M, G2oError> {
        match check {
            PdCheck::Ok => Ok(matrix),
            PdCheck::NotPd { smallest, largest, repaired } => {
                if !self.options.repair_non_pd {
                    return Err(
                        fields.error(G2oErrorKind::NonPositiveDefinite { smallest, largest })
                    );
                }
                match repaired {
                    Some(r) => {
                        self.pd_repairs += 1;
                        Ok(r)
                    }
                    None => Err(fields.error(G2oErrorKind::UnrepairableInformation { largest })),
                }
            }
        }
    }

    fn self_loop(fields: &Fields<'_>, i: u32, j: u32) -> Result<(), G2oError> {
        if i == j {
            return Err(fields.error(G2oErrorKind::SelfLoop { token: fields.token.name, id: i }));
        }
        Ok(())
    }

    fn parse_fixed(&mut self, fields: &Fields<'_>) -> Result<(), G2oError> {
        let line = fields.line;
        match fields.token.kind {
            Kind::VertexSe2 => {
                let id = fields.id(0)?;
                let pose = Se2::new(fields.number(1)?, fields.number(2)?, fields.number(3)?);
                self.add_vertex(fields, id, Vertex::Se2(pose))
            }
            Kind::VertexSe3 => {
                let id = fields.id(0)?;
                let t = Vector3::new(fields.number(1)?, fields.number(2)?, fields.number(3)?);
                let r = fields.quaternion(4)?;
                self.add_vertex(fields, id, Vertex::Se3(Se3::new(r, t)))
            }
            Kind::VertexXy => {
                let id = fields.id(0)?;
                let p = Vector2::new(fields.number(1)?, fields.number(2)?);
                self.add_vertex(fields, id, Vertex::PointXy(p))
            }
            Kind::EdgeSe2 => {
                let (from, to) = (fields.id(0)?, fields.id(1)?);
                Self::self_loop(fields, from, to)?;
                let measurement = Se2::new(fields.number(2)?, fields.number(3)?, fields.number(4)?);
                let info: Matrix3<f64> = fields.upper_triangle(5)?;
                let information = self.information(fields, info, check_pd3(&info))?;
                let kind = EdgeKind::Se2 { from, to, measurement, information };
                self.edges.push(Edge { line, kind });
                Ok(())
            }
            Kind::EdgeSe3 => {
                let (from, to) = (fields.id(0)?, fields.id(1)?);
                Self::self_loop(fields, from, to)?;
                let t = Vector3::new(fields.number(2)?, fields.number(3)?, fields.number(4)?);
                let r = fields.quaternion(5)?;
                let file: Matrix6<f64> = fields.upper_triangle(9)?;
                let info = self.options.quaternion_semantics.se3_information_from_file(&file);
                let information = self.information(fields, info, check_pd6(&info))?;
                let kind = EdgeKind::Se3 { from, to, measurement: Se3::new(r, t), information };
                self.edges.push(Edge { line, kind });
                Ok(())
            }
            Kind::EdgeSe2Xy => {
                let (pose, point) = (fields.id(0)?, fields.id(1)?);
                Self::self_loop(fields, pose, point)?;
                let measurement = Vector2::new(fields.number(2)?, fields.number(3)?);
                let info: Matrix2<f64> = fields.upper_triangle(4)?;
                let information = self.information(fields, info, check_pd2(&info))?;
                let kind = EdgeKind::Se2Xy { pose, point, measurement, information };
                self.edges.push(Edge { line, kind });
                Ok(())
            }
            // `FIX` takes any number of ids and is parsed in `read_g2o` before this is called.
            Kind::Fix => Ok(()),
        }
    }
}

/// Reads a g2o pose graph from text.
///
/// Lines are checked in order (token, field count, numbers, quaternions, duplicate ids,
/// dimension, self-loops, positive definiteness); then the references of the edges and `FIX`
/// lines are checked in file order: in a file with vertex lines every id an edge or `FIX` names
/// must be defined, with a type matching the slot (`EDGE_SE2` names two `VERTEX_SE2`,
/// `EDGE_SE2_XY` a `VERTEX_SE2` and a `VERTEX_XY`, `EDGE_SE3:QUAT` two `VERTEX_SE3:QUAT`);
/// `FIX` may name any vertex. A file without vertex lines is valid (see
/// [`complete_initial_guess`](super::complete_initial_guess)) as long as no id is used both as a
/// pose and as a landmark, and every `FIX` id is named by an edge.
///
/// # Errors
///
/// A [`G2oError`] naming the first offending line; see [`G2oErrorKind`] for the cases.
pub fn read_g2o(text: &str, options: &ReadOptions) -> Result<G2oGraph, G2oError> {
    let mut reader = Reader {
        options: *options,
        vertices: BTreeMap::new(),
        vertex_lines: HashMap::new(),
        edges: Vec::new(),
        fixes: Vec::new(),
        dimension: None,
        pd_repairs: 0,
    };
    let mut n_lines = 0;
    for (index, raw) in text.lines().enumerate() {
        let line = index + 1;
        n_lines = line;
        let mut words = raw.split_ascii_whitespace();
        let Some(first) = words.next() else { continue };
        if first.starts_with('#') {
            continue;
        }
        let Some(token) = Token::parse(first) else {
            return Err(G2oError::new(
                line,
                G2oErrorKind::UnknownToken { token: first.to_owned() },
            ));
        };
        let words = words.take_while(|w| !w.starts_with('#'));
        if token.kind == Kind::Fix {
            let mut n_ids = 0;
            for word in words {
                let id = parse_id(token, line, "id", word)?;
                reader.fixes.push((line, id));
                n_ids += 1;
            }
            if n_ids == 0 {
                return Err(G2oError::new(
                    line,
                    G2oErrorKind::TooFewFields { token: token.name, expected: 1, found: 0 },
                ));
            }
            continue;
        }
        let mut fields = Fields { token, line, values: [""; MAX_FIELDS] };
        let mut found = 0;
        for word in words {
            if found < MAX_FIELDS {
                fields.values[found] = word;
            }
            found += 1;
        }
        let expected = token.field_names().len();
        if found < expected {
            return Err(fields.error(G2oErrorKind::TooFewFields {
                token: token.name,
                expected,
                found,
            }));
        }
        if found > expected {
            return Err(fields.error(G2oErrorKind::TooManyFields {
                token: token.name,
                expected,
                found,
            }));
        }
        reader.note_dimension(token, line)?;
        reader.parse_fixed(&fields)?;
    }

    let Some((dimension, _, _)) = reader.dimension else {
        return Err(G2oError::new(n_lines, G2oErrorKind::Empty));
    };
    let vertex_lines = &reader.vertex_lines;
    let edge_roles = check_references(
        dimension,
        &reader.vertices,
        |id| vertex_lines.get(&id).copied().unwrap_or(0),
        &reader.edges,
        true,
    )?;
    let mut fixed = BTreeSet::new();
    for &(line, id) in &reader.fixes {
        let known = if reader.vertices.is_empty() {
            edge_roles.contains_key(&id)
        } else {
            reader.vertices.contains_key(&id)
        };
        if !known {
            return Err(G2oError::new(line, G2oErrorKind::DanglingId { token: "FIX", id }));
        }
        fixed.insert(id);
    }
    Ok(G2oGraph {
        dimension,
        vertices: reader.vertices,
        edges: reader.edges,
        fixed,
        pd_repairs: reader.pd_repairs,
        quaternion_semantics: options.quaternion_semantics,
    })
}

/// Reads a g2o file (see [`read_g2o`]).
///
/// # Errors
///
/// [`G2oFileError::Io`] when the file cannot be read (or is not UTF-8),
/// [`G2oFileError::Parse`] when its contents are malformed.
pub fn read_g2o_file(
    path: impl AsRef<Path>,
    options: &ReadOptions,
) -> Result<G2oGraph, G2oFileError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path)
        .map_err(|cause| G2oFileError::Io { path: path.to_owned(), cause })?;
    read_g2o(&text, options).map_err(|cause| G2oFileError::Parse { path: path.to_owned(), cause })
}
