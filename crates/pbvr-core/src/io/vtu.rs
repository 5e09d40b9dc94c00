//! VTK XML readers: `.vtu` (ascii, inline base64, appended base64 and appended
//! raw, UInt32/UInt64 headers, zlib, LZ4 and LZMA blocks decompressed in parallel), the
//! structured grids `.vti`, `.vtr`, `.vts` (every encoding the same; their cells are made by
//! `io::grid`), the parallel forms `.pvtu`, `.pvti`, `.pvtr`, `.pvts` (pieces merged) and `.pvd`
//! (a time series; the first dataset is loaded).
//!
//! Why not `vtkio`: checked (vtkio 0.6, docs/formats.md): it fails on 20 of
//! our 34 readable VTU files, among them `rfa.vtu`, `fighter.vtu`, every
//! meshio-written file and most zlib files. So the XML header is parsed here with `quick-xml`
//! (only the part before `<AppendedData>`), the payloads with `base64` and
//! `flate2`, and every count is checked against the bytes present before
//! anything is allocated.

use super::num::{self, Ty};
use super::raw::{RawField, RawMesh};
use crate::error::{Error, Result};
use base64::Engine;
use quick_xml::events::{BytesStart, Event};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// One `<DataArray>` as found in the XML.
#[derive(Clone, Debug, Default)]
struct ArrayMeta {
    name: String,
    ty: String,
    components: usize,
    format: String,
    offset: Option<usize>,
    /// Inline text (ascii numbers or base64), only the text directly inside.
    text: Vec<u8>,
    line: usize,
}

/// One `<Piece>` of an unstructured grid.
#[derive(Debug, Default)]
struct Piece {
    points: usize,
    cells: usize,
    point_data: Vec<ArrayMeta>,
    cell_data: Vec<ArrayMeta>,
    points_array: Option<ArrayMeta>,
    cell_arrays: Vec<ArrayMeta>,
    scalars_attr: Vec<(String, String)>,
    source: Option<String>,
    /// A structured grid piece's `Extent`.
    extent: Option<String>,
    /// A rectilinear grid's three `<Coordinates>` arrays.
    coords: Vec<ArrayMeta>,
}

/// What the XML header said.
#[derive(Debug, Default)]
struct Doc {
    kind: String,
    big_endian: bool,
    header64: bool,
    compressor: Option<String>,
    pieces: Vec<Piece>,
    datasets: Vec<(f64, String)>,
    appended_raw: bool,
    /// Attributes of the dataset element (`WholeExtent`, `Origin`, `Spacing`, `Direction`).
    grid: Vec<(String, String)>,
}

fn attr(e: &BytesStart, key: &[u8]) -> Option<String> {
    e.attributes().flatten().find(|a| a.key.as_ref() == key).map(|a| String::from_utf8_lossy(&a.value).into_owned())
}

fn line_of(bytes: &[u8], pos: usize) -> usize {
    memchr::memchr_iter(b'\n', &bytes[..pos.min(bytes.len())]).count() + 1
}

/// Line numbers of positions met in increasing order, each newline counted once (a line
/// number per array found by [`line_of`] alone was quadratic in a file of many arrays).
#[derive(Default)]
struct Lines {
    pos: usize,
    newlines: usize,
}

impl Lines {
    fn at(&mut self, bytes: &[u8], pos: usize) -> usize {
        let pos = pos.min(bytes.len());
        if pos < self.pos {
            return line_of(bytes, pos);
        }
        self.newlines += memchr::memchr_iter(b'\n', &bytes[self.pos..pos]).count();
        self.pos = pos;
        self.newlines + 1
    }
}

