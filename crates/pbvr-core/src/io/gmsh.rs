//! Gmsh `.msh` reader: MSH 2.2 and 4.1, ASCII and binary (endianness from the
//! check integer), `$Nodes` with sparse tags mapped to indices, `$Elements`
//! mapped from Gmsh element codes and node orders to VTK's, `$NodeData` and
//! `$ElementData` fields (when a name repeats, e.g. several time steps, the
//! **last** block wins). Other sections are skipped. An element naming an
//! undefined node tag is refused.
//!
//! Why not `mshio`: checked (mshio 0.4, docs/formats.md): it reads MSH 4.1 only
//! (both 2.2 fixtures fail) and has no `$NodeData`/`$ElementData`, which our
//! users' files carry;
//! this reader covers 2.2 and 4.1 in one bounded cursor (every count checked
//! against the bytes left).

use super::raw::{RawField, RawMesh};
use crate::error::{Error, Result};
use std::collections::HashMap;

/// Gmsh element type → (VTK cell code, node count, VTK position of each Gmsh node if reordered).
fn element(t: i64) -> Option<(u8, usize)> {
    Some(match t {
        1 => (3, 2),
        2 => (5, 3),
        3 => (9, 4),
        4 => (10, 4),
        5 => (12, 8),
        6 => (13, 6),
        7 => (14, 5),
        8 => (21, 3),
        9 => (22, 6),
        10 => (28, 9),
        11 => (24, 10),
        12 => (29, 27),
        13 => (32, 18),
        14 => (37, 14),
        15 => (1, 1),
        16 => (23, 8),
        17 => (25, 20),
        18 => (26, 15),
        19 => (27, 13),
        _ => return None,
    })
}

struct Cur<'a> {
    b: &'a [u8],
    pos: usize,
    file: &'a str,
    binary: bool,
    swap: bool,
    section: &'static str,
}

impl<'a> Cur<'a> {
    fn line_no(&self) -> Option<usize> {
        (!self.binary).then(|| memchr::memchr_iter(b'\n', &self.b[..self.pos.min(self.b.len())]).count() + 1)
    }

    fn err(&self, msg: impl Into<String>) -> Error {
        Error::Parse { file: self.file.into(), section: self.section.into(), line: self.line_no(), message: msg.into() }
    }

    fn left(&self) -> usize {
        self.b.len().saturating_sub(self.pos)
    }

    /// Steps over one byte (the newline before binary data), never past the end.
    fn skip_byte(&mut self) {
        self.pos = (self.pos + 1).min(self.b.len());
    }

