//! g2o 3-D pose graphs: `VERTEX_SE3:QUAT id x y z qx qy qz qw`,
//! `EDGE_SE3:QUAT i j x y z qx qy qz qw I₁₁ I₁₂ … I₆₆` (upper triangle, row-major, in g2o's
//! `[x y z qx qy qz]` order) and `FIX id`.
//!
//! The information matrix is reordered to this crate's `[ω; v]` tangent (rotation block
//! first), exactly as GTSAM's `readG2o` does, so costs match GTSAM's. (g2o itself measures
//! rotation error by the quaternion vector part ≈ θ/2; like GTSAM we use the matrix as is.)

use crate::error::GraphError;
use crate::se3::Pose3;
use nalgebra::{Quaternion, SMatrix, UnitQuaternion, Vector3};
use std::collections::BTreeMap;
use std::path::Path;

/// A vertex.
#[derive(Debug, Clone)]
pub struct G2oVertex {
    /// g2o id.
    pub id: i64,
    /// Pose `world_from_vertex`.
    pub pose: Pose3,
}

/// An edge.
#[derive(Debug, Clone)]
pub struct G2oEdge {
    /// From-vertex id.
    pub from: i64,
    /// To-vertex id.
    pub to: i64,
    /// Measured `from_from_to`.
    pub measured: Pose3,
    /// Information in `[ω; v]` order.
    pub information: SMatrix<f64, 6, 6>,
    /// Original text of the line (copied to outputs).
    pub line_text: String,
}

/// A parsed pose graph (vertices sorted by id).
#[derive(Debug, Clone, Default)]
pub struct G2oGraph {
    /// Vertices, sorted by id.
    pub vertices: Vec<G2oVertex>,
    /// Edges in file order.
    pub edges: Vec<G2oEdge>,
    /// Ids listed in `FIX` records.
    pub fixed: Vec<i64>,
}

impl G2oGraph {
    /// Position of a vertex id in `vertices`.
    pub fn index_of(&self, id: i64) -> Option<usize> {
        self.vertices.binary_search_by_key(&id, |v| v.id).ok()
    }
}

fn parse_pose(tok: &[&str], path: &Path, line: usize) -> Result<Pose3, GraphError> {
    let mut v = [0.0; 7];
    for (k, t) in tok.iter().take(7).enumerate() {
        v[k] = t.parse::<f64>().map_err(|_| GraphError::G2oParse {
            path: path.to_path_buf(),
            line,
            message: format!("`{t}` is not a number"),
        })?;
    }
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    if !(q.norm() > 1e-6 && q.norm().is_finite()) {
        return Err(GraphError::G2oParse {
            path: path.to_path_buf(),
            line,
            message: "quaternion has zero or non-finite norm".into(),
        });
    }
    Ok(Pose3::from_quaternion(
        &UnitQuaternion::from_quaternion(q),
        Vector3::new(v[0], v[1], v[2]),
    ))
}

/// Parse g2o text (`path` only labels errors).
///
/// Records are read line by line ([`parse_vertex`], [`parse_edge`], `FIX id…`; blank lines
/// and `#` comments skipped), vertices sorted by id, then every edge's vertices checked
/// ([`check_edge_vertices`]).
///
/// # Errors
///
/// [`GraphError::G2oParse`] (with the file and line) for a short or malformed record, a
/// vertex defined twice, an unsupported record type, or an edge on a vertex without a
/// `VERTEX_SE3:QUAT` record (line 0).
pub fn parse_g2o(text: &str, path: &Path) -> Result<G2oGraph, GraphError> {
    let mut vertices: BTreeMap<i64, Pose3> = BTreeMap::new();
    let mut edges = Vec::new();
    let mut fixed = Vec::new();
    for (ln, raw) in text.lines().enumerate() {
        let line = ln + 1;
        let t: Vec<&str> = raw.split_whitespace().collect();
        let Some(tag) = t.first() else { continue };
        if tag.starts_with('#') {
            continue;
        }
        match *tag {
            "VERTEX_SE3:QUAT" => {
                let (i, p) = parse_vertex(&t, path, line)?;
                if vertices.insert(i, p).is_some() {
                    return Err(parse_error(path, line, format!("vertex {i} defined twice")));
                }
            }
            "EDGE_SE3:QUAT" => edges.push(parse_edge(&t, raw, path, line)?),
            "FIX" => {
                for s in &t[1..] {
                    fixed.push(parse_id(s, path, line)?);
                }
            }
            other => {
                return Err(parse_error(
                    path,
                    line,
                    format!(
                        "unsupported record `{other}`; only VERTEX_SE3:QUAT, EDGE_SE3:QUAT and FIX (3-D pose graphs) are read"
                    ),
                ));
            }
        }
    }
    let graph = G2oGraph {
        vertices: vertices
            .into_iter()
            .map(|(id, pose)| G2oVertex { id, pose })
            .collect(),
        edges,
        fixed,
    };
    check_edge_vertices(&graph, path)?;
    Ok(graph)
}

