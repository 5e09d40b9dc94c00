//! Number plumbing shared by the readers: VTK/Gmsh scalar types, decoding of
//! binary arrays (either byte order) — into fresh `f64`/`i64` vectors, or
//! straight into the mesh's `u32` indices and `f32` values with the checks
//! and ranges fused into the one pass — and fast whitespace-separated ASCII
//! number parsing, each bounded by the bytes actually present.

use rayon::prelude::*;

/// A scalar type as named in VTK files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ty {
    /// Int8 / char.
    I8,
    /// UInt8 / unsigned_char.
    U8,
    /// Int16 / short.
    I16,
    /// UInt16 / unsigned_short.
    U16,
    /// Int32 / int.
    I32,
    /// UInt32 / unsigned_int.
    U32,
    /// Int64 / vtktypeint64 / long.
    I64,
    /// UInt64 / vtktypeuint64 / unsigned_long.
    U64,
    /// Float32 / float.
    F32,
    /// Float64 / double.
    F64,
}

impl Ty {
    /// Bytes per value.
    pub fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::I64 | Ty::U64 | Ty::F64 => 8,
        }
    }

    /// From a VTK XML `type` attribute (`Float32`, `Int64`, ...).
    pub fn from_xml(s: &str) -> Option<Ty> {
        Some(match s {
            "Int8" => Ty::I8,
            "UInt8" => Ty::U8,
            "Int16" => Ty::I16,
            "UInt16" => Ty::U16,
            "Int32" => Ty::I32,
            "UInt32" => Ty::U32,
            "Int64" => Ty::I64,
            "UInt64" => Ty::U64,
            "Float32" => Ty::F32,
            "Float64" => Ty::F64,
            _ => return None,
        })
    }

    /// From a legacy VTK data type name (`float`, `double`, `vtktypeint64`, ...).
    pub fn from_legacy(s: &str) -> Option<Ty> {
        Some(match s.to_ascii_lowercase().as_str() {
            "char" | "signed_char" | "vtktypeint8" => Ty::I8,
            "unsigned_char" | "vtktypeuint8" => Ty::U8,
            "short" | "vtktypeint16" => Ty::I16,
            "unsigned_short" | "vtktypeuint16" => Ty::U16,
            "int" | "vtktypeint32" | "vtkidtype" => Ty::I32,
            "unsigned_int" | "vtktypeuint32" => Ty::U32,
            "long" | "vtktypeint64" | "long_long" => Ty::I64,
            "unsigned_long" | "vtktypeuint64" | "unsigned_long_long" => Ty::U64,
            "float" | "vtktypefloat32" => Ty::F32,
            "double" | "vtktypefloat64" => Ty::F64,
            _ => return None,
        })
    }
}

macro_rules! conv {
    ($bytes:expr, $t:ty, $n:expr, $be:expr, $out:ty) => {{
        let f = |c: &[u8]| -> $out {
            let mut a = [0u8; $n];
            a.copy_from_slice(c);
            (if $be { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }) as $out
        };
        if $bytes.len() > 1 << 20 {
            $bytes.par_chunks_exact($n).map(f).collect()
        } else {
            $bytes.chunks_exact($n).map(f).collect()
        }
    }};
}

/// Decodes `bytes` (a whole number of values) of type `ty` to f64.
pub fn to_f64(bytes: &[u8], ty: Ty, big_endian: bool) -> Vec<f64> {
    match ty {
        Ty::I8 => conv!(bytes, i8, 1, big_endian, f64),
        Ty::U8 => conv!(bytes, u8, 1, big_endian, f64),
        Ty::I16 => conv!(bytes, i16, 2, big_endian, f64),
        Ty::U16 => conv!(bytes, u16, 2, big_endian, f64),
        Ty::I32 => conv!(bytes, i32, 4, big_endian, f64),
        Ty::U32 => conv!(bytes, u32, 4, big_endian, f64),
        Ty::I64 => conv!(bytes, i64, 8, big_endian, f64),
        Ty::U64 => conv!(bytes, u64, 8, big_endian, f64),
        Ty::F32 => conv!(bytes, f32, 4, big_endian, f64),
        Ty::F64 => conv!(bytes, f64, 8, big_endian, f64),
    }
}