    /// Next whitespace-separated text token.
    fn tok(&mut self) -> Result<&'a [u8]> {
        let b = self.b;
        let mut p = self.pos;
        while p < b.len() && b[p].is_ascii_whitespace() {
            p += 1;
        }
        if p >= b.len() {
            return Err(self.err("truncated: the file ends inside the section"));
        }
        let s = p;
        while p < b.len() && !b[p].is_ascii_whitespace() {
            p += 1;
        }
        self.pos = p;
        Ok(&b[s..p])
    }

    fn tok_i(&mut self) -> Result<i64> {
        let t = self.tok()?;
        std::str::from_utf8(t)
            .ok()
            .and_then(|s| s.parse::<i64>().ok())
            .ok_or_else(|| self.err(format!("'{}' is not an integer", String::from_utf8_lossy(t))))
    }

    fn tok_f(&mut self) -> Result<f64> {
        let t = self.tok()?;
        super::num::parse_f64(t).ok_or_else(|| self.err(format!("'{}' is not a number", String::from_utf8_lossy(t))))
    }

    fn raw<const N: usize>(&mut self) -> Result<[u8; N]> {
        let s = self.b.get(self.pos..self.pos + N).ok_or_else(|| self.err("truncated: binary data cut off"))?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.swap {
            a.reverse();
        }
        self.pos += N;
        Ok(a)
    }

    fn bin_i32(&mut self) -> Result<i64> {
        Ok(i32::from_le_bytes(self.raw::<4>()?) as i64)
    }

    fn bin_u64(&mut self) -> Result<i64> {
        let v = u64::from_le_bytes(self.raw::<8>()?);
        i64::try_from(v).map_err(|_| self.err(format!("value {v} too large")))
    }

    fn bin_f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.raw::<8>()?))
    }

    /// An `int` (4 bytes in binary).
    fn int(&mut self) -> Result<i64> {
        if self.binary {
            self.bin_i32()
        } else {
            self.tok_i()
        }
    }

    /// A `size_t` (8 bytes in binary, MSH 4.1 with data-size 8).
    fn size(&mut self) -> Result<i64> {
        if self.binary {
            self.bin_u64()
        } else {
            self.tok_i()
        }
    }

    fn double(&mut self) -> Result<f64> {
        if self.binary {
            self.bin_f64()
        } else {
            self.tok_f()
        }
    }

    fn count(&mut self, v: i64, what: &str, min_bytes_each: usize) -> Result<usize> {
        if v < 0 {
            return Err(self.err(format!("negative {what} {v}")));
        }
        let v = v as usize;
        if v > self.left() / min_bytes_each.max(1) + 1 {
            return Err(
                self.err(format!("header count larger than file: {v} {what}, {} bytes left (truncated?)", self.left()))
            );
        }
        Ok(v)
    }

    /// Skips to just after the line `$End<name>`.
    fn end(&mut self, name: &str) -> Result<()> {
        let pat = format!("$End{name}");
        match memchr::memmem::find(self.b.get(self.pos..).unwrap_or_default(), pat.as_bytes()) {
            Some(p) => {
                self.pos += p + pat.len();
                Ok(())
            }
            None => Err(self.err(format!("truncated: no {pat}"))),
        }
    }

    /// Rest of the current line as text (for quoted strings).
    fn rest_line(&mut self) -> Result<String> {
        let b = self.b;
        while self.pos < b.len() && (b[self.pos] == b' ' || b[self.pos] == b'\r' || b[self.pos] == b'\n') {
            self.pos += 1;
        }
        let e = memchr::memchr(b'\n', &b[self.pos..]).map(|e| self.pos + e).unwrap_or(b.len());
        let s = String::from_utf8_lossy(&b[self.pos..e]).trim().to_string();
        self.pos = e;
        Ok(s)
    }
}

/// Node tag → index lookup (dense vector when tags are compact, else a map).
enum Tags {
    Dense(Vec<u32>),
    Sparse(HashMap<i64, u32>),
}

impl Tags {
    fn build(tags: &[i64]) -> Tags {
        let max = tags.iter().copied().max().unwrap_or(0);
        if max >= 0 && (max as usize) <= tags.len().saturating_mul(4) + 1024 {
            let mut v = vec![u32::MAX; max as usize + 1];
            for (i, &t) in tags.iter().enumerate() {
                if t >= 0 {
                    v[t as usize] = i as u32;
                }
            }
            Tags::Dense(v)
        } else {
            Tags::Sparse(tags.iter().enumerate().map(|(i, &t)| (t, i as u32)).collect())
        }
    }

    fn get(&self, t: i64) -> Option<u32> {
        match self {
            Tags::Dense(v) => usize::try_from(t).ok().and_then(|t| v.get(t)).copied().filter(|&i| i != u32::MAX),
            Tags::Sparse(m) => m.get(&t).copied(),
        }
    }
}

/// One element as read: VTK code, node tags, element tag, entity tag.
struct Elems {
    types: Vec<u8>,
    offsets: Vec<usize>,
    conn_tags: Vec<i64>,
    elem_tags: Vec<i64>,
    entity: Vec<f64>,
}

/// Field values (all `$NodeData`/`$ElementData` fields kept together) allowed per byte of the
/// file: a field given whole takes under one value per byte (an ASCII entry of k values is at
/// least 2(k + 1) bytes, the nodes themselves 8 bytes each), so only files of many sparse
/// blocks reach it.
pub(crate) const FIELD_VALUES_PER_BYTE: usize = 4;

