//! VTK XML output for the tube surface grid.
//!
//! The simulator works on a structured surface grid that is periodic around
//! the tube and bounded along it: `n1` nodes around (index `i`, periodic) and
//! `n2` nodes along (index `j`), with node index `k = i + n1 * j`.
//!
//! This module writes:
//!
//! * StructuredGrid files (`.vts`, see [`write_vts`] / [`write_vts_at`]) using
//!   the VTK XML format with *appended raw binary* data
//!   (`encoding="raw"`, `header_type="UInt64"`, `byte_order="LittleEndian"`).
//!   Points, scalars and vectors are `Float64`, integer arrays are `Int32`.
//!   The periodic seam is closed by writing `n1 + 1` points around: column
//!   `i = n1` repeats column `i = 0` (for the points and for every array), so
//!   the surface renders without a gap and `WholeExtent="0 n1 0 n2-1 0 0"`.
//! * ParaView collections (`.pvd`, see [`PvdCollection`]) listing the frames
//!   of a run with their times.
//!
//! Every file is written through [`super::atomic`]: a reader (or a run killed
//! with `kill -9`) only ever sees either the previous complete file or the new
//! complete file.

use std::fmt;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The values of one per-node array, one entry per grid node (`n1 * n2`
/// entries, in node order `k = i + n1 * j`).
#[derive(Debug, Clone, Copy)]
pub enum PointArray<'a> {
    /// One `f64` per node, written as a `Float64` array with one component.
    Scalar(&'a [f64]),
    /// Three `f64` per node, written as a `Float64` array with three components.
    Vector(&'a [[f64; 3]]),
    /// One `i32` per node, written as an `Int32` array with one component.
    Int(&'a [i32]),
}

impl PointArray<'_> {
    /// Number of nodes (tuples) in the array.
    pub fn len(&self) -> usize {
        match self {
            PointArray::Scalar(v) => v.len(),
            PointArray::Vector(v) => v.len(),
            PointArray::Int(v) => v.len(),
        }
    }

    /// `true` if the array holds no nodes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn vtk_type(&self) -> &'static str {
        match self {
            PointArray::Scalar(_) | PointArray::Vector(_) => "Float64",
            PointArray::Int(_) => "Int32",
        }
    }

    fn components(&self) -> usize {
        match self {
            PointArray::Vector(_) => 3,
            _ => 1,
        }
    }

    /// Size in bytes of one node's value.
    fn tuple_bytes(&self) -> usize {
        match self {
            PointArray::Scalar(_) => 8,
            PointArray::Vector(_) => 24,
            PointArray::Int(_) => 4,
        }
    }

    /// Appends the little-endian bytes of node `k` to `buf`.
    fn push_tuple(&self, k: usize, buf: &mut Vec<u8>) {
        match self {
            PointArray::Scalar(v) => buf.extend_from_slice(&v[k].to_le_bytes()),
            PointArray::Vector(v) => {
                for c in v[k] {
                    buf.extend_from_slice(&c.to_le_bytes());
                }
            }
            PointArray::Int(v) => buf.extend_from_slice(&v[k].to_le_bytes()),
        }
    }
}

/// A per-node array together with the name it gets in the VTK file.
///
/// The name is XML-escaped when written. VTK keeps only one array per name,
/// so names should be unique within one call.
#[derive(Debug, Clone, Copy)]
pub struct NamedArray<'a> {
    /// Array name as shown in ParaView.
    pub name: &'a str,
    /// The per-node values.
    pub data: PointArray<'a>,
}

/// Errors from writing VTK files.
#[derive(Debug)]
pub enum VtkError {
    /// An I/O operation failed. `path` is the file the caller asked to write
    /// (the `.vts` or `.pvd`), even if the failure happened on its temporary
    /// file. Invalid input that is not a length mismatch (an empty grid, a
    /// non-finite `.pvd` time) is reported here with kind
    /// [`io::ErrorKind::InvalidInput`].
    Io {
        /// Destination file.
        path: PathBuf,
        /// Underlying error.
        source: io::Error,
    },
    /// An array (or the points, reported as `"points"`) does not have one
    /// entry per grid node.
    Length {
        /// Name of the offending array, or `"points"`.
        array: String,
        /// Expected number of entries (`n1 * n2`).
        expected: usize,
        /// Number of entries actually given.
        got: usize,
    },
}

