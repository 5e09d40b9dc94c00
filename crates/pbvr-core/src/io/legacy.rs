//! Legacy VTK `.vtk` reader for `DATASET UNSTRUCTURED_GRID`: versions 1.0–5.1,
//! ASCII and BINARY (big-endian), the old `CELLS n size` layout and 5.1's
//! `OFFSETS`/`CONNECTIVITY`, POINT_DATA/CELL_DATA with SCALARS (+LOOKUP_TABLE),
//! VECTORS, NORMALS, TENSORS, TEXTURE_COORDINATES, COLOR_SCALARS and FIELD
//! arrays; METADATA blocks and dataset-level FIELD data are skipped.
//!
//! Why not `vtkio`: checked (vtkio 0.6, docs/formats.md): it fails on every
//! 5.1 file (`OFFSETS`/`CONNECTIVITY`), on `post.vtk` (3.0 binary) and on
//! `notch_stress.vtk`; VTK 9 writes 5.1 files with METADATA blocks and
//! `%20`-escaped names. This hand-written cursor is small, checks every count against the
//! bytes left before allocating, and names the section and line of each fault.
//!
//! Binary arrays are decoded straight into the mesh's types — indices to `u32`,
//! coordinates and point data to `f32` — with the index bound, the coordinate
//! checks, the bounds and the field ranges taken in the same pass (no `f64`/`i64`
//! copy of the file in between), and handed to [`super::raw::build`] as
//! [`Checked`] arrays: a file of tetrahedra only (the usual case) has its
//! connectivity become the mesh's tetrahedra without a copy.

use super::num::{self, Ty};
use super::raw::{check_point, degeneracy_bound, index_message, Checked, Conn, Ends, Measured, RawField, Sums, CHUNK};
use crate::error::{Error, Result};
use crate::mesh::{Aabb, Field, Location};
use std::mem::MaybeUninit;

const KEYWORDS: &[&str] = &[
    "POINTS",
    "CELLS",
    "CELL_TYPES",
    "POINT_DATA",
    "CELL_DATA",
    "SCALARS",
    "VECTORS",
    "NORMALS",
    "TENSORS",
    "TENSORS6",
    "FIELD",
    "METADATA",
    "LOOKUP_TABLE",
    "COLOR_SCALARS",
    "TEXTURE_COORDINATES",
    "OFFSETS",
    "CONNECTIVITY",
    "GLOBAL_IDS",
    "PEDIGREE_IDS",
];

struct Cur<'a> {
    b: &'a [u8],
    pos: usize,
    file: &'a str,
    binary: bool,
}

impl<'a> Cur<'a> {
    fn line_no(&self) -> usize {
        memchr::memchr_iter(b'\n', &self.b[..self.pos.min(self.b.len())]).count() + 1
    }

    /// A count word of `section` (`None`: the line ended early).
    fn count(&self, section: &str, s: Option<&String>) -> Result<usize> {
        s.and_then(|s| s.parse::<usize>().ok()).ok_or_else(|| self.err(section, format!("bad count {s:?}")))
    }

    /// A legacy data type name of `section`.
    fn ty(&self, section: &str, s: &str) -> Result<Ty> {
        Ty::from_legacy(s).ok_or_else(|| self.err(section, format!("unknown data type '{s}'")))
    }

    fn err(&self, section: &str, msg: impl Into<String>) -> Error {
        Error::Parse {
            file: self.file.into(),
            section: section.into(),
            line: Some(self.line_no()),
            message: msg.into(),
        }
    }