/// Parses the XML part (everything before `<AppendedData`).
fn parse_doc(file: &str, xml: &[u8]) -> Result<Doc> {
    let perr = |line: usize, msg: String| Error::Parse {
        file: file.to_string(),
        section: "XML".into(),
        line: Some(line),
        message: msg,
    };
    let mut r = quick_xml::Reader::from_reader(xml);
    r.config_mut().check_end_names = false;
    let mut doc = Doc::default();
    let mut stack: Vec<String> = Vec::new();
    let mut root_seen = false;
    let mut current: Option<ArrayMeta> = None;
    let mut buf = Vec::new();
    let mut lines = Lines::default();
    loop {
        let pos = r.buffer_position() as usize;
        let ev = match r.read_event_into(&mut buf) {
            Ok(ev) => ev,
            Err(e) => return Err(perr(line_of(xml, pos), format!("malformed XML: {e}"))),
        };
        match ev {
            Event::Eof => break,
            Event::Start(ref e) | Event::Empty(ref e) => {
                let empty = matches!(ev, Event::Empty(_));
                let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
                if !root_seen {
                    if name != "VTKFile" {
                        return Err(perr(
                            line_of(xml, pos),
                            format!("bad magic: root element is <{name}>, not <VTKFile>"),
                        ));
                    }
                    root_seen = true;
                    doc.kind = attr(e, b"type").unwrap_or_default();
                    doc.big_endian = attr(e, b"byte_order").is_some_and(|b| b == "BigEndian");
                    doc.header64 = attr(e, b"header_type").is_some_and(|h| h == "UInt64");
                    doc.compressor = attr(e, b"compressor").filter(|c| !c.is_empty());
                } else {
                    match name.as_str() {
                        "Piece" => {
                            let num = |k: &[u8]| -> Result<usize> {
                                match attr(e, k) {
                                    None => Ok(0),
                                    Some(v) => v.trim().parse::<usize>().map_err(|_| {
                                        perr(
                                            line_of(xml, pos),
                                            format!("Piece {}=\"{v}\" is not a count", String::from_utf8_lossy(k)),
                                        )
                                    }),
                                }
                            };
                            doc.pieces.push(Piece {
                                points: num(b"NumberOfPoints")?,
                                cells: num(b"NumberOfCells")?,
                                source: attr(e, b"Source"),
                                extent: attr(e, b"Extent"),
                                ..Piece::default()
                            });
                        }
                        "ImageData" | "RectilinearGrid" | "StructuredGrid" | "PImageData" | "PRectilinearGrid"
                        | "PStructuredGrid" => {
                            for k in ["WholeExtent", "Origin", "Spacing", "Direction"] {
                                if let Some(v) = attr(e, k.as_bytes()) {
                                    doc.grid.push((k.into(), v));
                                }
                            }
                        }
                        "PointData" | "CellData" => {
                            if let (Some(p), Some(s)) = (doc.pieces.last_mut(), attr(e, b"Scalars")) {
                                p.scalars_attr.push((name.clone(), s));
                            }
                        }
                        "DataSet" => {
                            let t = attr(e, b"timestep").unwrap_or_default();
                            let t = if t.trim().is_empty() {
                                doc.datasets.len() as f64
                            } else {
                                t.trim().parse::<f64>().map_err(|_| {
                                    perr(line_of(xml, pos), format!("DataSet timestep=\"{t}\" is not a number"))
                                })?
                            };
                            let f = attr(e, b"file")
                                .ok_or_else(|| perr(line_of(xml, pos), "DataSet without a file attribute".into()))?;
                            doc.datasets.push((t, f));
                        }
                        "DataArray" if stack.last().is_some_and(|p| p != "Piece" && p != "FieldData") => {
                            let comps = attr(e, b"NumberOfComponents").unwrap_or_else(|| "1".into());
                            let components = comps.trim().parse::<usize>().ok().filter(|&c| c > 0 && c < 1 << 16);
                            let offset = match attr(e, b"offset") {
                                None => None,
                                Some(o) => Some(o.trim().parse::<usize>().map_err(|_| {
                                    perr(line_of(xml, pos), format!("DataArray offset=\"{o}\" is not a number"))
                                })?),
                            };
                            let meta = ArrayMeta {
                                name: attr(e, b"Name").unwrap_or_default(),
                                ty: attr(e, b"type").unwrap_or_default(),
                                components: components.ok_or_else(|| {
                                    perr(line_of(xml, pos), format!("bad NumberOfComponents=\"{comps}\""))
                                })?,
                                format: attr(e, b"format").unwrap_or_else(|| "ascii".into()),
                                offset,
                                text: Vec::new(),
                                line: lines.at(xml, pos),
                            };
                            if empty {
                                place(&mut doc, &stack, meta);
                            } else {
                                current = Some(meta);
                            }
                        }
                        _ => {}
                    }
                }
                if !empty {
                    stack.push(name);
                }
            }
            Event::End(_) => {
                if stack.last().is_some_and(|s| s == "DataArray") {
                    if let Some(m) = current.take() {
                        stack.pop();
                        place(&mut doc, &stack, m);
                        continue;
                    }
                }
                stack.pop();
            }
            Event::Text(t) => {
                if let Some(m) = current.as_mut() {
                    if stack.last().is_some_and(|s| s == "DataArray") {
                        m.text.extend_from_slice(t.as_ref());
                    }
                }
            }
            _ => {}
        }
        buf.clear();
    }
    if !root_seen {
        return Err(perr(1, "bad magic: no <VTKFile> root element".into()));
    }
    if current.is_some() {
        return Err(perr(line_of(xml, xml.len()), "truncated: file ends inside a DataArray".into()));
    }
    Ok(doc)
}

/// Files the array under its piece section.
fn place(doc: &mut Doc, stack: &[String], m: ArrayMeta) {
    let Some(p) = doc.pieces.last_mut() else { return };
    match stack.last().map(String::as_str) {
        Some("PointData") => p.point_data.push(m),
        Some("CellData") => p.cell_data.push(m),
        Some("Points") if p.points_array.is_none() => p.points_array = Some(m),
        Some("Cells") => p.cell_arrays.push(m),
        Some("Coordinates") => p.coords.push(m),
        _ => {}
    }
}

