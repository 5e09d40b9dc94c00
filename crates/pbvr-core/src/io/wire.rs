//! The mesh as it travels to a viewer in another process or page (the notebook widget,
//! docs/python.md): a small JSON header and one little-endian buffer per array — the points
//! (f32 × 3), the tetrahedra (u32 × 4), the global cell ids when the mesh has them (u32),
//! then each field's values (f32) — so the bytes sent are the bytes the mesh holds, with no
//! re-encoding. The values that decide a picture's defaults and particles (each field's
//! min/max, the total volume) travel as their f64 bit patterns (hex), since a JSON number
//! passes through JavaScript and a parser that need not round correctly. [`decode`] checks
//! the buffers against the header and the mesh as [`Mesh::new`] does: the receiving side
//! draws exactly the mesh that was sent.

use crate::error::{Error, Result};
use crate::mesh::{Field, Location, Mesh};
use serde_json::{json, Value};

/// The header's `format`: bumped when the layout changes.
pub const FORMAT: &str = "pbvr-wire-1";

fn bits(x: f64) -> String {
    format!("{:016x}", x.to_bits())
}

fn unbits(v: &Value, what: &str) -> Result<f64> {
    let s = v.as_str().ok_or_else(|| bad(format!("{what} is not a hex string")))?;
    u64::from_str_radix(s, 16).map(f64::from_bits).map_err(|_| bad(format!("{what} '{s}' is not 16 hex digits")))
}

fn bad(msg: String) -> Error {
    Error::invalid(format!("mesh message: {msg}"))
}

fn le_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn le_u32(v: impl Iterator<Item = u32>) -> Vec<u8> {
    v.flat_map(|x| x.to_le_bytes()).collect()
}

/// `mesh` (read from `cells_in` cells of a file, the count its scene defaults use) as a
/// header and its buffers, in the order the header lists them.
pub fn encode(mesh: &Mesh, cells_in: usize) -> (String, Vec<Vec<u8>>) {
    let mut buffers = vec![le_f32(mesh.points.as_flattened()), le_u32(mesh.tets.iter().flatten())];
    if let Some(ids) = &mesh.cell_ids {
        buffers.push(le_u32(ids.iter().copied()));
    }
    let fields: Vec<Value> = mesh
        .fields
        .iter()
        .map(|f| {
            buffers.push(le_f32(&f.values));
            json!({
                "name": f.name,
                "location": f.location,
                "components": f.components,
                "min": bits(f.min),
                "max": bits(f.max),
                "nonfinite": f.nonfinite,
                "expression": f.expression,
            })
        })
        .collect();
    let header = json!({
        "format": FORMAT,
        "points": mesh.points.len(),
        "tetrahedra": mesh.tets.len(),
        "cells_in": cells_in,
        "total_volume": bits(mesh.total_volume),
        "cell_ids": mesh.cell_ids.is_some(),
        "fields": fields,
    });
    (header.to_string(), buffers)
}

/// How many buffers the mesh of `header` travels in (points, tetrahedra, cell ids if any, one
/// per field): where the next mesh's buffers begin when several travel together.
pub fn buffer_count(header: &str) -> Result<usize> {
    let h: Value = serde_json::from_str(header).map_err(|e| bad(format!("the header is not JSON: {e}")))?;
    let fields = h.get("fields").and_then(Value::as_array).ok_or_else(|| bad("no field list".into()))?;
    Ok(2 + usize::from(h.get("cell_ids").and_then(Value::as_bool) == Some(true)) + fields.len())
}

fn count(h: &Value, key: &str) -> Result<usize> {
    h.get(key).and_then(Value::as_u64).map(|n| n as usize).ok_or_else(|| bad(format!("no count '{key}'")))
}

fn take<'a>(buffers: &mut std::slice::Iter<'_, &'a [u8]>, what: &str, len: usize, size: usize) -> Result<&'a [u8]> {
    let b = buffers.next().ok_or_else(|| bad(format!("no buffer for {what}")))?;
    let want = len.checked_mul(size).ok_or_else(|| bad(format!("{what}: {len} values overflow")))?;
    if b.len() != want {
        return Err(bad(format!("{what}: {} bytes, expected {want} ({len} × {size})", b.len())));
    }
    Ok(b)
}

fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn u32s(b: &[u8]) -> Vec<u32> {
    b.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

/// The mesh [`encode`] made of a header and its buffers, and its `cells_in`. Errors name
/// what does not match: the format, a count, a buffer's length, or the mesh's own checks
/// (indices, coordinates, orientation).
pub fn decode(header: &str, buffers: &[&[u8]]) -> Result<(Mesh, usize)> {
    let h: Value = serde_json::from_str(header).map_err(|e| bad(format!("the header is not JSON: {e}")))?;
    if h.get("format").and_then(Value::as_str) != Some(FORMAT) {
        return Err(bad(format!("format is {}, expected \"{FORMAT}\"", h.get("format").unwrap_or(&Value::Null))));
    }
    let (np, nt, cells_in) = (count(&h, "points")?, count(&h, "tetrahedra")?, count(&h, "cells_in")?);
    let mut it = buffers.iter();
    let points: Vec<[f32; 3]> =
        f32s(take(&mut it, "points", np, 12)?).chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let tets: Vec<[u32; 4]> =
        u32s(take(&mut it, "tetrahedra", nt, 16)?).chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
    let cell_ids = match h.get("cell_ids").and_then(Value::as_bool) {
        Some(true) => Some(u32s(take(&mut it, "cell ids", nt, 4)?)),
        _ => None,
    };
    let list = h.get("fields").and_then(Value::as_array).ok_or_else(|| bad("no field list".into()))?;
    let mut fields = Vec::with_capacity(list.len());
    for f in list {
        let name = f.get("name").and_then(Value::as_str).ok_or_else(|| bad("a field without a name".into()))?;
        let what = format!("field '{name}'");
        let location = match f.get("location").and_then(Value::as_str) {
            Some("point") => Location::Point,
            Some("cell") => Location::Cell,
            other => return Err(bad(format!("{what}: location {other:?}, expected \"point\" or \"cell\""))),
        };
        let components = count(f, "components")?;
        if components == 0 {
            return Err(bad(format!("{what} has 0 components")));
        }
        let tuples = if location == Location::Point { np } else { nt };
        let n = tuples.checked_mul(components).ok_or_else(|| bad(format!("{what}: too many values")))?;
        fields.push(Field {
            name: name.to_string(),
            location,
            components,
            values: f32s(take(&mut it, &what, n, 4)?),
            min: unbits(&f["min"], &format!("{what}'s min"))?,
            max: unbits(&f["max"], &format!("{what}'s max"))?,
            nonfinite: count(f, "nonfinite")?,
            expression: f.get("expression").and_then(Value::as_str).map(str::to_string),
        });
    }
    if it.next().is_some() {
        return Err(bad(format!("{} buffers, more than the header lists", buffers.len())));
    }
    let total = unbits(&h["total_volume"], "total_volume")?;
    let mut mesh = Mesh::new(points, tets, fields)?;
    // The sum as the sender's loader accumulated it (the order of a sum changes its last bits).
    mesh.total_volume = total;
    mesh.cell_ids = cell_ids;
    Ok((mesh, cells_in))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_tets() -> Mesh {
        let points = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]];
        let tets = vec![[0, 1, 2, 3], [1, 2, 3, 4]];
        let s = Field::from_f64("s", Location::Point, 1, &[0.1, 0.2, 0.3, 0.4, f64::NAN]);
        let v = Field::from_f64("v", Location::Cell, 3, &[1.0, 2.0, 3.0, -1.0, -2.0, 1.0 / 3.0]);
        let mut m = Mesh::new(points, tets, vec![s, v]).unwrap();
        m.total_volume += 1e-17; // a sum in another order: must travel as it is
        m
    }

    #[test]
    fn a_mesh_survives_the_trip_bit_for_bit() {
        let m = two_tets();
        let (h, bufs) = encode(&m, 7);
        assert_eq!(buffer_count(&h).unwrap(), bufs.len());
        let total: usize = bufs.iter().map(Vec::len).sum();
        assert_eq!(total, 5 * 12 + 2 * 16 + (5 + 6) * 4, "no bytes beyond the arrays'");
        let refs: Vec<&[u8]> = bufs.iter().map(Vec::as_slice).collect();
        let (d, cells_in) = decode(&h, &refs).unwrap();
        assert_eq!(cells_in, 7);
        assert_eq!(d.points, m.points);
        assert_eq!(d.tets, m.tets);
        assert_eq!(d.volumes(), m.volumes());
        assert_eq!(d.total_volume.to_bits(), m.total_volume.to_bits());
        for (a, b) in d.fields.iter().zip(&m.fields) {
            assert_eq!(
                (&a.name, a.location, a.components, a.nonfinite),
                (&b.name, b.location, b.components, b.nonfinite)
            );
            assert_eq!(
                a.values.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                b.values.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
            assert_eq!((a.min.to_bits(), a.max.to_bits()), (b.min.to_bits(), b.max.to_bits()));
        }
        assert_eq!(d.fields.len(), 2);
    }

    #[test]
    fn bad_messages_are_refused_by_name() {
        let m = two_tets();
        let (h, bufs) = encode(&m, 2);
        let refs: Vec<&[u8]> = bufs.iter().map(Vec::as_slice).collect();
        let short = decode(&h, &refs[..3]).unwrap_err().to_string();
        assert!(short.contains("no buffer for field 'v'"), "{short}");
        let mut cut = refs.clone();
        cut[1] = &refs[1][..20];
        let e = decode(&h, &cut).unwrap_err().to_string();
        assert!(e.contains("tetrahedra: 20 bytes, expected 32"), "{e}");
        let mut wrong = bufs[1].clone();
        wrong[0] = 9; // point 9 of 5
        let mut r2 = refs.clone();
        r2[1] = &wrong;
        let e = decode(&h, &r2).unwrap_err().to_string();
        assert!(e.contains("names point 9"), "{e}");
        let e = decode(&h.replace(FORMAT, "pbvr-wire-0"), &refs).unwrap_err().to_string();
        assert!(e.contains("format"), "{e}");
        assert!(decode("{", &refs).unwrap_err().to_string().contains("not JSON"));
    }
}