    /// The next non-blank line (without its newline), or None at the end.
    fn line(&mut self) -> Option<&'a [u8]> {
        loop {
            if self.pos >= self.b.len() {
                return None;
            }
            let rest = &self.b[self.pos..];
            let end = memchr::memchr(b'\n', rest).unwrap_or(rest.len());
            self.pos += (end + 1).min(rest.len());
            let l = &rest[..end];
            if l.iter().any(|c| !c.is_ascii_whitespace()) {
                return Some(l);
            }
        }
    }

    /// Position of the next non-blank line's first token, without consuming it.
    fn peek_word(&self) -> Option<&'a [u8]> {
        let rest = self.b.get(self.pos..)?;
        num::tokens(rest).next()
    }

    fn bytes(&mut self, section: &str, n: usize) -> Result<&'a [u8]> {
        let left = self.b.len() - self.pos;
        if n > left {
            return Err(
                self.err(section, format!("truncated: {n} bytes of binary data announced, {left} left in the file"))
            );
        }
        let s = &self.b[self.pos..self.pos + n];
        // A binary block must end where the next section (or the file) starts: a keyword
        // line inside it means the header's count ran past the data. Only when the bytes
        // after the block are not a clean section start is the block searched (one memchr
        // pass over its newlines), so a well-formed file is never scanned.
        let rest = &self.b[self.pos + n..];
        let clean_end = rest.iter().position(|c| !c.is_ascii_whitespace()).map(|i| &rest[i..]);
        let ok = clean_end.is_none_or(|r| KEYWORDS.iter().any(|k| r.starts_with(k.as_bytes())));
        if !ok {
            if let Some(k) = keyword_line_in(s) {
                return Err(self.err(
                    section,
                    format!("header count larger than file: the data ends early, section {k} starts inside the block"),
                ));
            }
        }
        self.pos += n;
        Ok(s)
    }

    /// `n` values of `ty`: the bytes themselves for a binary file (decoded by the caller,
    /// straight into its own types), parsed numbers (integers when `int`) for an ASCII one.
    fn vals(&mut self, section: &str, n: usize, ty: Ty, int: bool) -> Result<Vals<'a>> {
        if self.binary {
            let sz = n.checked_mul(ty.size()).ok_or_else(|| self.err(section, "count overflow"))?;
            return Ok(Vals::Bin(self.bytes(section, sz)?, ty));
        }
        Ok(if int { Vals::I(self.ints(section, n, ty)?) } else { Vals::F(self.floats(section, n, ty)?) })
    }

    /// Reads past `n` values of `ty` that are not kept (ASCII ones are still parsed, so a bad
    /// token is refused as anywhere else).
    fn skip(&mut self, section: &str, n: usize, ty: Ty) -> Result<()> {
        self.vals(section, n, ty, false).map(|_| ())
    }

    /// `n` values of `ty` as point data `name` of `components` values per tuple.
    fn field(&mut self, section: &str, name: String, components: usize, n: usize, ty: Ty) -> Result<Field> {
        Ok(match self.vals(section, n, ty, false)? {
            Vals::Bin(b, ty) => {
                let r = num::to_f32_ranged(b, ty, true);
                Field {
                    name,
                    location: Location::Point,
                    components,
                    values: r.values,
                    min: r.min,
                    max: r.max,
                    nonfinite: r.nonfinite,
                    expression: None,
                }
            }
            Vals::F(v) => Field::from_f64(&name, Location::Point, components, &v),
            Vals::I(v) => {
                Field::from_f64(&name, Location::Point, components, &v.iter().map(|&x| x as f64).collect::<Vec<_>>())
            }
        })
    }

    fn floats(&mut self, section: &str, n: usize, ty: Ty) -> Result<Vec<f64>> {
        self.numbers(section, n, ty, num::to_f64, num::parse_f64, "a number")
    }

    fn ints(&mut self, section: &str, n: usize, ty: Ty) -> Result<Vec<i64>> {
        self.numbers(section, n, ty, num::to_i64, num::parse_i64, "an integer")
    }

    /// `n` values of `ty`: big-endian binary decoded by `decode`, or ASCII tokens read by
    /// `parse`; every count is checked against the bytes left before allocating.
    fn numbers<T>(
        &mut self,
        section: &str,
        n: usize,
        ty: Ty,
        decode: fn(&[u8], Ty, bool) -> Vec<T>,
        parse: fn(&[u8]) -> Option<T>,
        what: &str,
    ) -> Result<Vec<T>> {
        if self.binary {
            let sz = n.checked_mul(ty.size()).ok_or_else(|| self.err(section, "count overflow"))?;
            let b = self.bytes(section, sz)?;
            return Ok(decode(b, ty, true));
        }
        let rest = &self.b[self.pos..];
        if n > num::max_ascii_numbers(rest.len()) {
            return Err(self.err(section, format!("header count larger than file: {n} values cannot fit")));
        }
        let mut v = Vec::with_capacity(n);
        while v.len() < n {
            let Some((tok, next)) = next_token(self.b, self.pos) else {
                return Err(self.err(section, format!("truncated: {} of {n} values present", v.len())));
            };
            let x = parse(tok).ok_or_else(|| {
                self.err(
                    section,
                    format!("'{}' is not {what} ({} of {n} values read)", String::from_utf8_lossy(tok), v.len()),
                )
            })?;
            v.push(x);
            self.pos = next;
        }
        Ok(v)
    }
}

/// The values of one array: a binary file's bytes (big-endian, of the type), or an ASCII
/// file's numbers already parsed.
enum Vals<'a> {
    Bin(&'a [u8], Ty),
    F(Vec<f64>),
    I(Vec<i64>),
}

impl Vals<'_> {
    /// `k` when these offsets are those of cells of `k > 0` nodes each (`0, k, 2k, ...`, the
    /// last at most `size`), decoded on the fly.
    fn stride(&self, size: usize) -> Option<usize> {
        let (n, k) = match self {
            Vals::Bin(b, ty) => {
                (b.len() / ty.size(), *num::to_i64(b.get(ty.size()..2 * ty.size())?, *ty, true).first()?)
            }
            Vals::I(v) => (v.len(), *v.get(1)?),
            Vals::F(v) => (v.len(), *v.get(1)? as i64),
        };
        if n < 2 || k <= 0 || ((n - 1) as u64).checked_mul(k as u64)? > size as u64 {
            return None;
        }
        let ok = match self {
            Vals::Bin(b, ty) => num::is_multiples(b, *ty, true, k),
            _ => self.to_i64().iter().enumerate().all(|(i, &o)| o == i as i64 * k),
        };
        ok.then_some(k as usize)
    }

    /// Every value as i64 (a fresh vector).
    fn to_i64(&self) -> Vec<i64> {
        match self {
            Vals::Bin(b, ty) => num::to_i64(b, *ty, true),
            Vals::I(v) => v.clone(),
            Vals::F(v) => v.iter().map(|&x| x as i64).collect(),
        }
    }
}

/// Where the connectivity was read, to read it again for the message when an index turns
/// out to be past the points (the fast decode keeps only the largest index).
#[derive(Clone, Copy)]
enum ConnAt {
    /// 5.1 `CONNECTIVITY`: `size` values of `ty` at byte `pos`.
    Flat { pos: usize, size: usize, ty: Ty },
    /// Old `CELLS n size`: `size` int values at byte `pos`, a count before each cell's indices.
    Counted { pos: usize, n: usize, size: usize },
}

/// Old-layout cell lists (a count, then that many indices, per cell) read into a
/// connectivity and the end of each cell; the largest index as [`num::to_u32`] gives it.
fn counted_cells(c: &Cur, v: &[i64], n: usize, size: usize) -> Result<(Conn, Vec<usize>, u64)> {
    let mut offsets = Vec::with_capacity(n.min(size));
    let (mut i, mut total) = (0usize, 0usize);
    for cell in 0..n {
        let k = *v.get(i).ok_or_else(|| c.err("CELLS", format!("cell {cell}: list ends early")))?;
        if k < 0 || i + 1 + k as usize > v.len() {
            return Err(c.err("CELLS", format!("cell {cell}: bad node count {k}")));
        }
        total += k as usize;
        offsets.push(total);
        i += 1 + k as usize;
    }
    if i != size {
        return Err(c.err("CELLS", format!("size {size} but the cell lists take {i} values")));
    }
    let mut conn = Conn::zeroed(total);
    let (mut max, mut start) = (0u64, 0usize);
    let out = conn.as_mut_slice();
    for (cell, &end) in offsets.iter().enumerate() {
        // Cell `cell`'s indices follow its count, after the `cell` counts before it.
        let from = start + cell + 1;
        for (o, &x) in out[start..end].iter_mut().zip(&v[from..from + end - start]) {
            max = max.max(x as u64);
            *o = x as u32;
        }
        start = end;
    }
    Ok((conn, offsets, max))
}