impl fmt::Display for VtkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VtkError::Io { path, source } => {
                write!(f, "VTK output: I/O error on {}: {}", path.display(), source)
            }
            VtkError::Length {
                array,
                expected,
                got,
            } => write!(
                f,
                "VTK output: array '{array}' has {got} entries, expected {expected} (n1*n2)"
            ),
        }
    }
}

impl std::error::Error for VtkError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            VtkError::Io { source, .. } => Some(source),
            VtkError::Length { .. } => None,
        }
    }
}

/// Writes a StructuredGrid `.vts` file without a time value.
///
/// Same as [`write_vts_at`] with `time = None`; see there for the format,
/// the seam handling, validation and atomicity.
pub fn write_vts(
    path: &Path,
    n1: usize,
    n2: usize,
    points: &[[f64; 3]],
    arrays: &[NamedArray],
) -> Result<(), VtkError> {
    write_vts_at(path, None, n1, n2, points, arrays)
}

/// Writes a StructuredGrid `.vts` file, optionally tagged with a time.
///
/// * Format: VTK XML `StructuredGrid`, `version="1.0"`, appended *raw binary*
///   data (`encoding="raw"`, `header_type="UInt64"`,
///   `byte_order="LittleEndian"`). Each array in the appended block is a
///   UInt64 byte count followed by the values. Points, [`PointArray::Scalar`]
///   and [`PointArray::Vector`] are `Float64`; [`PointArray::Int`] is `Int32`.
/// * Grid: `points` and every array hold `n1 * n2` entries in node order
///   `k = i + n1 * j` (`i` around, periodic; `j` along). The periodic seam is
///   closed by writing `n1 + 1` points around: column `i = n1` repeats column
///   `i = 0`, for the points and for every array. The file therefore has
///   `WholeExtent="0 n1 0 n2-1 0 0"` and `(n1 + 1) * n2` points.
/// * Time: when `time` is `Some(t)`, a `<FieldData>` block with a one-value
///   `Float64` array named `TimeValue` (the name ParaView reads as the time of a single file) holding `t` is added (exact, binary).
///   With `None` there is no `<FieldData>`.
/// * Validation: if `points` or any array does not have `n1 * n2` entries,
///   nothing is written and [`VtkError::Length`] names the array (`"points"`
///   for the points). `n1 == 0` or `n2 == 0` gives [`VtkError::Io`] with kind
///   [`io::ErrorKind::InvalidInput`].
/// * Atomicity: the data goes to a temporary file in the same directory
///   (which must exist), which is flushed, synced and then renamed onto
///   `path`. An interrupted write leaves at most a stray `.*.tmp` file, never
///   a truncated `path`.
pub fn write_vts_at(
    path: &Path,
    time: Option<f64>,
    n1: usize,
    n2: usize,
    points: &[[f64; 3]],
    arrays: &[NamedArray],
) -> Result<(), VtkError> {
    let io_err = |source: io::Error| VtkError::Io {
        path: path.to_path_buf(),
        source,
    };
    if n1 == 0 || n2 == 0 {
        return Err(io_err(invalid_input(format!(
            "empty grid (n1 = {n1}, n2 = {n2})"
        ))));
    }
    let n = n1
        .checked_mul(n2)
        .ok_or_else(|| io_err(invalid_input("n1 * n2 overflows usize".into())))?;
    check_len("points", n, points.len())?;
    for a in arrays {
        check_len(a.name, n, a.data.len())?;
    }

    // Number of points actually written: n1 + 1 around (seam column).
    let n_out = (n1 + 1) * n2;

    // ---- appended binary block -------------------------------------------
    let mut total = 0usize;
    if time.is_some() {
        total += 8 + 8;
    }
    total += 8 + 24 * n_out;
    for a in arrays {
        total += 8 + a.data.tuple_bytes() * n_out;
    }
    let mut bin: Vec<u8> = Vec::with_capacity(total);

    let time_offset = time.map(|t| {
        let off = bin.len();
        bin.extend_from_slice(&8u64.to_le_bytes());
        bin.extend_from_slice(&t.to_le_bytes());
        off
    });

    let points_offset = bin.len();
    bin.extend_from_slice(&((24 * n_out) as u64).to_le_bytes());
    for j in 0..n2 {
        for i in 0..=n1 {
            let k = (i % n1) + n1 * j;
            for c in points[k] {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
    }

    let mut array_offsets = Vec::with_capacity(arrays.len());
    for a in arrays {
        array_offsets.push(bin.len());
        bin.extend_from_slice(&((a.data.tuple_bytes() * n_out) as u64).to_le_bytes());
        for j in 0..n2 {
            for i in 0..=n1 {
                a.data.push_tuple((i % n1) + n1 * j, &mut bin);
            }
        }
    }
    debug_assert_eq!(bin.len(), total);

    // ---- XML header --------------------------------------------------------
    let extent = format!("0 {} 0 {} 0 0", n1, n2 - 1);
    let mut xml = String::with_capacity(1024 + 160 * arrays.len());
    xml.push_str("<?xml version=\"1.0\"?>\n");
    xml.push_str(
        "<VTKFile type=\"StructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
    );
    xml.push_str(&format!("  <StructuredGrid WholeExtent=\"{extent}\">\n"));
    if let Some(off) = time_offset {
        xml.push_str("    <FieldData>\n");
        xml.push_str(&format!(
            "      <DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" format=\"appended\" offset=\"{off}\"/>\n"
        ));
        xml.push_str("    </FieldData>\n");
    }
    xml.push_str(&format!("    <Piece Extent=\"{extent}\">\n"));
    xml.push_str("      <PointData>\n");
    for (a, off) in arrays.iter().zip(&array_offsets) {
        xml.push_str(&format!(
            "        <DataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"appended\" offset=\"{}\"/>\n",
            a.data.vtk_type(),
            xml_escape(a.name),
            a.data.components(),
            off
        ));
    }
    xml.push_str("      </PointData>\n");
    xml.push_str("      <CellData>\n      </CellData>\n");
    xml.push_str("      <Points>\n");
    xml.push_str(&format!(
        "        <DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{points_offset}\"/>\n"
    ));
    xml.push_str("      </Points>\n");
    xml.push_str("    </Piece>\n");
    xml.push_str("  </StructuredGrid>\n");
    xml.push_str("  <AppendedData encoding=\"raw\">\n   _");

    super::atomic::write_with(path, |w| {
        w.write_all(xml.as_bytes())?;
        w.write_all(&bin)?;
        w.write_all(b"\n  </AppendedData>\n</VTKFile>\n")
    })
    .map_err(io_err)
}

/// A frame read back from a `.vts` that [`write_vts_at`] wrote: the grid, the node
/// positions and every point array with its components, the seam column dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct VtsFrame {
    /// Nodes around.
    pub n1: usize,
    /// Rings along.
    pub n2: usize,
    /// Node positions, `n1 * n2`.
    pub points: Vec<[f64; 3]>,
    /// Point arrays: name, components, values (`components * n1 * n2`, node order).
    pub arrays: Vec<(String, usize, Vec<f64>)>,
}

/// Read a `.vts` of [`write_vts_at`] (appended raw binary, UInt64 headers, Float64 or Int32
/// arrays). Not a general VTK reader: anything else is refused with the reason.
pub fn read_vts(path: &Path) -> io::Result<VtsFrame> {
    let bytes = std::fs::read(path)?;
    let bad = |why: &str| io::Error::new(io::ErrorKind::InvalidData, why.to_string());
    let marker = b"<AppendedData encoding=\"raw\">";
    let at = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .ok_or_else(|| bad("no raw appended data: not a frame written by gastrosim"))?;
    let header =
        std::str::from_utf8(&bytes[..at]).map_err(|_| bad("the XML header is not UTF-8"))?;
    let base = at
        + marker.len()
        + bytes[at + marker.len()..]
            .iter()
            .position(|&b| b == b'_')
            .ok_or_else(|| bad("no '_' before the appended data"))?
        + 1;
    let attr = |tag: &str, name: &str| -> Option<String> {
        let key = format!("{name}=\"");
        let i = tag.find(&key)? + key.len();
        Some(tag[i..i + tag[i..].find('"')?].to_string())
    };
    let extent = header
        .find("WholeExtent=\"")
        .and_then(|i| attr(&header[i..], "WholeExtent"))
        .ok_or_else(|| bad("no WholeExtent"))?;
    let e: Vec<usize> = extent
        .split_whitespace()
        .filter_map(|v| v.parse().ok())
        .collect();
    if e.len() != 6 || e[0] != 0 || e[2] != 0 || e[4] != 0 || e[5] != 0 || e[1] == 0 {
        return Err(bad("a WholeExtent that is not 0 n1 0 n2-1 0 0"));
    }
    let (cols, n2) = (e[1].saturating_add(1), e[3].saturating_add(1));
    let n1 = cols - 1;
    // Every point takes 24 bytes of the file: a larger extent is not this file's.
    let n_out = cols
        .checked_mul(n2)
        .filter(|&n| n.saturating_mul(24) <= bytes.len())
        .ok_or_else(|| bad("a WholeExtent larger than the file"))?;
    let read_block = |offset: usize, ty: &str, count: usize| -> io::Result<Vec<f64>> {
        let past = || bad("an array past the end of the file");
        let start = base.checked_add(offset).ok_or_else(past)?;
        let len_bytes = bytes.get(start..start.saturating_add(8)).ok_or_else(past)?;
        let len = u64::from_le_bytes(len_bytes.try_into().unwrap()) as usize;
        let (size, f): (usize, fn(&[u8]) -> f64) = match ty {
            "Float64" => (8, |b| f64::from_le_bytes(b.try_into().unwrap())),
            "Int32" => (4, |b| i32::from_le_bytes(b.try_into().unwrap()) as f64),
            _ => return Err(bad("an array type other than Float64 and Int32")),
        };
        if Some(len) != size.checked_mul(count) {
            return Err(bad("an array of the wrong length"));
        }
        let data = bytes
            .get(start + 8..(start + 8).saturating_add(len))
            .ok_or_else(past)?;
        Ok(data.chunks_exact(size).map(f).collect())
    };
    let mut points = None;
    let mut arrays = Vec::new();
    let mut section = "";
    for line in header.lines() {
        let t = line.trim();
        for s in ["<PointData", "<Points", "<FieldData", "<CellData"] {
            if t.starts_with(s) {
                section = s;
            }
        }
        if !t.starts_with("<DataArray") {
            continue;
        }
        let ty = attr(t, "type").unwrap_or_default();
        let name = attr(t, "Name")
            .unwrap_or_default()
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&quot;", "\"")
            .replace("&apos;", "'")
            .replace("&amp;", "&");
        let comps: usize = attr(t, "NumberOfComponents")
            .and_then(|c| c.parse().ok())
            .unwrap_or(1);
        if !(1..=9).contains(&comps) {
            return Err(bad("NumberOfComponents not in 1 … 9"));
        }
        let offset: usize = attr(t, "offset")
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| bad("a DataArray without offset"))?;
        let keep = |v: Vec<f64>, c: usize| -> Vec<f64> {
            v.chunks_exact(c)
                .enumerate()
                .filter(|(k, _)| k % cols != n1)
                .flat_map(|(_, x)| x.to_vec())
                .collect()
        };
        match section {
            "<Points" => {
                let v = keep(read_block(offset, &ty, 3 * n_out)?, 3);
                points = Some(v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
            }
            "<PointData" => {
                let v = keep(read_block(offset, &ty, comps * n_out)?, comps);
                arrays.push((name, comps, v));
            }
            _ => {}
        }
    }
    Ok(VtsFrame {
        n1,
        n2,
        points: points.ok_or_else(|| bad("no Points"))?,
        arrays,
    })
}