/// Decodes base64 that may be several separately padded streams concatenated
/// (VTK encodes the header and the data apart): decodes each padded run.
fn b64(text: &[u8]) -> std::result::Result<Vec<u8>, String> {
    let clean: Vec<u8> = text.iter().copied().filter(|b| !b.is_ascii_whitespace()).collect();
    let eng = base64::engine::general_purpose::STANDARD;
    let mut out = Vec::with_capacity(clean.len() / 4 * 3 + 3);
    let mut s = 0;
    let mut i = 0;
    while i < clean.len() {
        if clean[i] == b'=' {
            let mut j = i;
            while j < clean.len() && clean[j] == b'=' {
                j += 1;
            }
            eng.decode_vec(&clean[s..j], &mut out).map_err(|e| format!("garbage base64: {e}"))?;
            s = j;
            i = j;
        } else {
            i += 1;
        }
    }
    if s < clean.len() {
        eng.decode_vec(&clean[s..], &mut out).map_err(|e| format!("garbage base64: {e}"))?;
    }
    Ok(out)
}

/// Context for decoding one array's payload.
struct Ctx<'a> {
    file: &'a str,
    doc: &'a Doc,
    appended: &'a [u8],
    /// Length of the whole file.
    file_len: usize,
    /// Sorted offsets of all appended arrays (to delimit base64 runs).
    offsets: Vec<usize>,
    /// Bytes of the appended section the arrays read so far took: at most the section's
    /// length, so arrays that share or overlap their bytes cannot decode one payload many
    /// times (each array's output is bounded by its own bytes, so the file's by its size).
    claimed: std::cell::Cell<usize>,
}

/// Decoded values.
enum Vals {
    F(Vec<f64>),
    I(Vec<i64>),
}