/// The most field values a file of `len` bytes may make (see [`FIELD_VALUES_PER_BYTE`]).
fn field_value_cap(len: usize) -> usize {
    len.saturating_mul(FIELD_VALUES_PER_BYTE).saturating_add(1 << 16)
}

/// The data blocks' fields, the last block of a name kept, in the order of the blocks kept
/// (a repeated name moves to the end), with their total count of values; each block costs
/// O(1) (a file of many blocks was quadratic).
#[derive(Default)]
struct Fields {
    slots: Vec<Option<RawField>>,
    by_name: HashMap<String, usize>,
    /// Values of the kept fields, all together.
    values: usize,
}

impl Fields {
    /// Values of the kept field `name` (0 when there is none).
    fn len_of(&self, name: &str) -> usize {
        self.by_name.get(name).and_then(|&i| self.slots[i].as_ref()).map_or(0, |f| f.values.len())
    }

    /// Keeps `f`, replacing the field of its name.
    fn put(&mut self, f: RawField) {
        if let Some(i) = self.by_name.insert(f.name.clone(), self.slots.len()) {
            if let Some(old) = self.slots[i].take() {
                self.values -= old.values.len();
            }
        }
        self.values += f.values.len();
        self.slots.push(Some(f));
    }

    fn into_vec(self) -> Vec<RawField> {
        self.slots.into_iter().flatten().collect()
    }
}