/// A [`GraphError::G2oParse`] at `path:line`.
fn parse_error(path: &Path, line: usize, message: String) -> GraphError {
    GraphError::G2oParse {
        path: path.to_path_buf(),
        line,
        message,
    }
}

/// A vertex id.
fn parse_id(s: &str, path: &Path, line: usize) -> Result<i64, GraphError> {
    s.parse::<i64>()
        .map_err(|_| parse_error(path, line, format!("`{s}` is not an integer vertex id")))
}

/// `VERTEX_SE3:QUAT id x y z qx qy qz qw` (tokens `t`, tag included): the id and the pose.
fn parse_vertex(t: &[&str], path: &Path, line: usize) -> Result<(i64, Pose3), GraphError> {
    if t.len() < 9 {
        return Err(parse_error(
            path,
            line,
            format!(
                "VERTEX_SE3:QUAT needs 8 fields (id x y z qx qy qz qw), found {}",
                t.len() - 1
            ),
        ));
    }
    let i = parse_id(t[1], path, line)?;
    let p = parse_pose(&t[2..9], path, line)?;
    Ok((i, p))
}

/// `EDGE_SE3:QUAT i j x y z qx qy qz qw I₁₁ … I₆₆` (tokens `t` of the line `raw`, tag
/// included); the information reordered to `[ω; v]` ([`information_to_tangent_order`]).
fn parse_edge(t: &[&str], raw: &str, path: &Path, line: usize) -> Result<G2oEdge, GraphError> {
    if t.len() < 31 {
        return Err(parse_error(
            path,
            line,
            format!(
                "EDGE_SE3:QUAT needs 30 fields (i j x y z qx qy qz qw and 21 information entries), found {}",
                t.len() - 1
            ),
        ));
    }
    let (a, b) = (parse_id(t[1], path, line)?, parse_id(t[2], path, line)?);
    let measured = parse_pose(&t[3..10], path, line)?;
    let g = parse_upper_information(&t[10..31], path, line)?;
    Ok(G2oEdge {
        from: a,
        to: b,
        measured,
        information: information_to_tangent_order(&g),
        line_text: raw.trim_end().to_string(),
    })
}

/// The symmetric 6 × 6 matrix from its 21 upper-triangle entries, row-major.
fn parse_upper_information(
    t: &[&str],
    path: &Path,
    line: usize,
) -> Result<SMatrix<f64, 6, 6>, GraphError> {
    let mut g = SMatrix::<f64, 6, 6>::zeros();
    let mut k = 0;
    for r in 0..6 {
        for c in r..6 {
            let v: f64 = t[k].parse().map_err(|_| {
                parse_error(
                    path,
                    line,
                    format!("information entry `{}` is not a number", t[k]),
                )
            })?;
            g[(r, c)] = v;
            g[(c, r)] = v;
            k += 1;
        }
    }
    Ok(g)
}