/// A ParaView `.pvd` collection of time frames.
///
/// Holds `(time, file)` entries in push order, where `file` is the frame's
/// path relative to the directory of the `.pvd` (e.g.
/// `fields/frame_0003.vts`). Each [`push`](PvdCollection::push) rewrites the
/// whole `.pvd` atomically (temporary file + rename), so the collection of a
/// run that stops early still opens in ParaView with all frames pushed so
/// far. [`new`](PvdCollection::new) writes nothing and does not read an
/// existing file: the first `push` replaces whatever was at `path`.
#[derive(Debug, Clone)]
pub struct PvdCollection {
    path: PathBuf,
    entries: Vec<(f64, String)>,
}

impl PvdCollection {
    /// Creates an empty collection that will be written to `path` (its
    /// directory must exist by the first `push`). Nothing is written yet.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        PvdCollection {
            path: path.into(),
            entries: Vec::new(),
        }
    }

    /// Appends the frame `file` (relative to the `.pvd`'s directory, stored
    /// and written verbatim apart from XML escaping) at `time`, then rewrites
    /// the `.pvd` atomically. Times are written in full (round-trip)
    /// precision.
    ///
    /// A non-finite `time` is rejected with [`VtkError::Io`] of kind
    /// [`io::ErrorKind::InvalidInput`] and is not added. If writing fails the
    /// entry stays in the collection and the next successful `push` writes
    /// it too.
    pub fn push(&mut self, time: f64, file: &str) -> Result<(), VtkError> {
        if !time.is_finite() {
            return Err(VtkError::Io {
                path: self.path.clone(),
                source: invalid_input(format!("non-finite time {time} for {file}")),
            });
        }
        self.entries.push((time, file.to_string()));
        self.write()
    }

    /// The `(time, relative file)` entries pushed so far, in push order.
    pub fn entries(&self) -> &[(f64, String)] {
        &self.entries
    }

    /// Replace the entries (a writer continuing from a checkpoint); writes nothing.
    pub fn set_entries(&mut self, entries: Vec<(f64, String)>) {
        self.entries = entries;
    }

    /// Path of the `.pvd` file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn write(&self) -> Result<(), VtkError> {
        let mut xml = String::with_capacity(128 + 80 * self.entries.len());
        xml.push_str("<?xml version=\"1.0\"?>\n");
        xml.push_str(
            "<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
        );
        xml.push_str("  <Collection>\n");
        for (t, f) in &self.entries {
            // `{:?}` of f64 is the shortest representation that round-trips.
            xml.push_str(&format!(
                "    <DataSet timestep=\"{:?}\" group=\"\" part=\"0\" file=\"{}\"/>\n",
                t,
                xml_escape(f)
            ));
        }
        xml.push_str("  </Collection>\n");
        xml.push_str("</VTKFile>\n");
        super::atomic::write_with(&self.path, |w| w.write_all(xml.as_bytes())).map_err(|source| {
            VtkError::Io {
                path: self.path.clone(),
                source,
            }
        })
    }
}