/// Decodes `bytes` of an integer (or float) type to i64; floats are truncated,
/// out-of-range unsigned values saturate (and later fail range checks).
pub fn to_i64(bytes: &[u8], ty: Ty, big_endian: bool) -> Vec<i64> {
    match ty {
        Ty::I8 => conv!(bytes, i8, 1, big_endian, i64),
        Ty::U8 => conv!(bytes, u8, 1, big_endian, i64),
        Ty::I16 => conv!(bytes, i16, 2, big_endian, i64),
        Ty::U16 => conv!(bytes, u16, 2, big_endian, i64),
        Ty::I32 => conv!(bytes, i32, 4, big_endian, i64),
        Ty::U32 => conv!(bytes, u32, 4, big_endian, i64),
        Ty::I64 => conv!(bytes, i64, 8, big_endian, i64),
        Ty::U64 => {
            let v: Vec<u64> = conv!(bytes, u64, 8, big_endian, u64);
            v.into_iter().map(|x| x.min(i64::MAX as u64) as i64).collect()
        }
        Ty::F32 => conv!(bytes, f32, 4, big_endian, i64),
        Ty::F64 => conv!(bytes, f64, 8, big_endian, i64),
    }
}

/// A scalar type of a binary array: read from its bytes in either order, widened to f64 or i64
/// exactly as [`to_f64`] and [`to_i64`] do.
pub trait Num: Copy + Send + Sync {
    /// Bytes per value.
    const SIZE: usize;
    /// The value in `b` (exactly `SIZE` bytes), big-endian when `BE`.
    fn get<const BE: bool>(b: &[u8]) -> Self;
    /// The value as f64.
    fn f64(self) -> f64;
    /// The value as i64 (floats truncated, unsigned 64-bit values saturated).
    fn i64(self) -> i64;
}

macro_rules! num_impl {
    ($t:ty, $n:expr, |$x:ident| $to_i64:expr) => {
        impl Num for $t {
            const SIZE: usize = $n;
            #[inline(always)]
            fn get<const BE: bool>(b: &[u8]) -> Self {
                let mut a = [0u8; $n];
                a.copy_from_slice(b);
                if BE {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }
            }
            #[inline(always)]
            fn f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn i64(self) -> i64 {
                let $x = self;
                $to_i64
            }
        }
    };
}

num_impl!(i8, 1, |x| x as i64);
num_impl!(u8, 1, |x| x as i64);
num_impl!(i16, 2, |x| x as i64);
num_impl!(u16, 2, |x| x as i64);
num_impl!(i32, 4, |x| x as i64);
num_impl!(u32, 4, |x| x as i64);
num_impl!(i64, 8, |x| x);
num_impl!(u64, 8, |x| x.min(i64::MAX as u64) as i64);
num_impl!(f32, 4, |x| x as i64);
num_impl!(f64, 8, |x| x as i64);

/// An operation over a binary array, written once for every element type ([`visit`] picks it).
pub trait Visit {
    /// What the operation returns.
    type Out;
    /// Runs on `bytes` holding values of `T`, big-endian when `BE`.
    fn run<T: Num, const BE: bool>(self, bytes: &[u8]) -> Self::Out;
}

/// Runs `v` on `bytes` as values of `ty` in the given byte order.
pub fn visit<V: Visit>(bytes: &[u8], ty: Ty, big_endian: bool, v: V) -> V::Out {
    macro_rules! go {
        ($t:ty) => {
            if big_endian {
                v.run::<$t, true>(bytes)
            } else {
                v.run::<$t, false>(bytes)
            }
        };
    }
    match ty {
        Ty::I8 => go!(i8),
        Ty::U8 => go!(u8),
        Ty::I16 => go!(i16),
        Ty::U16 => go!(u16),
        Ty::I32 => go!(i32),
        Ty::U32 => go!(u32),
        Ty::I64 => go!(i64),
        Ty::U64 => go!(u64),
        Ty::F32 => go!(f32),
        Ty::F64 => go!(f64),
    }
}