/// `n` cells of four indices each, records of `rec` bytes in `b` that `quad` decodes (as i64;
/// `None`: the record is not one of four indices), decoded in parallel chunks of [`CHUNK`]
/// cells into a connectivity and, when the points are at hand (`pts` with their
/// [`degeneracy_bound`]), measured as tetrahedra in the same pass — a guess made before the
/// cell types are read, used by [`super::raw::build`] only if they are all tetrahedra. Returns
/// the connectivity, the volumes (None when not measured, or when an index is past the points)
/// and the largest index (as [`num::to_u32`] gives it), or `None` when a record is not four
/// indices.
fn quads(
    b: &[u8],
    rec: usize,
    quad: impl Fn(&[u8]) -> Option<[i64; 4]> + Sync,
    pts: Option<(&[[f32; 3]], f64)>,
) -> Option<(Conn, Option<Measured>, u64)> {
    let n = b.len() / rec;
    let b = &b[..n * rec];
    // Written below without being zeroed first (the decode is the first write).
    let mut tets: Vec<[u32; 4]> = Vec::with_capacity(n);
    let mut vol: Vec<f32> = Vec::with_capacity(if pts.is_some() { n } else { 0 });
    let (p, b3) = pts.unwrap_or((&[], 0.0));
    let np = p.len() as u64;
    let measuring = pts.is_some();
    let run = |k: usize, ts: &mut [MaybeUninit<[u32; 4]>], vs: &mut [MaybeUninit<f32>]| {
        let (mut max, mut sums, mut inside) = (0u64, Sums::default(), true);
        let b = &b[k * CHUNK * rec..][..ts.len() * rec];
        let whole = num::stream(b, rec, ts, |j, r, t| {
            let Some(q) = quad(r) else { return false };
            let m = (q[0] as u64).max(q[1] as u64).max(q[2] as u64).max(q[3] as u64);
            max = max.max(m);
            let q = [q[0] as u32, q[1] as u32, q[2] as u32, q[3] as u32];
            t.write(q);
            if measuring {
                inside &= m < np;
                vs[j].write(if m < np { sums.add(q, p, b3) } else { f32::NAN });
            }
            true
        });
        whole.then_some((max, inside.then_some(sums)))
    };
    let ts = &mut tets.spare_capacity_mut()[..n];
    let vs = if measuring { &mut vol.spare_capacity_mut()[..n] } else { &mut [][..] };
    let parts: Vec<(u64, Option<Sums>)> = num::par_chunks2(ts, vs, CHUNK, &run).into_iter().collect::<Option<_>>()?;
    // SAFETY: `b` holds exactly `n` records, one per spare element; the run of chunk `k` of the
    // elements reads the records of that chunk (as many as its elements), and every run
    // returned Some, which it does only after writing one tetrahedron (and, when measuring,
    // one volume) per record: all `n` elements of both are initialised.
    unsafe {
        tets.set_len(n);
        if measuring {
            vol.set_len(n);
        }
    }
    let max = parts.iter().map(|p| p.0).max().unwrap_or(0);
    let measured = match parts.iter().map(|p| p.1).collect::<Option<Vec<_>>>() {
        Some(ps) if measuring => Some(Measured::from_parts(vol, &ps)),
        _ => None,
    };
    Some((Conn::from_quads(tets), measured, max))
}

/// Points checked ([`check_point`]), converted and bounded as they are decoded (in parallel
/// for a binary file); the message refusing the first bad one otherwise.
fn points_of(v: &Vals) -> std::result::Result<(Vec<[f32; 3]>, Aabb), String> {
    /// What a run of points saw: their box (in f32, exact in f64) and the first bad one.
    struct Seen {
        lo: [f32; 3],
        hi: [f32; 3],
        bad: Option<String>,
    }
    impl Seen {
        fn new() -> Seen {
            Seen { lo: [f32::INFINITY; 3], hi: [f32::NEG_INFINITY; 3], bad: None }
        }
        #[inline(always)]
        fn add(&mut self, i: usize, p: [f64; 3]) -> [f32; 3] {
            match check_point(i, p) {
                Ok(q) => {
                    for k in 0..3 {
                        self.lo[k] = self.lo[k].min(q[k]);
                        self.hi[k] = self.hi[k].max(q[k]);
                    }
                    q
                }
                Err(m) => {
                    self.bad.get_or_insert(m);
                    [0.0; 3]
                }
            }
        }
    }
    struct Points;
    impl num::Visit for Points {
        type Out = (Vec<[f32; 3]>, Vec<Seen>);
        fn run<T: num::Num, const BE: bool>(self, b: &[u8]) -> Self::Out {
            let s = T::SIZE;
            num::records(b, 3 * s, Seen::new, |seen, i, r| {
                let g = |k: usize| T::get::<BE>(&r[k * s..(k + 1) * s]).f64();
                seen.add(i, [g(0), g(1), g(2)])
            })
        }
    }
    let (pts, parts) = match v {
        Vals::Bin(b, ty) => num::visit(b, *ty, true, Points),
        Vals::F(v) => {
            let mut seen = Seen::new();
            let pts = v.chunks_exact(3).enumerate().map(|(i, p)| seen.add(i, [p[0], p[1], p[2]])).collect();
            (pts, vec![seen])
        }
        Vals::I(v) => {
            let mut seen = Seen::new();
            let pts = v.chunks_exact(3).enumerate().map(|(i, p)| seen.add(i, [p[0] as f64, p[1] as f64, p[2] as f64]));
            (pts.collect(), vec![seen])
        }
    };
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in parts {
        if let Some(m) = p.bad {
            return Err(m);
        }
        for k in 0..3 {
            lo[k] = lo[k].min(p.lo[k]);
            hi[k] = hi[k].max(p.hi[k]);
        }
    }
    // (No points: ±inf, the empty box.)
    Ok((pts, Aabb { min: lo.map(|x| x as f64), max: hi.map(|x| x as f64) }))
}