impl Ctx<'_> {
    /// Counts `n` more bytes of the appended section as read by array `m`.
    fn claim(&self, m: &ArrayMeta, n: usize) -> Result<()> {
        let total = self.claimed.get().saturating_add(n);
        if total > self.appended.len() {
            return Err(self.err(
                m,
                format!(
                    "appended arrays overlap: they take {total} bytes of a {}-byte appended section \
                     (each offset must start an array of its own)",
                    self.appended.len()
                ),
            ));
        }
        self.claimed.set(total);
        Ok(())
    }

    fn err(&self, m: &ArrayMeta, msg: String) -> Error {
        Error::Parse {
            file: self.file.to_string(),
            section: format!("DataArray '{}'", m.name),
            line: Some(m.line),
            message: msg,
        }
    }

    fn read_uint(&self, m: &ArrayMeta, b: &[u8], at: usize) -> Result<usize> {
        let h = if self.doc.header64 { 8 } else { 4 };
        let s = b.get(at..at + h).ok_or_else(|| self.err(m, "truncated: binary header cut off".into()))?;
        let v = if h == 8 {
            let a: [u8; 8] = s.try_into().unwrap_or_default();
            if self.doc.big_endian {
                u64::from_be_bytes(a)
            } else {
                u64::from_le_bytes(a)
            }
        } else {
            let a: [u8; 4] = s.try_into().unwrap_or_default();
            (if self.doc.big_endian { u32::from_be_bytes(a) } else { u32::from_le_bytes(a) }) as u64
        };
        usize::try_from(v).map_err(|_| self.err(m, format!("header value {v} too large")))
    }

    /// Binary payload (header + data, possibly compressed) → raw data bytes, expecting `want`
    /// bytes, and how many bytes of `b` the payload took.
    fn unpack(&self, m: &ArrayMeta, b: &[u8], want: usize) -> Result<(Vec<u8>, usize)> {
        let h: usize = if self.doc.header64 { 8 } else { 4 };
        match self.doc.compressor.as_deref() {
            None => {
                let n = self.read_uint(m, b, 0)?;
                if n != want {
                    return Err(self.err(m, format!("wrong array length: holds {n} bytes, expected {want}")));
                }
                let d = b.get(h..h.saturating_add(n)).ok_or_else(|| {
                    self.err(m, format!("truncated: {n} bytes announced, {} present", b.len().saturating_sub(h)))
                })?;
                Ok((d.to_vec(), h + n))
            }
            Some(c) => {
                let codec = Codec::from_vtk(c).ok_or_else(|| {
                    self.err(
                        m,
                        format!(
                            "compressor {c} is not supported (vtkZLibDataCompressor, vtkLZ4DataCompressor, \
                             vtkLZMADataCompressor or none)"
                        ),
                    )
                })?;
                let name = codec.name();
                let nb = self.read_uint(m, b, 0)?;
                let bs = self.read_uint(m, b, h)?;
                let last = self.read_uint(m, b, 2 * h)?;
                if nb > b.len() / h {
                    return Err(self.err(m, format!("header count larger than file: {nb} compressed blocks")));
                }
                let mut csz = Vec::with_capacity(nb);
                for i in 0..nb {
                    csz.push(self.read_uint(m, b, (3 + i) * h)?);
                }
                let total = if nb == 0 {
                    0
                } else {
                    bs.saturating_mul(nb - 1).saturating_add(if last == 0 { bs } else { last })
                };
                if total != want {
                    return Err(self.err(m, format!("wrong array length: holds {total} bytes, expected {want}")));
                }
                if nb > 0 && (last > bs) {
                    return Err(self.err(m, format!("bad {name} header: last block {last} > block size {bs}")));
                }
                let mut starts = Vec::with_capacity(nb);
                let mut at = (3 + nb) * h;
                for &c in &csz {
                    if c > b.len() || at > b.len() - c {
                        return Err(self.err(m, "truncated: compressed block past the end of the data".into()));
                    }
                    starts.push(at);
                    at += c;
                }
                // Bound the output by the codec's largest expansion before allocating.
                let packed: usize = csz.iter().sum();
                if want / codec.max_ratio() > packed + 64 * nb + 64 {
                    return Err(
                        self.err(m, format!("header count larger than file: {want} bytes from {packed} compressed"))
                    );
                }
                let mut out = vec![0u8; total];
                let jobs: Vec<(&mut [u8], &[u8])> =
                    out.chunks_mut(bs.max(1)).zip(starts.iter().zip(&csz).map(|(&s, &c)| &b[s..s + c])).collect();
                jobs.into_par_iter().try_for_each(|(dst, src)| codec.decode(src, dst)).map_err(|e| self.err(m, e))?;
                Ok((out, at))
            }
        }
    }

    /// Decodes an array of `tuples` × `m.components` values.
    fn values(&self, m: &ArrayMeta, tuples: usize, want_int: bool) -> Result<Vals> {
        let ty = Ty::from_xml(&m.ty).ok_or_else(|| self.err(m, format!("unknown type '{}'", m.ty)))?;
        let n = tuples.checked_mul(m.components).ok_or_else(|| self.err(m, "count overflow".into()))?;
        let want = n.checked_mul(ty.size()).ok_or_else(|| self.err(m, "count overflow".into()))?;
        let bytes: Vec<u8> = match m.format.as_str() {
            "ascii" => {
                if n > num::max_ascii_numbers(m.text.len()) {
                    return Err(self.err(
                        m,
                        format!("header count larger than file: {n} values expected, the text cannot hold them"),
                    ));
                }
                let mut got = 0usize;
                let r =
                    if want_int {
                        let mut v = Vec::with_capacity(n);
                        for t in num::tokens(&m.text) {
                            got += 1;
                            if got > n {
                                break;
                            }
                            v.push(num::parse_i64(t).ok_or_else(|| {
                                self.err(m, format!("'{}' is not an integer", String::from_utf8_lossy(t)))
                            })?);
                        }
                        Vals::I(v)
                    } else {
                        let mut v = Vec::with_capacity(n);
                        for t in num::tokens(&m.text) {
                            got += 1;
                            if got > n {
                                break;
                            }
                            v.push(num::parse_f64(t).ok_or_else(|| {
                                self.err(m, format!("'{}' is not a number", String::from_utf8_lossy(t)))
                            })?);
                        }
                        Vals::F(v)
                    };
                if got != n {
                    return Err(self.err(
                        m,
                        format!("wrong array length: {got} values, expected {n} ({tuples} tuples × {})", m.components),
                    ));
                }
                return Ok(r);
            }
            "binary" => {
                let raw = b64(&m.text).map_err(|e| self.err(m, e))?;
                self.unpack(m, &raw, want)?.0
            }
            "appended" => {
                let off = m.offset.ok_or_else(|| self.err(m, "appended array without offset".into()))?;
                if off > self.appended.len() {
                    return Err(self.err(m, format!("truncated: offset {off} past the appended data")));
                }
                if self.doc.appended_raw {
                    let (v, took) = self.unpack(m, &self.appended[off..], want)?;
                    self.claim(m, took)?;
                    v
                } else {
                    let next = self.offsets.partition_point(|&o| o <= off);
                    let end = self.offsets.get(next).copied().unwrap_or(usize::MAX).min(self.appended.len());
                    let mut run = &self.appended[off..end];
                    if let Some(p) = memchr::memmem::find(run, b"</AppendedData") {
                        run = &run[..p];
                    }
                    self.claim(m, run.len())?;
                    let raw = b64(run).map_err(|e| self.err(m, e))?;
                    self.unpack(m, &raw, want)?.0
                }
            }
            f => return Err(self.err(m, format!("unknown format '{f}'"))),
        };
        let be = self.doc.big_endian;
        Ok(if want_int { Vals::I(num::to_i64(&bytes, ty, be)) } else { Vals::F(num::to_f64(&bytes, ty, be)) })
    }

    fn floats(&self, m: &ArrayMeta, tuples: usize) -> Result<Vec<f64>> {
        match self.values(m, tuples, false)? {
            Vals::F(v) => Ok(v),
            Vals::I(v) => Ok(v.into_iter().map(|x| x as f64).collect()),
        }
    }

    fn ints(&self, m: &ArrayMeta, tuples: usize) -> Result<Vec<i64>> {
        match self.values(m, tuples, true)? {
            Vals::I(v) => Ok(v),
            Vals::F(v) => Ok(v.into_iter().map(|x| x as i64).collect()),
        }
    }
}

/// Splits a VTK XML file into its XML header and its appended section.
fn split_appended(bytes: &[u8]) -> (&[u8], &[u8], bool) {
    let Some(p) = memchr::memmem::find(bytes, b"<AppendedData") else { return (bytes, &[], false) };
    let tag_end = memchr::memchr(b'>', &bytes[p..]).map(|q| p + q + 1).unwrap_or(bytes.len());
    let tag = &bytes[p..tag_end];
    let raw = memchr::memmem::find(tag, b"\"raw\"").is_some() || memchr::memmem::find(tag, b"'raw'").is_some();
    let data = match memchr::memchr(b'_', &bytes[tag_end..]) {
        Some(u) => &bytes[tag_end + u + 1..],
        None => &[][..],
    };
    (&bytes[..p], data, raw)
}