/// Asks the processor to fetch the cache line `ahead` bytes past the start of `b` (a hint for
/// streaming decoders, whose loads of a file's pages otherwise wait on memory one by one).
#[inline(always)]
pub fn prefetch(b: &[u8], ahead: usize) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is only a hint: it never faults, whatever the address (past the end
    // of `b` included), and reads nothing into the program.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>(b.as_ptr().wrapping_add(ahead) as *const i8)
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (b, ahead);
}

/// How far ahead (bytes) the streaming decoders prefetch.
pub const AHEAD: usize = 1024;

/// `f(j, record j, out[j])` for the `rec`-byte records of `b` and the elements of `out` (as many
/// of each), in order, while it returns true (false: stopped early), prefetching [`AHEAD`]
/// once per cache line of records.
#[inline(always)]
pub fn stream<T>(b: &[u8], rec: usize, out: &mut [T], mut f: impl FnMut(usize, &[u8], &mut T) -> bool) -> bool {
    let per = (64 / rec).max(1);
    for (bi, (bb, ob)) in b.chunks(per * rec).zip(out.chunks_mut(per)).enumerate() {
        prefetch(bb, AHEAD);
        for (j, (r, o)) in bb.chunks_exact(rec).zip(ob).enumerate() {
            if !f(bi * per + j, r, o) {
                return false;
            }
        }
    }
    true
}

/// Values per parallel task of the fused decoders (below this, one thread does it all).
const TASK: usize = 1 << 17;

/// A task of [`par_chunks2`]: chunk index, the chunk of each slice, its result.
pub type Task2<'t, A, B, R> = dyn Fn(usize, &mut [A], &mut [B]) -> R + Sync + 't;

/// `task(k, chunk)` for each chunk `k` of `chunk` elements of `a` and the matching chunk of `b`
/// (as long as `a`, or empty), in parallel when there are several chunks; the results in
/// chunk order. The task is a `dyn`, so this (rayon's machinery) is compiled once per element
/// and result type, not once per decoder × value type × byte order.
#[inline(never)]
pub fn par_chunks2<A: Send, B: Send, R: Send>(a: &mut [A], b: &mut [B], chunk: usize, task: &Task2<A, B, R>) -> Vec<R> {
    assert!(b.is_empty() || b.len() == a.len(), "par_chunks2: {} and {} elements", a.len(), b.len());
    if a.len() <= chunk {
        return vec![task(0, a, b)];
    }
    let a = a.par_chunks_mut(chunk).enumerate();
    if b.is_empty() {
        a.map(|(k, a)| task(k, a, &mut [])).collect()
    } else {
        a.zip(b.par_chunks_mut(chunk)).map(|((k, a), b)| task(k, a, b)).collect()
    }
}

/// [`par_chunks2`] over one slice.
pub fn par_chunks<A: Send, R: Send>(a: &mut [A], chunk: usize, task: &(dyn Fn(usize, &mut [A]) -> R + Sync)) -> Vec<R> {
    par_chunks2::<A, (), R>(a, &mut [], chunk, &|k, a, _| task(k, a))
}

/// Whether `task(k)` holds for every `k` in `0..n`, in parallel (stopping early when one fails).
#[inline(never)]
pub fn par_all(n: usize, task: &(dyn Fn(usize) -> bool + Sync)) -> bool {
    if n <= 1 {
        return (0..n).all(task);
    }
    (0..n).into_par_iter().all(task)
}

