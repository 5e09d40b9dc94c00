//! Loading: turns a user's file into a validated tetrahedral [`Mesh`] plus a
//! [`LoadReport`] of what was read, split, fixed or dropped. The reader is
//! chosen by content sniffing first (`# vtk DataFile`, `<VTKFile`,
//! `$MeshFormat`), then by extension; the VTU and Gmsh readers produce a
//! [`raw::RawMesh`] that [`raw::assemble`] validates and splits, the legacy
//! reader checks while it decodes and hands its arrays to the same split
//! ([`raw::build`]) directly.

mod gmsh;
pub mod grid;
mod legacy;
mod num;
pub(crate) mod raw;
mod vtu;
mod vtu_write;
pub mod wire;

pub use raw::cell_type_name;
pub use vtu_write::write_vtu;

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a load did, for `pbvr info` and the logs.
#[derive(Clone, Debug, Default)]
pub struct LoadReport {
    /// Cells in the file by VTK type name (`tetra`, `hexahedron`, `quadratic_tetra`, ...).
    pub cells_in: BTreeMap<String, usize>,
    /// Non-volume cells (0D/1D/2D, polyhedra) skipped.
    pub skipped_cells: usize,
    /// Original tetrahedra with negative volume whose orientation was fixed.
    pub inverted_fixed: usize,
    /// Zero-volume tetrahedra (original or from splitting) dropped.
    pub degenerate_dropped: usize,
    /// Free-form remarks (quadratic cells used by corners, non-finite values, ...).
    pub notes: Vec<String>,
    /// Wall time of the load.
    pub load_seconds: f64,
    /// For a `.pvd` series: every `(time, file)`; the first one is loaded.
    pub series: Option<Vec<(f64, PathBuf)>>,
    /// Short description of the format read (`VTU`, `legacy VTK`, `Gmsh 4.1`, ...).
    pub format: String,
}

/// A loaded mesh and its report.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// The validated tetrahedral mesh.
    pub mesh: Mesh,
    /// What the load did.
    pub report: LoadReport,
}

/// File formats the loader knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Legacy VTK `.vtk`.
    Legacy,
    /// VTK XML `.vtu`.
    Vtu,
    /// Parallel VTK XML `.pvtu`.
    Pvtu,
    /// VTK XML collection `.pvd`.
    Pvd,
    /// Gmsh `.msh`.
    Gmsh,
}

/// Picks the format from the first bytes, falling back to the extension.
pub fn detect(path: &Path, head: &[u8]) -> Option<Format> {
    let h = &head[..head.len().min(4096)];
    let start = h.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(0);
    let t = &h[start..];
    if t.starts_with(b"# vtk DataFile") {
        return Some(Format::Legacy);
    }
    if t.starts_with(b"$MeshFormat") {
        return Some(Format::Gmsh);
    }
    if let Some(p) = memchr::memmem::find(h, b"<VTKFile") {
        let tag = &h[p..h.len().min(p + 400)];
        if memchr::memmem::find(tag, b"\"Collection\"").is_some() {
            return Some(Format::Pvd);
        }
        for parallel in
            [&b"\"PUnstructuredGrid\""[..], b"\"PImageData\"", b"\"PRectilinearGrid\"", b"\"PStructuredGrid\""]
        {
            if memchr::memmem::find(tag, parallel).is_some() {
                return Some(Format::Pvtu);
            }
        }
        return Some(Format::Vtu);
    }
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "vtk" => Some(Format::Legacy),
        "vtu" | "vti" | "vtr" | "vts" => Some(Format::Vtu),
        "pvtu" | "pvti" | "pvtr" | "pvts" => Some(Format::Pvtu),
        "pvd" => Some(Format::Pvd),
        "msh" => Some(Format::Gmsh),
        _ => None,
    }
}

/// The report's format name of a VTK XML file: by its dataset type (`VTI`, `PVTR`, …), else
/// `default`.
fn xml_format(bytes: &[u8], default: &str) -> String {
    let head = &bytes[..bytes.len().min(4096)];
    for (kind, name) in [
        ("\"ImageData\"", "VTI"),
        ("\"RectilinearGrid\"", "VTR"),
        ("\"StructuredGrid\"", "VTS"),
        ("\"PImageData\"", "PVTI"),
        ("\"PRectilinearGrid\"", "PVTR"),
        ("\"PStructuredGrid\"", "PVTS"),
    ] {
        if memchr::memmem::find(head, kind.as_bytes()).is_some() {
            return name.into();
        }
    }
    default.into()
}