/// Reads one `.vtu` (all its pieces, merged) into a [`RawMesh`].
pub fn read_vtu_bytes(file: &str, bytes: &[u8], progress: &dyn Fn(f64)) -> Result<RawMesh> {
    let (xml, appended, raw) = split_appended(bytes);
    let mut doc = parse_doc(file, xml)?;
    doc.appended_raw = raw;
    let structured = matches!(doc.kind.as_str(), "ImageData" | "RectilinearGrid" | "StructuredGrid");
    if doc.kind != "UnstructuredGrid" && !structured {
        return Err(Error::parse(file, "VTKFile", not_a_volume(&doc.kind)));
    }
    if doc.pieces.is_empty() {
        return Err(Error::parse(file, "Piece", "no <Piece> in the file"));
    }
    let ctx = doc_ctx(file, &doc, appended, bytes.len());
    let mut out = RawMesh { file: file.to_string(), ..RawMesh::default() };
    let np_total = doc.pieces.len();
    if structured {
        let pieces = doc.pieces.iter().map(|p| read_grid_piece(&ctx, p)).collect::<Result<Vec<_>>>()?;
        let (g, pf, cf) = super::grid::assemble(file, pieces)?;
        progress(0.6);
        return g.into_raw(file, pf, cf);
    }
    for (pi, p) in doc.pieces.iter().enumerate() {
        let part = read_piece(&ctx, p)?;
        merge(&mut out, part, file)?;
        progress((pi + 1) as f64 / np_total as f64 * 0.6);
    }
    Ok(out)
}

fn read_piece(ctx: &Ctx, p: &Piece) -> Result<RawMesh> {
    let file = ctx.file;
    // A file of N bytes cannot describe more points or cells than this (each needs ≥ 1 byte
    // even compressed 1032:1) — refuse absurd header counts before allocating.
    let limit = ctx.file_len.saturating_mul(1100);
    for (what, n) in [("NumberOfPoints", p.points), ("NumberOfCells", p.cells)] {
        if n > limit {
            return Err(Error::parse(file, "Piece", format!("header count larger than file: {what}={n}")));
        }
    }
    for (sec, want) in &p.scalars_attr {
        let list = if sec == "PointData" { &p.point_data } else { &p.cell_data };
        if !list.iter().any(|m| &m.name == want) {
            return Err(Error::parse(
                file,
                sec,
                format!("missing field: {sec} Scalars=\"{want}\" names no array (have: {})", names(list)),
            ));
        }
    }
    let pts =
        p.points_array.as_ref().ok_or_else(|| Error::parse(file, "Points", "missing array: no Points DataArray"))?;
    if pts.components != 3 {
        return Err(Error::parse(file, "Points", format!("Points has {} components, expected 3", pts.components)));
    }
    let xyz = ctx.floats(pts, p.points).map_err(|e| count_hint(e, "NumberOfPoints", p.points))?;
    let points: Vec<[f64; 3]> = xyz.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let get = |n: &str| {
        p.cell_arrays
            .iter()
            .find(|m| m.name == n)
            .ok_or_else(|| Error::parse(file, "Cells", format!("missing array: no '{n}' DataArray in <Cells>")))
    };
    let offs_meta = get("offsets")?;
    let types_meta = get("types")?;
    let offs = ctx.ints(offs_meta, p.cells).map_err(|e| count_hint(e, "NumberOfCells", p.cells))?;
    let types_i = ctx.ints(types_meta, p.cells)?;
    let nconn = offs.last().copied().unwrap_or(0);
    let conn_meta = get("connectivity")?;
    if nconn < 0 {
        return Err(Error::parse(file, "Cells/offsets", format!("negative offset {nconn}")));
    }
    let connectivity = ctx.ints(conn_meta, nconn as usize)?;
    let mut offsets = Vec::with_capacity(offs.len());
    let mut prev = 0i64;
    for (c, &o) in offs.iter().enumerate() {
        if o < prev || o > nconn {
            return Err(Error::parse(file, "Cells/offsets", format!("cell {c}: offset {o} out of order")));
        }
        prev = o;
        offsets.push(o as usize);
    }
    let mut types = Vec::with_capacity(types_i.len());
    for (c, &t) in types_i.iter().enumerate() {
        if !(0..=255).contains(&t) {
            return Err(Error::parse(file, "Cells/types", format!("cell {c}: bad cell type {t}")));
        }
        types.push(t as u8);
    }
    let mut point_fields = Vec::new();
    for m in &p.point_data {
        let values = ctx.floats(m, p.points)?;
        point_fields.push(RawField { name: m.name.clone(), components: m.components, values });
    }
    let mut cell_fields = Vec::new();
    for m in &p.cell_data {
        let values = ctx.floats(m, p.cells)?;
        cell_fields.push(RawField { name: m.name.clone(), components: m.components, values });
    }
    Ok(RawMesh {
        points,
        connectivity,
        offsets,
        types,
        point_fields,
        cell_fields,
        notes: Vec::new(),
        file: file.into(),
        grid: None,
    })
}