/// Whether value `i` of `bytes` (read as [`to_i64`] reads it) is `i * k` for every `i` (the
/// caller makes sure `(count - 1) * k` fits an i64): offsets of cells of `k` nodes each.
pub fn is_multiples(bytes: &[u8], ty: Ty, big_endian: bool, k: i64) -> bool {
    struct Mul(i64);
    impl Visit for Mul {
        type Out = bool;
        fn run<T: Num, const BE: bool>(self, bytes: &[u8]) -> bool {
            let k = self.0;
            let n = bytes.len() / T::SIZE;
            par_all(n.div_ceil(TASK), &|ch| {
                let i0 = (ch * TASK) as i64;
                let b = &bytes[ch * TASK * T::SIZE..((ch + 1) * TASK).min(n) * T::SIZE];
                let per = (64 / T::SIZE).max(1);
                b.chunks(per * T::SIZE).enumerate().all(|(bi, bb)| {
                    prefetch(bb, AHEAD);
                    let i = i0 + (bi * per) as i64;
                    bb.chunks_exact(T::SIZE).enumerate().all(|(j, c)| T::get::<BE>(c).i64() == (i + j as i64) * k)
                })
            })
        }
    }
    visit(bytes, ty, big_endian, Mul(k))
}

/// Decodes integer values (as [`to_i64`] reads them) into `out`, one per value, each stored as
/// its low 32 bits; returns the largest value read as u64 with every negative value counting
/// as `u64::MAX`, so `max < n` proves every value is an index in `0..n`.
pub fn to_u32(bytes: &[u8], ty: Ty, big_endian: bool, out: &mut [u32]) -> u64 {
    struct ToU32<'a>(&'a mut [u32]);
    impl Visit for ToU32<'_> {
        type Out = u64;
        fn run<T: Num, const BE: bool>(self, bytes: &[u8]) -> u64 {
            let out = self.0;
            assert_eq!(bytes.len(), out.len() * T::SIZE, "to_u32: {} bytes for {} values", bytes.len(), out.len());
            let maxima = par_chunks(out, TASK, &|k, o| {
                let mut max = 0u64;
                let b = &bytes[k * TASK * T::SIZE..][..o.len() * T::SIZE];
                stream(b, T::SIZE, o, |_, c, o| {
                    let v = T::get::<BE>(c).i64();
                    // Negative values wrap to above 2^63, past any index.
                    max = max.max(v as u64);
                    *o = v as u32;
                    true
                });
                max
            });
            maxima.into_iter().max().unwrap_or(0)
        }
    }
    visit(bytes, ty, big_endian, ToU32(out))
}

/// Values decoded to f32 with the range of the finite ones taken at the file's precision,
/// as [`crate::Field::from_f64`] takes it from f64 values.
#[derive(Clone, Debug, PartialEq)]
pub struct Ranged {
    /// The values, as f32.
    pub values: Vec<f32>,
    /// Smallest finite value (NaN when there is none).
    pub min: f64,
    /// Largest finite value (NaN when there is none).
    pub max: f64,
    /// Count of NaN/±Inf values.
    pub nonfinite: usize,
}

/// Records per parallel task of [`records`].
pub const RECORDS: usize = 1 << 15;

/// One value per `rec`-byte record of `b` (a trailing partial record is ignored), made by
/// `f(summary, index, record)`, in parallel tasks of [`RECORDS`] records, each task folding
/// what it saw into its own summary (from `init()`); returns the values and the summaries in
/// record order. The values are written straight into the vector, never zeroed first.
pub fn records<T: Send, S: Send>(
    b: &[u8],
    rec: usize,
    init: impl Fn() -> S + Sync,
    f: impl Fn(&mut S, usize, &[u8]) -> T + Sync,
) -> (Vec<T>, Vec<S>) {
    let n = b.len() / rec;
    let b = &b[..n * rec];
    let mut values: Vec<T> = Vec::with_capacity(n);
    let out = &mut values.spare_capacity_mut()[..n];
    let summaries = par_chunks(out, RECORDS, &|k, out| {
        let mut s = init();
        let b = &b[k * RECORDS * rec..][..out.len() * rec];
        stream(b, rec, out, |j, r, o| {
            o.write(f(&mut s, k * RECORDS + j, r));
            true
        });
        s
    });
    // SAFETY: `b` holds exactly `n` records, one per spare element; the task of chunk `k` of
    // the elements reads the records of that chunk (as many as its elements) and writes one
    // element per record, and every task ran (`par_chunks` runs them all; a panic in `f`
    // would unwind past this line, leaving the length 0): all `n` are initialised.
    unsafe { values.set_len(n) };
    (values, summaries)
}