/// [`quads`] over a 5.1 `CONNECTIVITY` of four-node cells (the visitor of its type).
struct FlatQuads<'p> {
    pts: Option<(&'p [[f32; 3]], f64)>,
}

impl num::Visit for FlatQuads<'_> {
    type Out = Option<(Conn, Option<Measured>, u64)>;
    fn run<T: num::Num, const BE: bool>(self, b: &[u8]) -> Self::Out {
        let s = T::SIZE;
        let quad = |r: &[u8]| {
            Some([
                T::get::<BE>(&r[..s]).i64(),
                T::get::<BE>(&r[s..2 * s]).i64(),
                T::get::<BE>(&r[2 * s..3 * s]).i64(),
                T::get::<BE>(&r[3 * s..]).i64(),
            ])
        };
        quads(b, 4 * s, quad, self.pts)
    }
}

/// A record of old-layout lists of four-node cells (five big-endian ints: a count and the
/// indices); `None` when its count is not 4.
fn counted_quad(r: &[u8]) -> Option<[i64; 4]> {
    let int = |j: usize| i32::from_be_bytes([r[4 * j], r[4 * j + 1], r[4 * j + 2], r[4 * j + 3]]) as i64;
    (int(0) == 4).then(|| [int(1), int(2), int(3), int(4)])
}

/// Old-layout cell lists of a binary file when every cell has `k` nodes (`b` holds `n`
/// records of a big-endian int count `k` and `k` int indices), decoded in parallel; `None`
/// when a count differs (the caller then reads the lists one by one).
fn counted_uniform(b: &[u8], n: usize, k: usize) -> Option<(Conn, u64)> {
    let rec = 4 * (k + 1);
    if b.len() != n.checked_mul(rec)? {
        return None;
    }
    let mut conn = Conn::zeroed(n * k);
    if k == 0 {
        return b.chunks_exact(4).all(|r| r == [0, 0, 0, 0]).then_some((conn, 0));
    }
    const CELLS: usize = 1 << 15;
    let maxima = num::par_chunks(conn.as_mut_slice(), CELLS * k, &|ch, o| -> Option<u64> {
        let mut max = 0u64;
        let b = &b[ch * CELLS * rec..][..o.len() / k * rec];
        for (r, o) in b.chunks_exact(rec).zip(o.chunks_exact_mut(k)) {
            if i32::from_be_bytes([r[0], r[1], r[2], r[3]]) as i64 != k as i64 {
                return None;
            }
            for (x, o) in r[4..].chunks_exact(4).zip(o) {
                let v = i32::from_be_bytes([x[0], x[1], x[2], x[3]]) as i64;
                max = max.max(v as u64);
                *o = v as u32;
            }
        }
        Some(max)
    });
    let max = maxima.into_iter().try_fold(0, |a, m| m.map(|m| a.max(m)))?;
    Some((conn, max))
}

/// The first legacy keyword that starts a line (`\nKEYWORD `) inside `s`, if any.
fn keyword_line_in(s: &[u8]) -> Option<&'static str> {
    for i in memchr::memchr_iter(b'\n', s) {
        let rest = &s[i + 1..];
        if !rest.first().is_some_and(|c| c.is_ascii_uppercase()) {
            continue;
        }
        if let Some(k) =
            KEYWORDS.iter().find(|k| rest.len() > k.len() && rest.starts_with(k.as_bytes()) && rest[k.len()] == b' ')
        {
            return Some(k);
        }
    }
    None
}

fn next_token(b: &[u8], mut p: usize) -> Option<(&[u8], usize)> {
    while p < b.len() && b[p].is_ascii_whitespace() {
        p += 1;
    }
    if p >= b.len() {
        return None;
    }
    let s = p;
    while p < b.len() && !b[p].is_ascii_whitespace() {
        p += 1;
    }
    Some((&b[s..p], p))
}