/// g2o's `[x y z qx qy qz]` order → this crate's `[ω; v]`: `info[r][c] = g[(r+3)%6][(c+3)%6]`.
fn information_to_tangent_order(g: &SMatrix<f64, 6, 6>) -> SMatrix<f64, 6, 6> {
    let mut info = SMatrix::<f64, 6, 6>::zeros();
    for r in 0..6 {
        for c in 0..6 {
            info[(r, c)] = g[((r + 3) % 6, (c + 3) % 6)];
        }
    }
    info
}

/// Every edge's vertices have a `VERTEX_SE3:QUAT` record (else an error at line 0 naming the
/// edge's position in file order).
fn check_edge_vertices(graph: &G2oGraph, path: &Path) -> Result<(), GraphError> {
    for (k, e) in graph.edges.iter().enumerate() {
        for v in [e.from, e.to] {
            if graph.index_of(v).is_none() {
                return Err(parse_error(
                    path,
                    0,
                    format!(
                        "edge #{k} ({} -> {}) refers to vertex {v}, which has no VERTEX_SE3:QUAT record",
                        e.from, e.to
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Read a g2o file.
///
/// # Errors
///
/// [`GraphError::Io`] when the file cannot be read, else as [`parse_g2o`].
pub fn read_g2o(path: &Path) -> Result<G2oGraph, GraphError> {
    let text = std::fs::read_to_string(path).map_err(|source| GraphError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_g2o(&text, path)
}

/// g2o text with the given vertex poses (in `graph.vertices` order) and the original edges.
pub fn format_g2o(graph: &G2oGraph, poses: &[Pose3]) -> String {
    let mut s = String::with_capacity(graph.vertices.len() * 100 + graph.edges.len() * 200);
    for (v, p) in graph.vertices.iter().zip(poses) {
        let q = p.quaternion();
        let t = p.translation;
        s.push_str(&format!(
            "VERTEX_SE3:QUAT {} {} {} {} {} {} {} {}\n",
            v.id, t.x, t.y, t.z, q.i, q.j, q.k, q.w
        ));
    }
    for e in &graph.edges {
        s.push_str(&e.line_text);
        s.push('\n');
    }
    if !graph.fixed.is_empty() {
        s.push_str("FIX");
        for f in &graph.fixed {
            s.push_str(&format!(" {f}"));
        }
        s.push('\n');
    }
    s
}

/// Write a g2o file atomically.
///
/// # Errors
///
/// [`GraphError::Io`] when the file cannot be written.
pub fn write_g2o(path: &Path, graph: &G2oGraph, poses: &[Pose3]) -> Result<(), GraphError> {
    seachange_core::atomic::write_atomic(path, format_g2o(graph, poses).as_bytes()).map_err(|e| {
        GraphError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e.to_string()),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TXT: &str = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n\
VERTEX_SE3:QUAT 1 1 0 0 0 0 0.0998334 0.9950042\n\
EDGE_SE3:QUAT 0 1 1 0 0 0 0 0.0998334 0.9950042 1 0 0 0 0 0 2 0 0 0 0 3 0 0 0 4 0 0 5 0 6\n";

    #[test]
    fn parses_and_reorders_information() {
        let g = parse_g2o(TXT, Path::new("t.g2o")).unwrap();
        assert_eq!(g.vertices.len(), 2);
        let e = &g.edges[0];
        // g2o diag [1 2 3 | 4 5 6] (trans | rot) → [4 5 6 | 1 2 3]
        let d: Vec<f64> = (0..6).map(|i| e.information[(i, i)]).collect();
        assert_eq!(d, vec![4.0, 5.0, 6.0, 1.0, 2.0, 3.0]);
        assert!((e.measured.log()[2] - 0.2).abs() < 1e-6);
        let out = format_g2o(&g, &[g.vertices[0].pose, g.vertices[1].pose]);
        let g2 = parse_g2o(&out, Path::new("o.g2o")).unwrap();
        assert!(
            (g2.vertices[1].pose.between(&g.vertices[1].pose))
                .log()
                .norm()
                < 1e-12
        );
    }

    #[test]
    fn errors_name_the_line() {
        let bad = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nEDGE_SE3:QUAT 0 1 1 0\n";
        let e = parse_g2o(bad, Path::new("b.g2o")).unwrap_err().to_string();
        assert!(e.starts_with("b.g2o:2:"), "{e}");
        let unknown = "VERTEX_SE2 0 0 0 0\n";
        assert!(
            parse_g2o(unknown, Path::new("u.g2o"))
                .unwrap_err()
                .to_string()
                .contains("unsupported")
        );
    }

    #[test]
    fn information_entries_fill_both_triangles_row_major() {
        let t: Vec<String> = (1..=21).map(|k| k.to_string()).collect();
        let t: Vec<&str> = t.iter().map(String::as_str).collect();
        let g = parse_upper_information(&t, Path::new("i.g2o"), 1).unwrap();
        // row 0: 1..6, row 1 starts at 7 on the diagonal, the last entry is (5, 5)
        assert_eq!(g[(0, 0)], 1.0);
        assert_eq!(g[(0, 5)], 6.0);
        assert_eq!(g[(5, 0)], 6.0);
        assert_eq!(g[(1, 1)], 7.0);
        assert_eq!(g[(2, 1)], 8.0);
        assert_eq!(g[(5, 5)], 21.0);
        assert_eq!(g, g.transpose());
        let bad = ["x"; 21];
        let e = parse_upper_information(&bad, Path::new("i.g2o"), 3).unwrap_err();
        assert!(e.to_string().starts_with("i.g2o:3:"), "{e}");
    }

    #[test]
    fn tangent_order_swaps_translation_and_rotation_blocks() {
        let g = SMatrix::<f64, 6, 6>::from_fn(|r, c| (10 * r + c) as f64);
        let info = information_to_tangent_order(&g);
        // rotation (g2o rows 3..6) first, then translation
        assert_eq!(info[(0, 0)], g[(3, 3)]);
        assert_eq!(info[(0, 3)], g[(3, 0)]);
        assert_eq!(info[(3, 0)], g[(0, 3)]);
        assert_eq!(info[(5, 5)], g[(2, 2)]);
        assert_eq!(
            information_to_tangent_order(&information_to_tangent_order(&g)),
            g
        );
    }

    #[test]
    fn vertex_and_edge_records() {
        let v: Vec<&str> = "VERTEX_SE3:QUAT 7 1 2 3 0 0 0 1".split(' ').collect();
        let (id, p) = parse_vertex(&v, Path::new("v.g2o"), 1).unwrap();
        assert_eq!(id, 7);
        assert!((p.translation - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-15);
        assert!(parse_vertex(&v[..8], Path::new("v.g2o"), 1).is_err());
        let bad_id: Vec<&str> = "VERTEX_SE3:QUAT a 1 2 3 0 0 0 1".split(' ').collect();
        assert!(
            parse_vertex(&bad_id, Path::new("v.g2o"), 4)
                .unwrap_err()
                .to_string()
                .contains("`a` is not an integer vertex id")
        );
        let raw = TXT.lines().nth(2).unwrap();
        let t: Vec<&str> = raw.split_whitespace().collect();
        let e = parse_edge(&t, raw, Path::new("e.g2o"), 3).unwrap();
        assert_eq!((e.from, e.to), (0, 1));
        assert_eq!(e.line_text, raw);
        assert!(parse_edge(&t[..30], raw, Path::new("e.g2o"), 3).is_err());
    }

    #[test]
    fn edges_on_missing_vertices_are_rejected() {
        let g = parse_g2o(TXT, Path::new("t.g2o")).unwrap();
        assert!(check_edge_vertices(&g, Path::new("t.g2o")).is_ok());
        let missing = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n\
EDGE_SE3:QUAT 0 5 1 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n";
        let e = parse_g2o(missing, Path::new("m.g2o"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("edge #0 (0 -> 5) refers to vertex 5"), "{e}");
        let twice = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n";
        assert!(
            parse_g2o(twice, Path::new("d.g2o"))
                .unwrap_err()
                .to_string()
                .contains("vertex 0 defined twice")
        );
    }
}