/// Builds a mesh from arrays a program already holds (points, cells with VTK type codes, point
/// and cell data), with exactly the readers' validation and report: indices and coordinates
/// checked, volume cells split into tetrahedra, inverted cells fixed, zero-volume ones dropped.
pub fn from_arrays(arrays: raw::RawMesh) -> Result<Loaded> {
    let mut arrays = arrays;
    if arrays.file.is_empty() {
        arrays.file = "(arrays)".into();
    }
    let mut l = raw::assemble(arrays)?;
    l.report.format = "arrays".into();
    Ok(l)
}

/// Loads any supported file (see `docs/formats.md`).
pub fn load(path: &Path) -> Result<Loaded> {
    load_with_progress(path, &|_| {})
}

/// Like [`load`], calling `progress` with the fraction done (0..=1) now and then.
pub fn load_with_progress(path: &Path, progress: &dyn Fn(f64)) -> Result<Loaded> {
    let t0 = web_time::Instant::now();
    let bytes = FileBytes::open(path)?;
    let mut l = load_bytes(path, bytes.as_slice(), progress)?;
    // Unmapped (or freed) inside the timed span: it is part of the load's cost (~1 ms for a
    // 21 MB mapping two threads read).
    drop(bytes);
    l.report.load_seconds = t0.elapsed().as_secs_f64();
    progress(1.0);
    Ok(l)
}

/// A file's bytes: memory-mapped when the file is large (no copy into a fresh buffer,
/// whose page faults were a fifth of a legacy load), read into memory otherwise or when
/// mapping fails.
enum FileBytes {
    Mapped(memmap2::Mmap),
    Read(Vec<u8>),
}

impl FileBytes {
    fn open(path: &Path) -> Result<FileBytes> {
        let io_err = |e| Error::Io { path: path.to_path_buf(), source: e };
        let f = std::fs::File::open(path).map_err(io_err)?;
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        if f.metadata().is_ok_and(|m| m.is_file()) && len >= 1 << 20 {
            // SAFETY: the map is read-only and lives only for this load; a file truncated by
            // another process meanwhile is outside what a loader can guard against (as for
            // any mmap-based reader); the common case, a file that is not modified, is sound.
            if let Ok(m) = unsafe { memmap2::MmapOptions::new().populate().map(&f) } {
                return Ok(FileBytes::Mapped(m));
            }
        }
        let mut v = Vec::with_capacity(len as usize);
        std::io::Read::read_to_end(&mut &f, &mut v).map_err(io_err)?;
        Ok(FileBytes::Read(v))
    }

    fn as_slice(&self) -> &[u8] {
        match self {
            FileBytes::Mapped(m) => m,
            FileBytes::Read(v) => v,
        }
    }
}

/// Reads a file that another file names (a `.pvtu`'s piece, a `.pvd`'s dataset): it must be
/// a regular file, and no more than the size it has when opened is read, so a name such as
/// `/dev/zero` or a pipe is refused instead of read without end.
pub(crate) fn read_linked(path: &Path) -> Result<Vec<u8>> {
    let io_err = |e| Error::Io { path: path.to_path_buf(), source: e };
    let f = std::fs::File::open(path).map_err(io_err)?;
    let meta = f.metadata().map_err(io_err)?;
    if !meta.is_file() {
        return Err(Error::Refused(format!("{}: not a regular file (a piece or dataset must be one)", path.display())));
    }
    let len = meta.len();
    let mut v = Vec::with_capacity(usize::try_from(len).unwrap_or(0).min(1 << 30));
    std::io::Read::read_to_end(&mut std::io::Read::take(f, len), &mut v).map_err(io_err)?;
    Ok(v)
}

/// The piece files of a `.pvtu`, in order (a distributed renderer deals them to ranks).
pub fn pvtu_pieces(path: &Path) -> Result<Vec<std::path::PathBuf>> {
    let bytes = std::fs::read(path).map_err(|e| Error::Io { path: path.to_path_buf(), source: e })?;
    vtu::pvtu_sources(path, &bytes)
}

/// Loads only pieces `which` of a `.pvtu` (merged, validated as [`load`] does).
pub fn load_pvtu_pieces(path: &Path, which: std::ops::Range<usize>) -> Result<Loaded> {
    let t0 = web_time::Instant::now();
    let bytes = std::fs::read(path).map_err(|e| Error::Io { path: path.to_path_buf(), source: e })?;
    let raw = vtu::read_pvtu_pieces(path, &bytes, Some(which), &|_| {}, &read_linked)?;
    let mut l = raw::assemble(raw)?;
    l.report.format = "PVTU pieces".into();
    l.report.load_seconds = t0.elapsed().as_secs_f64();
    Ok(l)
}