/// Undoes VTK's `%XX` escapes in array names (`Nodal%20Stress`).
fn unescape(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = |c: u8| (c as char).to_digit(16);
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn words(l: &[u8]) -> Vec<String> {
    num::tokens(l).map(|t| String::from_utf8_lossy(t).into_owned()).collect()
}

/// Where attribute arrays currently go.
#[derive(Clone, Copy, PartialEq)]
enum Target {
    None,
    Point(usize),
    Cell(usize),
}

/// What a legacy file holds: an unstructured grid checked while decoded, or a structured
/// grid's cells (`io::grid`) for the general assembly.
pub enum Legacy {
    /// `DATASET UNSTRUCTURED_GRID`.
    Unstructured(Checked),
    /// `STRUCTURED_POINTS`, `RECTILINEAR_GRID` or `STRUCTURED_GRID`.
    Grid(super::raw::RawMesh),
}

/// Reads a legacy file (either kind), with its format name.
pub fn read_any(file: &str, bytes: &[u8]) -> Result<(Legacy, String)> {
    let mut c = Cur { b: bytes, pos: 0, file, binary: false };
    let h = header(&mut c)?;
    if GRID_KINDS.iter().any(|k| h.kind.eq_ignore_ascii_case(k)) {
        let (raw, f) = read_grid(c, &h)?;
        return Ok((Legacy::Grid(raw), f));
    }
    read_unstructured(c, h).map(|(c, f)| (Legacy::Unstructured(c), f))
}

/// The structured datasets, read by [`read_any`] through `io::grid`.
const GRID_KINDS: [&str; 3] = ["STRUCTURED_POINTS", "RECTILINEAR_GRID", "STRUCTURED_GRID"];

/// What a legacy file's first four lines say.
struct Header {
    version: String,
    /// The dataset kind as written (`UNSTRUCTURED_GRID`, ...).
    kind: String,
}

/// Reads the magic line, the title, the encoding (setting `c.binary`) and the `DATASET` line.
fn header(c: &mut Cur) -> Result<Header> {
    let magic = c.line().unwrap_or_default();
    let magic_s = String::from_utf8_lossy(magic).trim().to_string();
    let version = magic_s.strip_prefix("# vtk DataFile Version").map(|v| v.trim().to_string()).ok_or_else(|| {
        c.err("header", format!("bad magic: first line is '{magic_s}', not '# vtk DataFile Version x.y'"))
    })?;
    // Title line: may be empty, so take the raw next line.
    let rest = &c.b[c.pos.min(c.b.len())..];
    let end = memchr::memchr(b'\n', rest).map(|e| e + 1).unwrap_or(rest.len());
    c.pos += end;
    let enc = words(c.line().unwrap_or_default());
    match enc.first().map(|s| s.to_ascii_uppercase()).as_deref() {
        Some("ASCII") => {}
        Some("BINARY") => c.binary = true,
        other => return Err(c.err("header", format!("expected ASCII or BINARY, found {other:?}"))),
    }
    let ds = words(c.line().unwrap_or_default());
    if ds.len() < 2 || !ds[0].eq_ignore_ascii_case("DATASET") {
        return Err(c.err("DATASET", format!("expected 'DATASET UNSTRUCTURED_GRID', found '{}'", ds.join(" "))));
    }
    Ok(Header { version, kind: ds[1].clone() })
}

/// The structured datasets: `DIMENSIONS` and `ORIGIN`/`SPACING` (or `ASPECT_RATIO`),
/// `X_COORDINATES`/`Y_COORDINATES`/`Z_COORDINATES`, or `POINTS`; then `POINT_DATA`/`CELL_DATA`
/// with `SCALARS` (and `LOOKUP_TABLE`), `VECTORS`, `NORMALS`, `TENSORS` and `FIELD` arrays.
fn read_grid(mut c: Cur, h: &Header) -> Result<(super::raw::RawMesh, String)> {
    use super::grid::{Grid, Positions};
    let (file, version, kind) = (c.file, &h.version, h.kind.to_ascii_uppercase());
    let nums3 = |c: &Cur, sec: &str, w: &[String]| -> Result<[f64; 3]> {
        let v: Option<Vec<f64>> = w.get(1..4).and_then(|t| t.iter().map(|x| x.parse().ok()).collect());
        v.and_then(|v| v.try_into().ok()).ok_or_else(|| c.err(sec, "needs 3 numbers"))
    };
    let (mut dims, mut origin, mut spacing) = (None::<[usize; 3]>, [0.0; 3], [1.0; 3]);
    let mut coords: [Option<Vec<f64>>; 3] = [None, None, None];
    let mut points: Option<Vec<[f64; 3]>> = None;
    let (mut point_fields, mut cell_fields) = (Vec::new(), Vec::new());
    let mut target: Option<(bool, usize)> = None;
    while let Some(l) = c.line() {
        let w = words(l);
        let kw = w[0].to_ascii_uppercase();
        match kw.as_str() {
            "DIMENSIONS" => {
                let d = [1, 2, 3].map(|i| w.get(i).and_then(|x| x.parse::<usize>().ok()));
                dims = Some([d[0], d[1], d[2]].map(|x| x.unwrap_or(0)));
                if d.iter().any(|x| x.is_none()) {
                    return Err(c.err("DIMENSIONS", "needs 3 counts"));
                }
            }
            "ORIGIN" => origin = nums3(&c, "ORIGIN", &w)?,
            "SPACING" | "ASPECT_RATIO" => spacing = nums3(&c, &kw, &w)?,
            "X_COORDINATES" | "Y_COORDINATES" | "Z_COORDINATES" => {
                let n = c.count(&kw, w.get(1))?;
                let ty = c.ty(&kw, w.get(2).map(String::as_str).unwrap_or("float"))?;
                coords[(kw.as_bytes()[0] - b'X') as usize] = Some(c.floats(&kw, n, ty)?);
            }
            "POINTS" => {
                let n = c.count("POINTS", w.get(1))?;
                let ty = c.ty("POINTS", w.get(2).map(String::as_str).unwrap_or("float"))?;
                let v = c.floats("POINTS", n.checked_mul(3).ok_or_else(|| c.err("POINTS", "count overflow"))?, ty)?;
                points = Some(v.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect());
            }
            "POINT_DATA" => target = Some((true, c.count("POINT_DATA", w.get(1))?)),
            "CELL_DATA" => target = Some((false, c.count("CELL_DATA", w.get(1))?)),
            "SCALARS" | "VECTORS" | "NORMALS" | "TENSORS" => {
                let (point, n) = target.ok_or_else(|| c.err(&kw, "attribute data before POINT_DATA/CELL_DATA"))?;
                let name = unescape(w.get(1).ok_or_else(|| c.err(&kw, "no name"))?);
                let (comps, tyname) = match kw.as_str() {
                    "SCALARS" => (w.get(3).and_then(|s| s.parse().ok()).unwrap_or(1), w.get(2).cloned()),
                    "TENSORS" => (9, w.get(2).cloned()),
                    _ => (3, w.get(2).cloned()),
                };
                if comps == 0 || comps > 1 << 12 {
                    return Err(c.err(&kw, format!("bad component count {comps}")));
                }
                let ty = c.ty(&kw, tyname.as_deref().unwrap_or("float"))?;
                if kw == "SCALARS" && c.peek_word().is_some_and(|t| t.eq_ignore_ascii_case(b"LOOKUP_TABLE")) {
                    c.line();
                }
                let values = c.floats(&format!("{kw} {name}"), n.saturating_mul(comps), ty)?;
                let f = RawField { name, components: comps, values };
                if point { &mut point_fields } else { &mut cell_fields }.push(f);
            }
            "FIELD" => {
                let (point, t) = target.ok_or_else(|| c.err("FIELD", "FIELD data before POINT_DATA/CELL_DATA"))?;
                for _ in 0..c.count("FIELD", w.get(2))? {
                    let Some((name, comps, tuples, ty)) = field_header(&mut c)? else { continue };
                    let sec = format!("FIELD {name}");
                    let n = comps.checked_mul(tuples).ok_or_else(|| c.err(&sec, "count overflow"))?;
                    if tuples == t {
                        let f = RawField { name, components: comps, values: c.floats(&sec, n, ty)? };
                        if point { &mut point_fields } else { &mut cell_fields }.push(f);
                    } else {
                        c.skip(&sec, n, ty)?;
                    }
                }
            }
            "METADATA" => skip_metadata_body(&mut c),
            "LOOKUP_TABLE" => {
                let k = c.count("LOOKUP_TABLE", w.get(2))?;
                c.skip("LOOKUP_TABLE", k.saturating_mul(4), if c.binary { Ty::U8 } else { Ty::F32 })?;
            }
            _ => {
                let shown: String = String::from_utf8_lossy(&l[..l.len().min(40)]).into_owned();
                return Err(c.err("keyword", format!("unexpected '{shown}' in a {kind} dataset")));
            }
        }
    }
    let d = dims.ok_or_else(|| c.err("DIMENSIONS", "missing section: no DIMENSIONS"))?;
    let extent = [0, d[0] as i64 - 1, 0, d[1] as i64 - 1, 0, d[2] as i64 - 1];
    let positions = match kind.as_str() {
        "STRUCTURED_POINTS" => {
            Positions::Image { origin, spacing, direction: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] }
        }
        "RECTILINEAR_GRID" => {
            let [x, y, z] = coords;
            let missing =
                || c.err("X_COORDINATES", "missing section: a RECTILINEAR_GRID needs X_, Y_ and Z_COORDINATES");
            Positions::Rectilinear([x.ok_or_else(missing)?, y.ok_or_else(missing)?, z.ok_or_else(missing)?])
        }
        _ => Positions::Points(points.ok_or_else(|| c.err("POINTS", "missing section: no POINTS"))?),
    };
    let raw = Grid { extent, positions }.into_raw(file, point_fields, cell_fields)?;
    let fmt = format!("legacy VTK {version} {} {kind}", if c.binary { "BINARY" } else { "ASCII" });
    Ok((raw, fmt))
}