/// Reads a Gmsh file into a [`RawMesh`] and a format description.
pub fn read(file: &str, bytes: &[u8]) -> Result<(RawMesh, String)> {
    let mut c = Cur { b: bytes, pos: 0, file, binary: false, swap: false, section: "MeshFormat" };
    let head = c.tok().map_err(|_| c.err("bad magic: empty file"))?;
    if head != b"$MeshFormat" {
        return Err(c.err(format!("bad magic: '{}' instead of '$MeshFormat'", String::from_utf8_lossy(head))));
    }
    let ver = c.tok_f()?;
    let ft = c.tok_i()?;
    let ds = c.tok_i()?;
    let v4 = (4.0..5.0).contains(&ver);
    if !(v4 || (2.0..3.0).contains(&ver)) {
        return Err(c.err(format!("MSH version {ver} is not supported (2.2 and 4.1)")));
    }
    if v4 && ver < 4.1 {
        return Err(c.err(format!("MSH version {ver} is not supported (2.2 and 4.1)")));
    }
    if ft == 1 {
        if ds != 8 {
            return Err(c.err(format!("binary data-size {ds} is not supported (8)")));
        }
        // Skip the newline, then the endianness check integer 1.
        if c.pos < bytes.len() && bytes[c.pos] == b'\r' {
            c.skip_byte();
        }
        c.skip_byte();
        c.binary = true;
        let one = c.raw::<4>()?;
        if i32::from_le_bytes(one) == 1 {
        } else if i32::from_be_bytes(one) == 1 {
            c.swap = true;
        } else {
            return Err(c.err("bad endianness check integer"));
        }
    }
    c.end("MeshFormat")?;
    let mut raw = RawMesh { file: file.into(), ..RawMesh::default() };
    let mut node_tags: Vec<i64> = Vec::new();
    let mut tags: Option<Tags> = None;
    let mut elems: Option<Elems> = None;
    let mut point_fields = Fields::default();
    let mut cell_fields = Fields::default();
    let mut elem_map: Option<HashMap<i64, usize>> = None;
    loop {
        let saved_binary = c.binary;
        c.binary = false;
        let t = match c.tok() {
            Ok(t) => t,
            Err(_) => break,
        };
        c.binary = saved_binary;
        let name = String::from_utf8_lossy(t).into_owned();
        if c.binary && v4 && (name == "$Nodes" || name == "$Elements") {
            // Binary 4.1 headers follow the section line directly.
            if bytes.get(c.pos) == Some(&b'\r') {
                c.skip_byte();
            }
            c.skip_byte();
        }
        let Some(sec) = name.strip_prefix('$') else {
            let shown: String = name.chars().take(40).collect();
            return Err(c.err(format!("expected a $Section, found '{shown}'")));
        };
        match sec {
            "Nodes" => {
                c.section = "Nodes";
                if tags.is_some() {
                    return Err(c.err("a second $Nodes section (one is allowed)"));
                }
                let pts = if v4 { nodes41(&mut c, &mut node_tags)? } else { nodes22(&mut c, &mut node_tags)? };
                raw.points = pts;
                tags = Some(Tags::build(&node_tags));
                c.end("Nodes")?;
            }
            "Elements" => {
                c.section = "Elements";
                if elems.is_some() {
                    return Err(c.err("a second $Elements section (one is allowed)"));
                }
                let e = if v4 { elements41(&mut c)? } else { elements22(&mut c)? };
                let t = tags.as_ref().ok_or_else(|| c.err("$Elements before $Nodes"))?;
                let mut conn = Vec::with_capacity(e.conn_tags.len());
                let mut start = 0;
                for (i, &end) in e.offsets.iter().enumerate() {
                    for &tag in &e.conn_tags[start..end] {
                        let idx = t.get(tag).ok_or_else(|| {
                            c.err(format!(
                                "cell index out of range: element {} names node tag {tag}, which no $Nodes entry defines",
                                e.elem_tags[i]
                            ))
                        })?;
                        conn.push(idx as i64);
                    }
                    start = end;
                }
                raw.connectivity = conn;
                raw.offsets = e.offsets.clone();
                raw.types = e.types.clone();
                elems = Some(e);
                c.end("Elements")?;
            }
            "NodeData" | "ElementData" => {
                c.section = if sec == "NodeData" { "NodeData" } else { "ElementData" };
                let (fname, comps, entries) = data_block(&mut c)?;
                let (n, lookup): (usize, Box<dyn Fn(i64) -> Option<usize>>) = if sec == "NodeData" {
                    let t = tags.as_ref().ok_or_else(|| c.err("$NodeData before $Nodes"))?;
                    (raw.points.len(), Box::new(move |tag| t.get(tag).map(|i| i as usize)))
                } else {
                    let e = elems.as_ref().ok_or_else(|| c.err("$ElementData before $Elements"))?;
                    let m =
                        elem_map.get_or_insert_with(|| e.elem_tags.iter().enumerate().map(|(i, &t)| (t, i)).collect());
                    let m = &*m;
                    (e.types.len(), Box::new(move |tag| m.get(&tag).copied()))
                };
                let want = n.checked_mul(comps).ok_or_else(|| c.err("count overflow"))?;
                // A block of a few entries still makes a whole field (NaN where it says
                // nothing): bound what all kept fields take by the file's size, checked
                // before allocating (a full field takes less than one value per file byte).
                let list = if sec == "NodeData" { &point_fields } else { &cell_fields };
                // (A block replaces the kept field of its name.)
                let kept = point_fields.values + cell_fields.values - list.len_of(&fname);
                let cap = field_value_cap(bytes.len());
                if kept.saturating_add(want) > cap {
                    return Err(c.err(format!(
                        "{sec} '{fname}': the data blocks make fields of {} values in all, more than the {cap} \
                         this file's size allows ({FIELD_VALUES_PER_BYTE} per byte)",
                        kept.saturating_add(want)
                    )));
                }
                let mut values = vec![f64::NAN; want];
                for (tag, vals) in entries.chunks_exact(comps + 1).map(|ch| (ch[0] as i64, &ch[1..])) {
                    let i = lookup(tag).ok_or_else(|| c.err(format!("{sec} '{fname}' names undefined tag {tag}")))?;
                    values[i * comps..(i + 1) * comps].copy_from_slice(vals);
                }
                let list = if sec == "NodeData" { &mut point_fields } else { &mut cell_fields };
                list.put(RawField { name: fname, components: comps, values });
                c.end(sec)?;
            }
            other => {
                c.section = "section";
                c.end(other)?;
            }
        }
    }
    if raw.points.is_empty() && node_tags.is_empty() {
        return Err(c.err("missing section: no $Nodes"));
    }
    let e = elems.ok_or_else(|| c.err("missing section: no $Elements"))?;
    raw.point_fields = point_fields.into_vec();
    raw.cell_fields = cell_fields.into_vec();
    raw.cell_fields.push(RawField { name: "gmsh:geometrical".into(), components: 1, values: e.entity });
    let fmt = format!("Gmsh MSH {ver} {}", if ft == 1 { "binary" } else { "ASCII" });
    Ok((raw, fmt))
}