/// Reads a file a `.pvtu` or `.pvd` links to, by its path resolved against the linking
/// file's folder: the file system's ([`load_bytes`]), or a set of files in memory (the
/// browser, where dropped files come as bytes: [`load_bytes_with`]).
pub type LinkedFn<'a> = &'a dyn Fn(&Path) -> Result<Vec<u8>>;

/// Loads from bytes already in memory; `path` names the file and resolves
/// the pieces of a `.pvtu`/`.pvd` on the file system.
pub fn load_bytes(path: &Path, bytes: &[u8], progress: &dyn Fn(f64)) -> Result<Loaded> {
    load_bytes_with(path, bytes, progress, &read_linked)
}

/// The files a `.pvd` (its members) or a `.pvtu` (its pieces) links to, resolved against
/// its folder, in order; none for other files. A page fetching a series by URL fetches these.
pub fn linked_files(path: &Path, bytes: &[u8]) -> Result<Vec<PathBuf>> {
    match detect(path, bytes) {
        Some(Format::Pvd) => Ok(vtu::read_pvd(path, bytes)?.into_iter().map(|(_, p)| p).collect()),
        Some(Format::Pvtu) => vtu::pvtu_sources(path, bytes),
        _ => Ok(Vec::new()),
    }
}

/// [`load_bytes`] with the pieces of a `.pvtu` and the first member of a `.pvd` read by
/// `linked`.
pub fn load_bytes_with(path: &Path, bytes: &[u8], progress: &dyn Fn(f64), linked: LinkedFn<'_>) -> Result<Loaded> {
    let file = path.display().to_string();
    let fmt = detect(path, bytes).ok_or_else(|| {
        Error::parse(
            &file,
            "header",
            "bad magic: not a VTK legacy, VTK XML or Gmsh file (no '# vtk DataFile', '<VTKFile' or '$MeshFormat')",
        )
    })?;
    let (raw, format, series) = match fmt {
        Format::Legacy => {
            // Checked while decoded: straight to the split, no RawMesh in between.
            let (a, f) = legacy::read_any(&file, bytes)?;
            let mut l = match a {
                legacy::Legacy::Unstructured(a) => raw::build(a)?,
                legacy::Legacy::Grid(r) => raw::assemble(r)?,
            };
            l.report.format = f;
            return Ok(l);
        }
        Format::Vtu => (vtu::read_vtu_bytes(&file, bytes, progress)?, xml_format(bytes, "VTU"), None),
        Format::Pvtu => (vtu::read_pvtu(path, bytes, progress, linked)?, xml_format(bytes, "PVTU"), None),
        Format::Gmsh => {
            let (r, f) = gmsh::read(&file, bytes)?;
            (r, f, None)
        }
        Format::Pvd => {
            let series = vtu::read_pvd(path, bytes)?;
            let first = &series[0].1;
            let b = linked(first)?;
            if detect(first, &b) == Some(Format::Pvd) {
                return Err(Error::parse(&file, "DataSet", "a .pvd that lists a .pvd"));
            }
            let inner = load_bytes_with(first, &b, progress, linked)?;
            let mut report = inner.report;
            report.format = format!("PVD series of {} ({})", series.len(), report.format);
            report.series = Some(series);
            return Ok(Loaded { mesh: inner.mesh, report });
        }
    };
    let mut l = raw::assemble(raw)?;
    l.report.format = format;
    l.report.series = series;
    Ok(l)
}

/// Checks an output path before any work is done: its extension must be one of
/// `extensions` (case-insensitive) and its folder must exist, so that a render
/// does not fail only when it is about to write.
pub fn check_output(path: &Path, extensions: &[&str]) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if !extensions.contains(&ext.as_str()) {
        let want = extensions.iter().map(|e| format!(".{e}")).collect::<Vec<_>>().join(", ");
        let got = if ext.is_empty() { "no extension".to_string() } else { format!("'.{ext}'") };
        return Err(Error::Refused(format!("{}: output format {got} is not supported (use {want})", path.display())));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(Error::Refused(format!("{}: output folder '{}' does not exist", path.display(), dir.display())));
    }
    if path.is_dir() {
        return Err(Error::Refused(format!("{}: is a folder, not a file", path.display())));
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically: into a temporary file beside it, then
/// renamed over it, so a failed or interrupted write never leaves a partial file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let io_err = |e: std::io::Error| Error::Io { path: path.to_path_buf(), source: e };
    let r = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, path));
    if r.is_err() {
        std::fs::remove_file(&tmp).ok();
    }
    r.map_err(io_err)
}

/// Encodes 8-bit RGB pixels as PNG in memory.
pub fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut out),
        rgb,
        width,
        height,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| Error::Refused(format!("PNG encoding failed: {e}")))?;
    Ok(out)
}