/// Reads an unstructured grid after its header into [`Checked`] arrays (indices in range,
/// coordinates finite and within f32, point data converted with its ranges) and a format
/// description; refuses the dataset kinds pbvr does not read.
fn read_unstructured(mut c: Cur, h: Header) -> Result<(Checked, String)> {
    let (file, Header { version, kind }) = (c.file, h);
    if !kind.eq_ignore_ascii_case("UNSTRUCTURED_GRID") {
        return Err(c.err(
            "DATASET",
            format!(
                "DATASET {kind} is not a volume pbvr reads (UNSTRUCTURED_GRID, STRUCTURED_POINTS, RECTILINEAR_GRID, \
                 STRUCTURED_GRID)"
            ),
        ));
    }
    let mut points: Option<(Vec<[f32; 3]>, Aabb)> = None;
    let mut cells: Option<(Conn, Ends, u64, ConnAt, Option<Measured>)> = None;
    let mut types: Option<Vec<u8>> = None;
    let mut point_fields: Vec<Field> = Vec::new();
    let mut cell_fields: Vec<RawField> = Vec::new();
    let mut ncells_decl = 0usize;
    let mut target = Target::None;
    while let Some(l) = c.line() {
        let w = words(l);
        let kw = w[0].to_ascii_uppercase();
        match kw.as_str() {
            "POINTS" => {
                let n = c.count("POINTS", w.get(1))?;
                let ty = c.ty("POINTS", w.get(2).map(String::as_str).unwrap_or("float"))?;
                let v =
                    c.vals("POINTS", n.checked_mul(3).ok_or_else(|| c.err("POINTS", "count overflow"))?, ty, false)?;
                points = Some(points_of(&v).map_err(|m| c.err("POINTS", m))?);
                if let Some(cells) = cells.as_mut() {
                    // Volumes taken with earlier points no longer hold.
                    cells.4 = None;
                }
            }
            "CELLS" => {
                let n = c.count("CELLS", w.get(1))?;
                let size = c.count("CELLS", w.get(2))?;
                if c.peek_word().is_some_and(|t| t.eq_ignore_ascii_case(b"OFFSETS")) {
                    let lo = words(c.line().unwrap_or_default());
                    let ty = c.ty("OFFSETS", lo.get(1).map(String::as_str).unwrap_or("vtktypeint64"))?;
                    let offs = c.vals("OFFSETS", n, ty, true)?;
                    let lc = words(c.line().unwrap_or_default());
                    if !lc.first().is_some_and(|s| s.eq_ignore_ascii_case("CONNECTIVITY")) {
                        return Err(c.err("CONNECTIVITY", "expected CONNECTIVITY after OFFSETS"));
                    }
                    let ty = c.ty("CONNECTIVITY", lc.get(1).map(String::as_str).unwrap_or("vtktypeint64"))?;
                    // Offsets: equal cells (the usual tetrahedra) are recognised without a copy.
                    let ends = match offs.stride(size) {
                        Some(k) => Ends::Stride(k),
                        None => {
                            let offs = offs.to_i64();
                            if offs.first().is_some_and(|&o| o != 0) {
                                return Err(c.err("OFFSETS", "the first offset is not 0"));
                            }
                            let mut prev = 0i64;
                            let mut list = Vec::with_capacity(offs.len().saturating_sub(1));
                            for (i, &o) in offs.iter().enumerate().skip(1) {
                                if o < prev || o as u64 > size as u64 {
                                    return Err(
                                        c.err("OFFSETS", format!("offset {i} = {o} out of order or past {size}"))
                                    );
                                }
                                prev = o;
                                list.push(o as usize);
                            }
                            Ends::List(list)
                        }
                    };
                    let at = ConnAt::Flat { pos: c.pos, size, ty };
                    let nc = n.saturating_sub(1);
                    let pts = points.as_ref().map(|(p, b)| (p.as_slice(), degeneracy_bound(b)));
                    let (conn, measured, max) = match c.vals("CONNECTIVITY", size, ty, true)? {
                        Vals::Bin(b, ty) if matches!(ends, Ends::Stride(4)) && size == 4 * nc => {
                            num::visit(b, ty, true, FlatQuads { pts }).ok_or_else(|| {
                                c.err("CONNECTIVITY", format!("{size} values are not {nc} records of four indices"))
                            })?
                        }
                        Vals::Bin(b, ty) => {
                            let mut conn = Conn::zeroed(size);
                            let max = num::to_u32(b, ty, true, conn.as_mut_slice());
                            (conn, None, max)
                        }
                        v => {
                            let v = v.to_i64();
                            let mut conn = Conn::zeroed(v.len());
                            let mut max = 0u64;
                            for (o, &x) in conn.as_mut_slice().iter_mut().zip(&v) {
                                max = max.max(x as u64);
                                *o = x as u32;
                            }
                            (conn, None, max)
                        }
                    };
                    cells = Some((conn, ends, max, at, measured));
                    ncells_decl = nc;
                } else {
                    let at = ConnAt::Counted { pos: c.pos, n, size };
                    let pts = points.as_ref().map(|(p, b)| (p.as_slice(), degeneracy_bound(b)));
                    let v = c.vals("CELLS", size, Ty::I32, true)?;
                    // Every cell with the same node count (a file of tetrahedra): decoded in
                    // parallel with no intermediate (tetrahedra measured as they are decoded);
                    // otherwise the lists one by one.
                    let fast = match &v {
                        Vals::Bin(b, _) if n > 0 && size == 5 * n => quads(b, 20, counted_quad, pts)
                            .map(|(conn, measured, max)| (conn, Ends::Stride(4), max, measured)),
                        Vals::Bin(b, _) if n > 0 && size >= n && size % n == 0 => {
                            let k = size / n - 1;
                            counted_uniform(b, n, k).map(|(conn, max)| (conn, Ends::Stride(k), max, None))
                        }
                        _ => None,
                    };
                    let (conn, ends, max, measured) = match fast {
                        Some(f) => f,
                        None => {
                            let (conn, offsets, max) = counted_cells(&c, &v.to_i64(), n, size)?;
                            (conn, Ends::List(offsets), max, None)
                        }
                    };
                    cells = Some((conn, ends, max, at, measured));
                    ncells_decl = n;
                }
            }
            "CELL_TYPES" => {
                let n = c.count("CELL_TYPES", w.get(1))?;
                let v = c.vals("CELL_TYPES", n, Ty::I32, true)?;
                // Converted in one branch-free pass; the first bad code found again for the message.
                let (t, bad): (Vec<u8>, bool) = match &v {
                    Vals::Bin(b, _) => {
                        let (t, bad) = num::records(
                            b,
                            4,
                            || false,
                            |bad, _, r| {
                                let x = i32::from_be_bytes([r[0], r[1], r[2], r[3]]);
                                *bad |= !(0..=255).contains(&x);
                                x as u8
                            },
                        );
                        (t, bad.contains(&true))
                    }
                    v => {
                        let v = v.to_i64();
                        (v.iter().map(|&x| x as u8).collect(), v.iter().any(|x| !(0..=255).contains(x)))
                    }
                };
                if bad {
                    let (i, x) =
                        v.to_i64().into_iter().enumerate().find(|(_, x)| !(0..=255).contains(x)).unwrap_or_default();
                    return Err(c.err("CELL_TYPES", format!("cell {i}: bad type {x}")));
                }
                types = Some(t);
            }
            "POINT_DATA" => target = Target::Point(c.count("POINT_DATA", w.get(1))?),
            "CELL_DATA" => target = Target::Cell(c.count("CELL_DATA", w.get(1))?),
            "SCALARS" | "VECTORS" | "NORMALS" | "TENSORS" | "TENSORS6" | "TEXTURE_COORDINATES" => {
                let n = match target {
                    Target::Point(n) | Target::Cell(n) => n,
                    Target::None => return Err(c.err(&kw, "attribute data before POINT_DATA/CELL_DATA")),
                };
                let name = unescape(w.get(1).ok_or_else(|| c.err(&kw, "no name"))?);
                let (comps, tyname) = match kw.as_str() {
                    "SCALARS" => {
                        let k = w.get(3).and_then(|s| s.parse::<usize>().ok()).unwrap_or(1);
                        (k, w.get(2).cloned().unwrap_or_else(|| "float".into()))
                    }
                    "TEXTURE_COORDINATES" => (
                        w.get(2).and_then(|s| s.parse::<usize>().ok()).unwrap_or(2),
                        w.get(3).cloned().unwrap_or_else(|| "float".into()),
                    ),
                    "TENSORS" => (9, w.get(2).cloned().unwrap_or_else(|| "float".into())),
                    "TENSORS6" => (6, w.get(2).cloned().unwrap_or_else(|| "float".into())),
                    _ => (3, w.get(2).cloned().unwrap_or_else(|| "float".into())),
                };
                if comps == 0 || comps > 1 << 12 {
                    return Err(c.err(&kw, format!("bad component count {comps}")));
                }
                let ty = c.ty(&kw, &tyname)?;
                if kw == "SCALARS" && c.peek_word().is_some_and(|t| t.eq_ignore_ascii_case(b"LOOKUP_TABLE")) {
                    c.line();
                }
                let sec = format!("{kw} {name}");
                if let Target::Point(_) = target {
                    point_fields.push(c.field(&sec, name, comps, n.saturating_mul(comps), ty)?);
                } else {
                    let values = c.floats(&sec, n.saturating_mul(comps), ty)?;
                    cell_fields.push(RawField { name, components: comps, values });
                }
            }
            "COLOR_SCALARS" => {
                let n = match target {
                    Target::Point(n) | Target::Cell(n) => n,
                    Target::None => 0,
                };
                let k = c.count("COLOR_SCALARS", w.get(2))?;
                let ty = if c.binary { Ty::U8 } else { Ty::F32 };
                c.skip("COLOR_SCALARS", n.saturating_mul(k), ty)?;
            }
            "LOOKUP_TABLE" => {
                let k = c.count("LOOKUP_TABLE", w.get(2))?;
                let ty = if c.binary { Ty::U8 } else { Ty::F32 };
                c.skip("LOOKUP_TABLE", k.saturating_mul(4), ty)?;
            }
            "FIELD" => {
                let na = c.count("FIELD", w.get(2))?;
                for _ in 0..na {
                    let Some((name, comps, tuples, ty)) = field_header(&mut c)? else { continue };
                    let sec = format!("FIELD {name}");
                    let n = comps.checked_mul(tuples).ok_or_else(|| c.err(&sec, "count overflow"))?;
                    match target {
                        Target::Point(t) if t == tuples => point_fields.push(c.field(&sec, name, comps, n, ty)?),
                        Target::Cell(t) if t == tuples => {
                            let values = c.floats(&sec, n, ty)?;
                            cell_fields.push(RawField { name, components: comps, values });
                        }
                        _ => c.skip(&sec, n, ty)?,
                    }
                }
            }
            "METADATA" => skip_metadata_body(&mut c),
            "GLOBAL_IDS" | "PEDIGREE_IDS" => {
                let n = match target {
                    Target::Point(n) | Target::Cell(n) => n,
                    Target::None => 0,
                };
                let ty = c.ty(&kw, w.get(2).map(String::as_str).unwrap_or("int"))?;
                c.skip(&kw, n, ty)?;
            }
            _ => {
                let shown: String = String::from_utf8_lossy(&l[..l.len().min(40)]).into_owned();
                c.pos -= 1.min(c.pos);
                return Err(c.err("keyword", format!("unexpected '{shown}' (not a legacy VTK keyword)")));
            }
        }
    }
    let Some((points, bounds)) = points else {
        return Err(c.err("POINTS", "missing section: no POINTS"));
    };
    let (Some((conn, ends, max, at, measured)), Some(types)) = (cells, types) else {
        return Err(c.err("CELLS", "missing section: no CELLS/CELL_TYPES"));
    };
    if types.len() != ncells_decl {
        return Err(c.err("CELL_TYPES", format!("{} cell types for {ncells_decl} cells", types.len())));
    }
    let np = points.len();
    if max >= np as u64 {
        return Err(index_error(&mut c, at, &ends, np));
    }
    let nc = types.len();
    let wrong = |n: usize, (name, len, k): (&String, usize, usize)| (len != n * k).then(|| (name.clone(), len / k));
    let bad_point = point_fields.iter().find_map(|f| wrong(np, (&f.name, f.values.len(), f.components)));
    let bad_cell = cell_fields.iter().find_map(|f| wrong(nc, (&f.name, f.values.len(), f.components)));
    for (loc, n, found) in [("POINT_DATA", np, bad_point), ("CELL_DATA", nc, bad_cell)] {
        if let Some((name, tuples)) = found {
            return Err(c.err(loc, format!("wrong array length: '{name}' has {tuples} tuples, the mesh {n}")));
        }
    }
    let fmt = format!("legacy VTK {version} {}", if c.binary { "BINARY" } else { "ASCII" });
    let checked = Checked {
        points,
        bounds,
        conn,
        ends,
        types,
        point_fields,
        cell_fields,
        measured,
        notes: Vec::new(),
        file: file.into(),
        grid: None,
    };
    Ok((checked, fmt))
}