/// The sentence for a file that is not a volume pbvr draws.
fn not_a_volume(kind: &str) -> String {
    let what = match kind {
        "PolyData" | "PPolyData" => "a surface (points, lines, polygons)",
        "HyperTreeGrid" => "a hyper-tree grid",
        "" => "of no type",
        _ => "not a volume pbvr reads",
    };
    format!(
        "type=\"{kind}\" is {what}: pbvr renders volumes — unstructured grids of 3-D cells (.vtu), image data \
         (.vti), rectilinear (.vtr) and structured (.vts) grids"
    )
}

/// One piece of an image, rectilinear or structured grid (`io::grid`): its extent, where its
/// points are, and its fields; the cells are the grid's hexahedra.
fn read_grid_piece(ctx: &Ctx, p: &Piece) -> Result<super::grid::GridPiece> {
    use super::grid::{cells_of, dims_of, parse_numbers, Grid, Positions};
    let file = ctx.file;
    let doc = ctx.doc;
    let g = |k: &str| doc.grid.iter().find(|(n, _)| n == k).map(|(_, v)| v.as_str());
    let ext_text =
        p.extent.as_deref().or(g("WholeExtent")).ok_or_else(|| {
            Error::parse(file, "Piece", "missing Extent (and no WholeExtent on the dataset)".to_string())
        })?;
    let extent = parse_numbers::<i64, 6>(ext_text)
        .ok_or_else(|| Error::parse(file, "Extent", format!("not six integers: \"{ext_text}\"")))?;
    let dims = dims_of(&extent);
    let (n_points, n_cells): (usize, usize) = (dims.iter().product(), cells_of(dims));
    let limit = ctx.file_len.saturating_mul(1100);
    if n_points > limit && doc.kind != "ImageData" {
        return Err(Error::parse(file, "Piece", format!("extent {extent:?} has more points than the file can hold")));
    }
    let num3 = |k: &str, default: [f64; 3]| -> Result<[f64; 3]> {
        match g(k) {
            None => Ok(default),
            Some(t) => parse_numbers::<f64, 3>(t)
                .ok_or_else(|| Error::parse(file, "ImageData", format!("{k}=\"{t}\" is not 3 numbers"))),
        }
    };
    let positions = match doc.kind.as_str() {
        "ImageData" => {
            let direction = match g("Direction") {
                None => [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                Some(t) => parse_numbers::<f64, 9>(t)
                    .ok_or_else(|| Error::parse(file, "ImageData", format!("Direction=\"{t}\" is not 9 numbers")))?,
            };
            Positions::Image { origin: num3("Origin", [0.0; 3])?, spacing: num3("Spacing", [1.0; 3])?, direction }
        }
        "RectilinearGrid" => {
            if p.coords.len() != 3 {
                return Err(Error::parse(
                    file,
                    "Coordinates",
                    format!("{} coordinate arrays, expected 3 (x, y, z)", p.coords.len()),
                ));
            }
            let [x, y, z] = [0, 1, 2].map(|a| ctx.floats(&p.coords[a], dims[a]));
            Positions::Rectilinear([x?, y?, z?])
        }
        _ => {
            let pts = p
                .points_array
                .as_ref()
                .ok_or_else(|| Error::parse(file, "Points", "missing array: no Points DataArray"))?;
            if pts.components != 3 {
                return Err(Error::parse(
                    file,
                    "Points",
                    format!("Points has {} components, expected 3", pts.components),
                ));
            }
            let xyz = ctx.floats(pts, n_points)?;
            Positions::Points(xyz.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
        }
    };
    let read = |list: &[ArrayMeta], n: usize| -> Result<Vec<RawField>> {
        list.iter()
            .map(|m| Ok(RawField { name: m.name.clone(), components: m.components, values: ctx.floats(m, n)? }))
            .collect()
    };
    let point_fields = read(&p.point_data, n_points)?;
    let cell_fields = read(&p.cell_data, n_cells)?;
    let grid = Grid { extent, positions };
    grid.check(file)?;
    Ok((grid, point_fields, cell_fields))
}

/// The pieces of one structured-grid file (`.vti`, `.vtr`, `.vts`), not yet assembled.
fn read_grid_bytes(file: &str, bytes: &[u8]) -> Result<Vec<super::grid::GridPiece>> {
    let (xml, appended, raw) = split_appended(bytes);
    let mut doc = parse_doc(file, xml)?;
    doc.appended_raw = raw;
    if !matches!(doc.kind.as_str(), "ImageData" | "RectilinearGrid" | "StructuredGrid") {
        return Err(Error::parse(file, "VTKFile", format!("type=\"{}\" in a parallel structured grid", doc.kind)));
    }
    if doc.pieces.is_empty() {
        return Err(Error::parse(file, "Piece", "no <Piece> in the file"));
    }
    let ctx = doc_ctx(file, &doc, appended, bytes.len());
    doc.pieces.iter().map(|p| read_grid_piece(&ctx, p)).collect()
}

/// The reading context of a document: its appended arrays' offsets, sorted (to delimit them).
fn doc_ctx<'a>(file: &'a str, doc: &'a Doc, appended: &'a [u8], file_len: usize) -> Ctx<'a> {
    let mut offsets: Vec<usize> = doc
        .pieces
        .iter()
        .flat_map(|p| {
            let arrays = p.point_data.iter().chain(&p.cell_data).chain(&p.points_array);
            arrays.chain(&p.cell_arrays).chain(&p.coords).filter_map(|m| m.offset)
        })
        .collect();
    offsets.sort_unstable();
    offsets.dedup();
    Ctx { file, doc, appended, file_len, offsets, claimed: Default::default() }
}