fn nodes22(c: &mut Cur, node_tags: &mut Vec<i64>) -> Result<Vec<[f64; 3]>> {
    let bin = c.binary;
    c.binary = false;
    let n = c.tok_i()?;
    c.binary = bin;
    let n = c.count(n, "nodes", if bin { 28 } else { 8 })?;
    if bin {
        c.skip_byte();
    }
    let mut pts = Vec::with_capacity(n);
    node_tags.reserve(n);
    for _ in 0..n {
        node_tags.push(c.int()?);
        pts.push([c.double()?, c.double()?, c.double()?]);
    }
    Ok(pts)
}

fn nodes41(c: &mut Cur, node_tags: &mut Vec<i64>) -> Result<Vec<[f64; 3]>> {
    let nb = c.size()?;
    let nb = c.count(nb, "entity blocks", 8)?;
    let n = c.size()?;
    let n = c.count(n, "nodes", if c.binary { 32 } else { 8 })?;
    let _min = c.size()?;
    let _max = c.size()?;
    let mut pts = Vec::with_capacity(n);
    node_tags.reserve(n);
    for _ in 0..nb {
        let _dim = c.int()?;
        let _ent = c.int()?;
        let param = c.int()?;
        let k = c.size()?;
        let k = c.count(k, "nodes in block", if c.binary { 32 } else { 8 })?;
        if pts.len() + k > n {
            return Err(c.err(format!("node blocks hold more than the {n} nodes announced")));
        }
        for _ in 0..k {
            node_tags.push(c.size()?);
        }
        for _ in 0..k {
            pts.push([c.double()?, c.double()?, c.double()?]);
            if param != 0 {
                return Err(c.err("parametric nodes are not supported"));
            }
        }
    }
    if pts.len() != n {
        return Err(c.err(format!("{} nodes in blocks, {n} announced", pts.len())));
    }
    Ok(pts)
}

/// Pushes one element, reordering Gmsh's tet10 to VTK's (nodes 8 and 9 swap).
fn push_elem(e: &mut Elems, code: u8, nodes: &mut [i64]) {
    if code == 24 {
        nodes.swap(8, 9);
    }
    e.types.push(code);
    e.conn_tags.extend_from_slice(nodes);
    e.offsets.push(e.conn_tags.len());
}

fn elements22(c: &mut Cur) -> Result<Elems> {
    let bin = c.binary;
    c.binary = false;
    let n = c.tok_i()?;
    c.binary = bin;
    let n = c.count(n, "elements", if bin { 12 } else { 6 })?;
    if bin {
        c.skip_byte();
    }
    let mut e = Elems {
        types: Vec::with_capacity(n),
        offsets: Vec::with_capacity(n),
        conn_tags: Vec::new(),
        elem_tags: Vec::with_capacity(n),
        entity: Vec::with_capacity(n),
    };
    let mut nodes = Vec::new();
    if !bin {
        for _ in 0..n {
            let tag = c.tok_i()?;
            let ty = c.tok_i()?;
            let (code, nn) = element(ty).ok_or_else(|| c.err(format!("element {tag}: unsupported Gmsh type {ty}")))?;
            let nt = c.tok_i()?;
            let nt = c.count(nt, "tags", 2)?;
            let mut ent = 0.0;
            for k in 0..nt {
                let v = c.tok_i()?;
                if k == 1 {
                    ent = v as f64;
                }
            }
            nodes.clear();
            for _ in 0..nn {
                nodes.push(c.tok_i()?);
            }
            e.elem_tags.push(tag);
            e.entity.push(ent);
            push_elem(&mut e, code, &mut nodes);
        }
    } else {
        let mut done = 0;
        while done < n {
            let ty = c.bin_i32()?;
            let k = c.bin_i32()?;
            let nt = c.bin_i32()?;
            let (code, nn) = element(ty).ok_or_else(|| c.err(format!("unsupported Gmsh element type {ty}")))?;
            let k = c.count(k, "elements", 4)?;
            let nt = c.count(nt, "tags", 4)?;
            if k == 0 || done + k > n {
                return Err(c.err(format!("element block of {k} past the {n} announced")));
            }
            for _ in 0..k {
                let tag = c.bin_i32()?;
                let mut ent = 0.0;
                for j in 0..nt {
                    let v = c.bin_i32()?;
                    if j == 1 {
                        ent = v as f64;
                    }
                }
                nodes.clear();
                for _ in 0..nn {
                    nodes.push(c.bin_i32()?);
                }
                e.elem_tags.push(tag);
                e.entity.push(ent);
                push_elem(&mut e, code, &mut nodes);
            }
            done += k;
        }
    }
    Ok(e)
}