/// The refusal of a connectivity with an index outside `0..np`: the cell list is read again
/// as it is in the file (the fast decode keeps only the largest index), to name the first
/// such index, its cell and its value.
fn index_error(c: &mut Cur, at: ConnAt, ends: &Ends, np: usize) -> Error {
    let bad = |v: i64| v < 0 || v as u64 >= np as u64;
    let (section, pos, found) = match at {
        ConnAt::Flat { pos, size, ty } => {
            c.pos = pos;
            let found = c.vals("CONNECTIVITY", size, ty, true).ok().and_then(|v| {
                let v = v.to_i64();
                let i = v.iter().position(|&x| bad(x))?;
                let cell = match ends {
                    Ends::Stride(k) => i / k,
                    Ends::List(offsets) => offsets.partition_point(|&e| e <= i),
                };
                Some((cell, v[i]))
            });
            ("CONNECTIVITY", pos, found)
        }
        ConnAt::Counted { pos, n, size } => {
            c.pos = pos;
            let found = c.vals("CELLS", size, Ty::I32, true).ok().and_then(|v| {
                let v = v.to_i64();
                let mut i = 0usize;
                for cell in 0..n {
                    let k = usize::try_from(*v.get(i)?).ok()?;
                    if let Some(&x) = v.get(i + 1..i + 1 + k)?.iter().find(|&&x| bad(x)) {
                        return Some((cell, x));
                    }
                    i += 1 + k;
                }
                None
            });
            ("CELLS", pos, found)
        }
    };
    // The message's line is that of the cell list.
    c.pos = pos;
    match found {
        Some((cell, v)) => c.err(section, index_message(cell, v, np)),
        None => c.err(section, format!("cell index out of range: an index is past the {np} points")),
    }
}