fn names(list: &[ArrayMeta]) -> String {
    let v: Vec<&str> = list.iter().map(|m| m.name.as_str()).collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

/// Adds the header count to a length error so the message names the count at fault.
fn count_hint(e: Error, what: &str, n: usize) -> Error {
    match e {
        Error::Parse { file, section, line, message } if message.starts_with("wrong array length") => Error::Parse {
            file,
            section,
            line,
            message: format!("header count larger than file? {what}={n} but {message}"),
        },
        e => e,
    }
}

/// Appends piece `b` to `a` (points concatenated, cell indices offset).
pub fn merge(a: &mut RawMesh, b: RawMesh, file: &str) -> Result<()> {
    if a.points.is_empty() && a.types.is_empty() {
        let notes = std::mem::take(&mut a.notes);
        *a = b;
        a.notes.splice(0..0, notes);
        a.file = file.to_string();
        return Ok(());
    }
    let names = |f: &[RawField]| f.iter().map(|x| (x.name.clone(), x.components)).collect::<Vec<_>>();
    if names(&a.point_fields) != names(&b.point_fields) || names(&a.cell_fields) != names(&b.cell_fields) {
        return Err(Error::parse(file, "Piece", "pieces have different fields; cannot merge"));
    }
    let base = a.points.len() as i64;
    let cbase = a.connectivity.len();
    a.points.extend(b.points);
    a.connectivity.extend(b.connectivity.iter().map(|&v| if v < 0 { v } else { v + base }));
    a.offsets.extend(b.offsets.iter().map(|&o| o + cbase));
    a.types.extend(b.types);
    for (x, y) in a.point_fields.iter_mut().zip(b.point_fields) {
        x.values.extend(y.values);
    }
    for (x, y) in a.cell_fields.iter_mut().zip(b.cell_fields) {
        x.values.extend(y.values);
    }
    a.notes.extend(b.notes);
    Ok(())
}

/// Reads a `.pvtu`: each `<Piece Source=...>` relative to the file's folder, merged.
pub fn read_pvtu(path: &Path, bytes: &[u8], progress: &dyn Fn(f64), linked: super::LinkedFn<'_>) -> Result<RawMesh> {
    read_pvtu_pieces(path, bytes, None, progress, linked)
}

/// The files of a `.pvtu`'s pieces, in order, resolved against the file's folder.
pub fn pvtu_sources(path: &Path, bytes: &[u8]) -> Result<Vec<PathBuf>> {
    Ok(parallel(path, bytes)?.1)
}

/// A parallel file's dataset type (`PUnstructuredGrid`, `PImageData`, ...) and its pieces' files.
fn parallel(path: &Path, bytes: &[u8]) -> Result<(String, Vec<PathBuf>)> {
    let file = path.display().to_string();
    let doc = parse_doc(&file, bytes)?;
    if !matches!(doc.kind.as_str(), "PUnstructuredGrid" | "PImageData" | "PRectilinearGrid" | "PStructuredGrid") {
        return Err(Error::parse(
            &file,
            "VTKFile",
            format!(
                "type=\"{}\", expected a parallel volume (PUnstructuredGrid, PImageData, PRectilinearGrid, \
                 PStructuredGrid)",
                doc.kind
            ),
        ));
    }
    if doc.pieces.is_empty() {
        return Err(Error::parse(&file, "Piece", "no <Piece Source=...> in the file"));
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let sources = doc
        .pieces
        .iter()
        .map(|p| {
            let src = p.source.as_ref().ok_or_else(|| Error::parse(&file, "Piece", "Piece without Source"))?;
            Ok(dir.join(src))
        })
        .collect::<Result<_>>()?;
    Ok((doc.kind, sources))
}

/// Reads pieces `which` (all when `None`) of a `.pvtu`, merged.
pub fn read_pvtu_pieces(
    path: &Path,
    bytes: &[u8],
    which: Option<std::ops::Range<usize>>,
    progress: &dyn Fn(f64),
    linked: super::LinkedFn<'_>,
) -> Result<RawMesh> {
    let file = path.display().to_string();
    let (kind, sources) = parallel(path, bytes)?;
    let which = which.unwrap_or(0..sources.len());
    let Some(chosen) = sources.get(which.clone()) else {
        return Err(Error::parse(&file, "Piece", format!("pieces {which:?} asked of {} pieces", sources.len())));
    };
    let n = chosen.len();
    if kind != "PUnstructuredGrid" {
        // A parallel grid: its pieces assembled into one grid by their extents.
        let mut pieces = Vec::new();
        for (i, pp) in chosen.iter().enumerate() {
            let b = linked(pp)?;
            pieces.extend(read_grid_bytes(&pp.display().to_string(), &b)?);
            progress((i + 1) as f64 / n.max(1) as f64 * 0.6);
        }
        let (g, pf, cf) = super::grid::assemble(&file, pieces)?;
        let mut out = g.into_raw(&file, pf, cf)?;
        out.notes.push(format!("{n} pieces assembled by their extents"));
        return Ok(out);
    }
    let mut out = RawMesh { file: file.clone(), ..RawMesh::default() };
    for (i, pp) in chosen.iter().enumerate() {
        let b = linked(pp)?;
        let part = read_vtu_bytes(&pp.display().to_string(), &b, &|_| {})?;
        merge(&mut out, part, &file)?;
        progress((i + 1) as f64 / n.max(1) as f64 * 0.6);
    }
    out.notes.push(format!("{n} pieces merged"));
    Ok(out)
}

/// Reads a `.pvd` collection: every `(time, file)`, in file order.
pub fn read_pvd(path: &Path, bytes: &[u8]) -> Result<Vec<(f64, PathBuf)>> {
    let file = path.display().to_string();
    let doc = parse_doc(&file, bytes)?;
    if doc.kind != "Collection" {
        return Err(Error::parse(&file, "VTKFile", format!("type=\"{}\", expected Collection", doc.kind)));
    }
    if doc.datasets.is_empty() {
        return Err(Error::parse(&file, "Collection", "no <DataSet> in the collection"));
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    Ok(doc.datasets.into_iter().map(|(t, f)| (t, dir.join(f))).collect())
}

/// Most memory one xz stream's decoder may take (its dictionary: VTK writes level 5 by
/// default, an 8 MiB dictionary; `xz -9e` takes 64 MiB): a block declaring more is refused
/// before the decoder allocates it.
const LZMA_MEMLIMIT: u64 = 256 << 20;

/// The block codecs of VTK's XML writers (`compressor=` attribute); every block is
/// decoded on its own, in parallel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Codec {
    /// vtkZLibDataCompressor: a zlib stream per block.
    Zlib,
    /// vtkLZ4DataCompressor: a raw LZ4 block (no frame) per block.
    Lz4,
    /// vtkLZMADataCompressor: an `.xz` stream per block.
    Lzma,
}

impl Codec {
    fn from_vtk(name: &str) -> Option<Codec> {
        match name {
            "vtkZLibDataCompressor" => Some(Codec::Zlib),
            "vtkLZ4DataCompressor" => Some(Codec::Lz4),
            "vtkLZMADataCompressor" => Some(Codec::Lzma),
            _ => None,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Codec::Zlib => "zlib",
            Codec::Lz4 => "lz4",
            Codec::Lzma => "lzma",
        }
    }

    /// Largest ratio of output to input bytes the codec can reach (zlib ~1032:1,
    /// LZ4 ~255:1; xz's runs of repeats go far beyond, so a generous bound).
    fn max_ratio(self) -> usize {
        match self {
            Codec::Zlib => 1032,
            Codec::Lz4 => 256,
            Codec::Lzma => 1 << 16,
        }
    }

    /// Decodes one block into `dst`, which must be filled exactly.
    fn decode(self, src: &[u8], dst: &mut [u8]) -> std::result::Result<(), String> {
        let name = self.name();
        let n = match self {
            Codec::Zlib => {
                let mut d = flate2::Decompress::new(true);
                match d.decompress(src, dst, flate2::FlushDecompress::Finish) {
                    Ok(flate2::Status::StreamEnd) => d.total_out() as usize,
                    Ok(_) => return Err(format!("bad zlib: block inflates past {} bytes or ends early", dst.len())),
                    Err(e) => return Err(format!("bad zlib: {e}")),
                }
            }
            Codec::Lz4 => lz4_flex::block::decompress_into(src, dst).map_err(|e| format!("bad lz4: {e}"))?,
            Codec::Lzma => {
                let mut s = liblzma::stream::Stream::new_stream_decoder(LZMA_MEMLIMIT, 0)
                    .map_err(|e| format!("bad lzma: {e}"))?;
                match s.process(src, dst, liblzma::stream::Action::Finish) {
                    Ok(liblzma::stream::Status::StreamEnd) => s.total_out() as usize,
                    Ok(_) => return Err(format!("bad lzma: block decodes past {} bytes or ends early", dst.len())),
                    Err(e) => return Err(format!("bad lzma: {e}")),
                }
            }
        };
        if n != dst.len() {
            return Err(format!("bad {name}: block decodes to {n} bytes, not {}", dst.len()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_of_separately_padded_runs() {
        let e = base64::engine::general_purpose::STANDARD;
        let s = format!("{}{}", e.encode([1u8, 2, 3, 4]), e.encode([5u8, 6]));
        assert_eq!(b64(s.as_bytes()).unwrap(), vec![1, 2, 3, 4, 5, 6]);
        assert!(b64(b"@@@@").is_err());
    }
}