/// Decodes `bytes` (a whole number of values) of type `ty` to f32 with their range, in one pass.
pub fn to_f32_ranged(bytes: &[u8], ty: Ty, big_endian: bool) -> Ranged {
    struct ToF32;
    impl Visit for ToF32 {
        type Out = Ranged;
        fn run<T: Num, const BE: bool>(self, bytes: &[u8]) -> Ranged {
            let init = || (f64::INFINITY, f64::NEG_INFINITY, 0usize);
            let (values, parts) = records(bytes, T::SIZE, init, |s, _, c| {
                let v = T::get::<BE>(c).f64();
                if v.is_finite() {
                    s.0 = s.0.min(v);
                    s.1 = s.1.max(v);
                } else {
                    s.2 += 1;
                }
                v as f32
            });
            let (mut min, mut max, nonfinite) =
                parts.into_iter().fold(init(), |a, b| (a.0.min(b.0), a.1.max(b.1), a.2 + b.2));
            if min > max {
                (min, max) = (f64::NAN, f64::NAN);
            }
            Ranged { values, min, max, nonfinite }
        }
    }
    visit(bytes, ty, big_endian, ToF32)
}

/// Splits ASCII text into whitespace-separated tokens.
pub fn tokens(text: &[u8]) -> impl Iterator<Item = &[u8]> {
    text.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty())
}

/// Parses one ASCII float, accepting `nan`, `inf`, `-inf`, `infinity` in any case.
pub fn parse_f64(tok: &[u8]) -> Option<f64> {
    let s = std::str::from_utf8(tok).ok()?;
    if let Ok(v) = s.parse::<f64>() {
        return Some(v);
    }
    match s.to_ascii_lowercase().trim_start_matches('+') {
        "nan" | "-nan" | "1.#qnan" | "-1.#ind" => Some(f64::NAN),
        "inf" | "infinity" | "1.#inf" => Some(f64::INFINITY),
        "-inf" | "-infinity" | "-1.#inf" => Some(f64::NEG_INFINITY),
        _ => None,
    }
}

/// Parses one ASCII integer (an integral float such as `3.0` is accepted).
pub fn parse_i64(tok: &[u8]) -> Option<i64> {
    let s = std::str::from_utf8(tok).ok()?;
    if let Ok(v) = s.parse::<i64>() {
        return Some(v);
    }
    let f = s.parse::<f64>().ok()?;
    (f.fract() == 0.0 && f.abs() < 9.0e18).then_some(f as i64)
}