/// The header of one array of a `FIELD` block (after any `METADATA`): name, components,
/// tuples and type; `None` for a `NULL_ARRAY`.
fn field_header(c: &mut Cur) -> Result<Option<(String, usize, usize, Ty)>> {
    skip_metadata(c);
    let a = words(c.line().ok_or_else(|| c.err("FIELD", "truncated: array header missing"))?);
    if a[0] == "NULL_ARRAY" {
        return Ok(None);
    }
    let name = unescape(&a[0]);
    let (comps, tuples) = (c.count("FIELD", a.get(1))?, c.count("FIELD", a.get(2))?);
    let ty = c.ty("FIELD", a.get(3).map(String::as_str).unwrap_or("float"))?;
    if comps == 0 {
        return Err(c.err("FIELD", format!("array {name}: 0 components")));
    }
    Ok(Some((name, comps, tuples, ty)))
}

/// Skips a `METADATA` block if one starts here.
fn skip_metadata(c: &mut Cur) {
    if c.peek_word().is_some_and(|t| t.eq_ignore_ascii_case(b"METADATA")) {
        c.line();
        skip_metadata_body(c);
    }
}

/// Skips METADATA lines up to the blank line that ends the block.
fn skip_metadata_body(c: &mut Cur) {
    while c.pos < c.b.len() {
        let rest = &c.b[c.pos..];
        let end = memchr::memchr(b'\n', rest).unwrap_or(rest.len());
        c.pos += (end + 1).min(rest.len());
        if rest[..end].iter().all(|b| b.is_ascii_whitespace()) {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unescapes_names() {
        assert_eq!(unescape("Nodal%20Stress-0"), "Nodal Stress-0");
        assert_eq!(unescape("a%2"), "a%2");
        assert_eq!(unescape("100%"), "100%");
    }
}