fn elements41(c: &mut Cur) -> Result<Elems> {
    let nb = c.size()?;
    let nb = c.count(nb, "entity blocks", 8)?;
    let n = c.size()?;
    let n = c.count(n, "elements", if c.binary { 16 } else { 4 })?;
    let _ = (c.size()?, c.size()?);
    let mut e = Elems {
        types: Vec::with_capacity(n),
        offsets: Vec::with_capacity(n),
        conn_tags: Vec::new(),
        elem_tags: Vec::with_capacity(n),
        entity: Vec::with_capacity(n),
    };
    let mut nodes = Vec::new();
    for _ in 0..nb {
        let _dim = c.int()?;
        let ent = c.int()?;
        let ty = c.int()?;
        let k = c.size()?;
        let (code, nn) = element(ty).ok_or_else(|| c.err(format!("unsupported Gmsh element type {ty}")))?;
        let k = c.count(k, "elements in block", if c.binary { 16 } else { 4 })?;
        if e.types.len() + k > n {
            return Err(c.err(format!("element blocks hold more than the {n} elements announced")));
        }
        for _ in 0..k {
            let tag = c.size()?;
            nodes.clear();
            for _ in 0..nn {
                nodes.push(c.size()?);
            }
            e.elem_tags.push(tag);
            e.entity.push(ent as f64);
            push_elem(&mut e, code, &mut nodes);
        }
    }
    if e.types.len() != n {
        return Err(c.err(format!("{} elements in blocks, {n} announced", e.types.len())));
    }
    Ok(e)
}

/// A `$NodeData`/`$ElementData` block: (name, components, [tag, v1..vk]*).
fn data_block(c: &mut Cur) -> Result<(String, usize, Vec<f64>)> {
    let bin = c.binary;
    c.binary = false;
    let ns = c.tok_i()?;
    let ns = c.count(ns, "string tags", 2)?;
    let mut name = String::from("data");
    for k in 0..ns {
        let s = c.rest_line()?;
        if k == 0 {
            name = s.trim_matches('"').to_string();
        }
    }
    let nr = c.tok_i()?;
    let nr = c.count(nr, "real tags", 2)?;
    for _ in 0..nr {
        c.tok_f()?;
    }
    let ni = c.tok_i()?;
    let ni = c.count(ni, "integer tags", 2)?;
    let mut ints = Vec::with_capacity(ni);
    for _ in 0..ni {
        ints.push(c.tok_i()?);
    }
    if ints.len() < 3 {
        return Err(c.err(format!("'{name}': expected ≥ 3 integer tags (step, components, count)")));
    }
    let comps = c.count(ints[1], "components", 1)?;
    if comps == 0 || comps > 9 {
        return Err(c.err(format!("'{name}': {comps} components")));
    }
    let n = c.count(ints[2], "values", if bin { 4 + 8 * comps } else { 2 * (comps + 1) })?;
    c.binary = bin;
    if bin {
        c.skip_byte();
    }
    let mut v = Vec::with_capacity(n * (comps + 1));
    for _ in 0..n {
        v.push(c.int()? as f64);
        for _ in 0..comps {
            v.push(c.double()?);
        }
    }
    Ok((name, comps, v))
}