/// Upper bound on the count of numbers in `len` bytes of ASCII text (each takes
/// at least one character and one separator), to cap allocations.
pub fn max_ascii_numbers(len: usize) -> usize {
    len / 2 + 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{Field, Location};

    /// Big-endian bytes of `v` as `ty` (the test's own encoder).
    fn be(v: &[i64], ty: Ty) -> Vec<u8> {
        v.iter()
            .flat_map(|&x| match ty {
                Ty::I8 => (x as i8).to_be_bytes().to_vec(),
                Ty::U8 => vec![x as u8],
                Ty::I16 => (x as i16).to_be_bytes().to_vec(),
                Ty::U16 => (x as u16).to_be_bytes().to_vec(),
                Ty::I32 => (x as i32).to_be_bytes().to_vec(),
                Ty::U32 => (x as u32).to_be_bytes().to_vec(),
                Ty::I64 => x.to_be_bytes().to_vec(),
                Ty::U64 => (x as u64).to_be_bytes().to_vec(),
                Ty::F32 => (x as f32).to_be_bytes().to_vec(),
                Ty::F64 => (x as f64).to_be_bytes().to_vec(),
            })
            .collect()
    }

    #[test]
    fn to_u32_stores_indices_and_flags_negative_and_wide_ones_by_its_max() {
        for ty in [Ty::I32, Ty::U32, Ty::I64, Ty::U8, Ty::F64] {
            // Past one parallel task, so that the tasks' maxima are combined.
            let v: Vec<i64> = (0..300_000).map(|i| (i * 7919) % 200).collect();
            let mut out = vec![0u32; v.len()];
            assert_eq!(to_u32(&be(&v, ty), ty, true, &mut out), 199, "{ty:?}");
            assert!(out.iter().zip(&v).all(|(&o, &x)| o as i64 == x), "{ty:?}");
        }
        let mut out = vec![0u32; 3];
        assert_eq!(to_u32(&be(&[1, -1, 2], Ty::I64), Ty::I64, true, &mut out), u64::MAX);
        assert_eq!(to_u32(&be(&[1, -1, 2], Ty::I32), Ty::I32, true, &mut out), u64::MAX);
        assert_eq!(to_u32(&be(&[1, 1 << 40, 2], Ty::I64), Ty::I64, true, &mut out), 1 << 40);
        let le: Vec<u8> = [5u32, 9, 1].iter().flat_map(|x| x.to_le_bytes()).collect();
        assert_eq!(to_u32(&le, Ty::U32, false, &mut out), 9);
        assert_eq!(out, [5, 9, 1]);
    }

    #[test]
    fn to_f32_ranged_matches_field_from_f64() {
        for n in [0usize, 5, 400_000] {
            let mut v: Vec<f64> = (0..n).map(|i| ((i * 37) % 1001) as f64 * 0.37 - 100.0).collect();
            if n > 3 {
                v[1] = f64::NAN;
                v[n - 1] = f64::NEG_INFINITY;
                v[n / 2] = 1e300;
            }
            for (ty, bytes) in [
                (Ty::F64, v.iter().flat_map(|x| x.to_be_bytes()).collect::<Vec<u8>>()),
                (Ty::F32, v.iter().flat_map(|&x| (x as f32).to_be_bytes()).collect()),
            ] {
                let want: Vec<f64> =
                    if ty == Ty::F32 { v.iter().map(|&x| x as f32 as f64).collect() } else { v.clone() };
                let f = Field::from_f64("x", Location::Point, 1, &want);
                let r = to_f32_ranged(&bytes, ty, true);
                assert!(r.values.iter().zip(&f.values).all(|(a, b)| a.to_bits() == b.to_bits()), "{n} {ty:?}");
                assert_eq!(r.values.len(), n);
                assert_eq!(
                    (r.min.to_bits(), r.max.to_bits(), r.nonfinite),
                    (f.min.to_bits(), f.max.to_bits(), f.nonfinite)
                );
            }
        }
    }

    #[test]
    fn is_multiples_checks_every_offset() {
        let offs: Vec<i64> = (0..200_000).map(|i| 4 * i).collect();
        let b = be(&offs, Ty::I64);
        assert!(is_multiples(&b, Ty::I64, true, 4));
        assert!(!is_multiples(&b, Ty::I64, true, 5));
        for at in [1, 150_001, 199_999] {
            let mut o = offs.clone();
            o[at] += 1;
            assert!(!is_multiples(&be(&o, Ty::I64), Ty::I64, true, 4), "{at}");
        }
    }

    #[test]
    fn records_gives_each_record_its_index_and_summaries_in_order() {
        // 100,000 records of 3 bytes and a partial one (ignored), several tasks.
        let b: Vec<u8> = (0..300_002u32).map(|i| (i % 3) as u8).collect();
        let (v, s) = records(&b, 3, Vec::new, |s: &mut Vec<usize>, i, r| {
            s.push(i);
            (i, r.to_vec())
        });
        assert_eq!(v.len(), 100_000);
        assert!(v.iter().enumerate().all(|(k, (i, r))| *i == k && r == &[0, 1, 2]));
        let order: Vec<usize> = s.into_iter().flatten().collect();
        assert_eq!(order, (0..100_000).collect::<Vec<_>>());
    }
}