fn check_len(name: &str, expected: usize, got: usize) -> Result<(), VtkError> {
    if got != expected {
        return Err(VtkError::Length {
            array: name.to_string(),
            expected,
            got,
        });
    }
    Ok(())
}

fn invalid_input(msg: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg)
}

fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            '\t' => out.push_str("&#9;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// A scratch directory removed on drop (no external crates).
    struct TmpDir(PathBuf);
    impl TmpDir {
        fn new(tag: &str) -> Self {
            static N: AtomicU64 = AtomicU64::new(0);
            let p = std::env::temp_dir().join(format!(
                "gastrosim_vtk_test_{}_{}_{}",
                tag,
                std::process::id(),
                N.fetch_add(1, Ordering::Relaxed)
            ));
            let _ = fs::remove_dir_all(&p);
            fs::create_dir_all(&p).unwrap();
            TmpDir(p)
        }
    }
    impl Drop for TmpDir {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    /// One `<DataArray .../>` as parsed back from the header.
    #[derive(Debug)]
    struct ParsedArray {
        name: String,
        ty: String,
        ncomp: usize,
        offset: usize,
    }

    fn attr(tag: &str, key: &str) -> Option<String> {
        let pat = format!(" {key}=\"");
        let start = tag.find(&pat)? + pat.len();
        let end = tag[start..].find('"')? + start;
        Some(tag[start..end].to_string())
    }

    /// Minimal parser: XML header up to `<AppendedData encoding="raw">`, the
    /// DataArray tags in it, and the binary block starting after `_`.
    fn parse(bytes: &[u8]) -> (String, Vec<ParsedArray>, &[u8]) {
        let marker = b"<AppendedData encoding=\"raw\">";
        let pos = bytes
            .windows(marker.len())
            .position(|w| w == marker)
            .expect("no AppendedData");
        let header = std::str::from_utf8(&bytes[..pos]).unwrap().to_string();
        let underscore = pos
            + marker.len()
            + bytes[pos + marker.len()..]
                .iter()
                .position(|&b| b == b'_')
                .unwrap();
        let tail = b"\n  </AppendedData>\n</VTKFile>\n";
        assert!(bytes.ends_with(tail), "file not properly terminated");
        let bin = &bytes[underscore + 1..bytes.len() - tail.len()];
        let mut arrays = Vec::new();
        let mut rest = header.as_str();
        while let Some(s) = rest.find("<DataArray ") {
            let e = rest[s..].find("/>").unwrap() + s;
            let tag = &rest[s..e];
            arrays.push(ParsedArray {
                name: attr(tag, "Name").unwrap_or_default(),
                ty: attr(tag, "type").unwrap(),
                ncomp: attr(tag, "NumberOfComponents")
                    .map(|v| v.parse().unwrap())
                    .unwrap_or(1),
                offset: attr(tag, "offset").unwrap().parse().unwrap(),
            });
            assert_eq!(attr(tag, "format").as_deref(), Some("appended"));
            rest = &rest[e..];
        }
        (header, arrays, bin)
    }

    /// Reads the UInt64 size header at `offset` and returns the payload.
    fn block(bin: &[u8], offset: usize) -> &[u8] {
        let size = u64::from_le_bytes(bin[offset..offset + 8].try_into().unwrap()) as usize;
        &bin[offset + 8..offset + 8 + size]
    }

    fn f64s(b: &[u8]) -> Vec<f64> {
        assert_eq!(b.len() % 8, 0);
        b.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    fn i32s(b: &[u8]) -> Vec<i32> {
        assert_eq!(b.len() % 4, 0);
        b.chunks_exact(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    /// Tube points (cm) with distinct values everywhere.
    fn tube(n1: usize, n2: usize) -> Vec<[f64; 3]> {
        let mut p = Vec::with_capacity(n1 * n2);
        for j in 0..n2 {
            for i in 0..n1 {
                let th = 2.0 * std::f64::consts::PI * i as f64 / n1 as f64;
                let r = 1.0 + 0.1 * j as f64;
                p.push([r * th.cos(), r * th.sin(), 0.5 * j as f64 + 1e-3 * i as f64]);
            }
        }
        p
    }

    /// Expected seam-closed sequence: (n1 + 1) per row, column n1 = column 0.
    fn closed<T: Copy>(v: &[T], n1: usize, n2: usize) -> Vec<T> {
        let mut out = Vec::new();
        for j in 0..n2 {
            for i in 0..=n1 {
                out.push(v[i % n1 + n1 * j]);
            }
        }
        out
    }

    #[test]
    fn offsets_lengths_and_values_round_trip() {
        let dir = TmpDir::new("rt");
        let (n1, n2) = (7, 4);
        let n = n1 * n2;
        let pts = tube(n1, n2);
        let s: Vec<f64> = (0..n).map(|k| (k as f64).sqrt() * 1e-7 - 3.25).collect();
        let v: Vec<[f64; 3]> = (0..n)
            .map(|k| [k as f64, -(k as f64) / 3.0, f64::MIN_POSITIVE * k as f64])
            .collect();
        let m: Vec<i32> = (0..n).map(|k| k as i32 * 1000 - 7 + i32::MIN / 2).collect();
        let arrays = [
            NamedArray {
                name: "V",
                data: PointArray::Scalar(&s),
            },
            NamedArray {
                name: "u & <disp>",
                data: PointArray::Vector(&v),
            },
            NamedArray {
                name: "marker",
                data: PointArray::Int(&m),
            },
        ];
        let path = dir.0.join("frame.vts");
        write_vts_at(&path, Some(0.1 + 0.2), n1, n2, &pts, &arrays).unwrap();

        // read_vts gives back exactly what was written.
        let back = read_vts(&path).unwrap();
        assert_eq!((back.n1, back.n2), (n1, n2));
        assert_eq!(back.points, pts);
        assert_eq!(back.arrays[0], ("V".to_string(), 1, s.clone()));
        assert_eq!(back.arrays[1].0, "u & <disp>");
        assert_eq!(
            back.arrays[1].2,
            v.iter().flatten().copied().collect::<Vec<f64>>()
        );
        assert_eq!(
            back.arrays[2].2,
            m.iter().map(|&x| x as f64).collect::<Vec<f64>>()
        );

        let bytes = fs::read(&path).unwrap();
        let (header, parsed, bin) = parse(&bytes);
        assert!(header.contains("WholeExtent=\"0 7 0 3 0 0\""), "{header}");
        assert!(
            header.contains("<Piece Extent=\"0 7 0 3 0 0\">"),
            "{header}"
        );
        assert!(header.contains("header_type=\"UInt64\""));
        assert!(header.contains("byte_order=\"LittleEndian\""));
        assert!(header.contains("Name=\"u &amp; &lt;disp&gt;\""), "{header}");

        // TimeValue, then points, then the arrays; blocks tile the binary exactly.
        let names: Vec<&str> = parsed.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(
            names,
            ["TimeValue", "V", "u &amp; &lt;disp&gt;", "marker", "Points"]
        );
        let mut ends: Vec<(usize, usize)> = parsed
            .iter()
            .map(|a| (a.offset, a.offset + 8 + block(bin, a.offset).len()))
            .collect();
        ends.sort();
        assert_eq!(ends[0].0, 0);
        for w in ends.windows(2) {
            assert_eq!(w[0].1, w[1].0, "gap/overlap between appended blocks");
        }
        assert_eq!(ends.last().unwrap().1, bin.len(), "trailing bytes in block");

        let n_out = (n1 + 1) * n2;
        let get = |name: &str| parsed.iter().find(|a| a.name == name).unwrap();

        let t = get("TimeValue");
        assert_eq!(t.ty, "Float64");
        assert_eq!(f64s(block(bin, t.offset)), vec![0.1 + 0.2]);

        let p = get("Points");
        assert_eq!((p.ty.as_str(), p.ncomp), ("Float64", 3));
        let got = f64s(block(bin, p.offset));
        assert_eq!(got.len(), 3 * n_out);
        let want: Vec<f64> = closed(&pts, n1, n2).into_iter().flatten().collect();
        assert_eq!(got, want);
        // Explicit seam check: point (i = n1, j) == point (0, j).
        for j in 0..n2 {
            let row = j * (n1 + 1) * 3;
            assert_eq!(got[row..row + 3], got[row + 3 * n1..row + 3 * n1 + 3]);
            assert_eq!(got[row..row + 3], pts[n1 * j]);
        }

        let a = get("V");
        assert_eq!((a.ty.as_str(), a.ncomp), ("Float64", 1));
        assert_eq!(f64s(block(bin, a.offset)), closed(&s, n1, n2));

        let a = get("u &amp; &lt;disp&gt;");
        assert_eq!((a.ty.as_str(), a.ncomp), ("Float64", 3));
        let want: Vec<f64> = closed(&v, n1, n2).into_iter().flatten().collect();
        assert_eq!(f64s(block(bin, a.offset)), want);

        let a = get("marker");
        assert_eq!((a.ty.as_str(), a.ncomp), ("Int32", 1));
        assert_eq!(i32s(block(bin, a.offset)), closed(&m, n1, n2));

        // No temporary file left behind.
        let leftovers: Vec<_> = fs::read_dir(&dir.0)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|f| f != "frame.vts")
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
    }

    #[test]
    fn no_time_means_no_field_data_and_overwrite_works() {
        let dir = TmpDir::new("notime");
        let (n1, n2) = (3, 1);
        let pts = tube(n1, n2);
        let path = dir.0.join("a.vts");
        write_vts_at(&path, Some(1.0), n1, n2, &pts, &[]).unwrap();
        write_vts(&path, n1, n2, &pts, &[]).unwrap();
        let bytes = fs::read(&path).unwrap();
        let (header, parsed, bin) = parse(&bytes);
        assert!(!header.contains("FieldData"));
        assert!(header.contains("WholeExtent=\"0 3 0 0 0 0\""));
        assert_eq!(parsed.len(), 1);
        assert_eq!(parsed[0].offset, 0);
        assert_eq!(block(bin, 0).len(), 24 * (n1 + 1) * n2);
    }

    #[test]
    fn length_mismatch_names_the_array() {
        let dir = TmpDir::new("len");
        let (n1, n2) = (4, 3);
        let pts = tube(n1, n2);
        let good = vec![0.0; n1 * n2];
        let bad = vec![[0.0; 3]; n1 * n2 - 1];
        let path = dir.0.join("bad.vts");
        let err = write_vts(
            &path,
            n1,
            n2,
            &pts,
            &[
                NamedArray {
                    name: "ok",
                    data: PointArray::Scalar(&good),
                },
                NamedArray {
                    name: "velocity",
                    data: PointArray::Vector(&bad),
                },
            ],
        )
        .unwrap_err();
        match &err {
            VtkError::Length {
                array,
                expected,
                got,
            } => {
                assert_eq!(array, "velocity");
                assert_eq!(*expected, 12);
                assert_eq!(*got, 11);
            }
            other => panic!("expected Length error, got {other:?}"),
        }
        assert!(err.to_string().contains("velocity"), "{err}");
        assert!(!path.exists(), "nothing must be written on error");

        let err = write_vts(&path, n1, n2, &pts[1..], &[]).unwrap_err();
        assert!(
            matches!(&err, VtkError::Length { array, .. } if array == "points"),
            "{err:?}"
        );

        let ints = vec![1i32; n1 * n2 + 1];
        let err = write_vts(
            &path,
            n1,
            n2,
            &pts,
            &[NamedArray {
                name: "ids",
                data: PointArray::Int(&ints),
            }],
        )
        .unwrap_err();
        assert!(
            matches!(&err, VtkError::Length { array, got: 13, .. } if array == "ids"),
            "{err:?}"
        );

        let err = write_vts(&path, 0, n2, &[], &[]).unwrap_err();
        assert!(
            matches!(&err, VtkError::Io { source, .. } if source.kind() == io::ErrorKind::InvalidInput)
        );
        assert!(!path.exists());
    }

    #[test]
    fn io_error_names_the_path() {
        // The parent of the file is a regular file: no folder can be made there.
        let dir = TmpDir::new("io");
        let plain = dir.0.join("plain");
        fs::write(&plain, b"x").unwrap();
        let path = plain.join("x.vts");
        let pts = tube(2, 2);
        let err = write_vts(&path, 2, 2, &pts, &[]).unwrap_err();
        match &err {
            VtkError::Io { path: p, source } => {
                assert_eq!(p, &path);
                assert_ne!(source.kind(), io::ErrorKind::InvalidInput);
            }
            other => panic!("{other:?}"),
        }
        assert!(err.to_string().contains("x.vts"), "{err}");
        assert!(std::error::Error::source(&err).is_some());
    }

    #[test]
    fn pvd_rewrite_lists_all_entries() {
        let dir = TmpDir::new("pvd");
        let path = dir.0.join("run.pvd");
        let mut pvd = PvdCollection::new(&path);
        assert!(!path.exists(), "new() must not write");
        pvd.push(0.0, "fields/frame_0000.vts").unwrap();
        let first = fs::read_to_string(&path).unwrap();
        assert_eq!(first.matches("<DataSet ").count(), 1);
        pvd.push(0.1 + 0.2, "fields/frame_0001.vts").unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert_eq!(text.matches("<DataSet ").count(), 2, "{text}");
        assert!(
            text.contains("timestep=\"0.0\" group=\"\" part=\"0\" file=\"fields/frame_0000.vts\""),
            "{text}"
        );
        assert!(text.contains("file=\"fields/frame_0001.vts\""), "{text}");
        assert!(text.trim_end().ends_with("</VTKFile>"));
        assert_eq!(
            pvd.entries(),
            &[
                (0.0, "fields/frame_0000.vts".to_string()),
                (0.1 + 0.2, "fields/frame_0001.vts".to_string())
            ]
        );
        // Full precision: the written time parses back to the same f64.
        let ts: Vec<f64> = text
            .match_indices("timestep=\"")
            .map(|(i, m)| {
                let s = &text[i + m.len()..];
                s[..s.find('"').unwrap()].parse().unwrap()
            })
            .collect();
        assert_eq!(ts, vec![0.0, 0.1 + 0.2]);

        assert!(pvd.push(f64::NAN, "x.vts").is_err());
        assert_eq!(pvd.entries().len(), 2);
        let leftovers = fs::read_dir(&dir.0).unwrap().count();
        assert_eq!(leftovers, 1, "temporary files left behind");
    }
}
