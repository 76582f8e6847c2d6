//! The C3D parameter section: groups and parameters as stored (type, dimensions, raw bytes),
//! read with the processor's byte order and number format.

use std::collections::BTreeMap;

use super::{Processor, Reader};
use crate::error::C3dError;
use crate::warnings::Warnings;

/// One parameter as stored: type, dimensions, raw bytes.
#[derive(Debug, Clone)]
pub(super) struct Param {
    pub(super) ty: i8,
    pub(super) dims: Vec<usize>,
    pub(super) data: Vec<u8>,
}

impl Param {
    pub(super) fn ints(&self, p: Processor) -> Vec<i64> {
        match self.ty {
            1 => self.data.iter().map(|&b| b as i8 as i64).collect(),
            2 => self
                .data
                .chunks_exact(2)
                .map(|c| p.i16([c[0], c[1]]) as i64)
                .collect(),
            4 => self
                .data
                .chunks_exact(4)
                .map(|c| p.f32([c[0], c[1], c[2], c[3]]) as i64)
                .collect(),
            _ => Vec::new(),
        }
    }

    pub(super) fn floats(&self, p: Processor) -> Vec<f64> {
        match self.ty {
            4 => self
                .data
                .chunks_exact(4)
                .map(|c| p.f32([c[0], c[1], c[2], c[3]]) as f64)
                .collect(),
            _ => self.ints(p).into_iter().map(|v| v as f64).collect(),
        }
    }

    pub(super) fn first_float(&self, p: Processor) -> Option<f64> {
        self.floats(p).first().copied()
    }

    /// Character data as strings: dims [len, count, ...] (or [len] for one string).
    pub(super) fn strings(&self) -> Vec<String> {
        if self.ty != -1 {
            return Vec::new();
        }
        let len = self.dims.first().copied().unwrap_or(self.data.len()).max(1);
        self.data
            .chunks(len)
            .map(|c| {
                String::from_utf8_lossy(c)
                    .trim_matches(|ch: char| ch == '\0' || ch.is_whitespace())
                    .to_string()
            })
            .collect()
    }
}

pub(super) type Params = BTreeMap<(String, String), Param>;

pub(super) fn parse_params(
    r: &Reader,
    p: Processor,
    start: usize,
    end: usize,
    warnings: &mut Warnings,
) -> Result<Params, C3dError> {
    let src = r.path.display().to_string();
    let mut groups: BTreeMap<i16, String> = BTreeMap::new();
    let mut raw: Vec<(i8, String, Param)> = Vec::new();
    let mut pos = start;
    let mut entry = 0usize;
    while pos + 2 <= end {
        let place = format!("parameter section, entry {entry} at byte {pos}");
        let name_len = r.get::<1>(pos, &place)?[0] as i8;
        if name_len == 0 {
            break;
        }
        let n = name_len.unsigned_abs() as usize;
        let group_id = r.get::<1>(pos + 1, &place)?[0] as i8;
        if group_id == 0 {
            return Err(r.err(place, "entry has group id 0"));
        }
        let name_bytes = r
            .bytes
            .get(pos + 2..pos + 2 + n)
            .ok_or_else(|| r.err(&place, "name runs past the end of the file"))?;
        let name = String::from_utf8_lossy(name_bytes)
            .trim()
            .to_ascii_uppercase();
        let off_at = pos + 2 + n;
        let off_bytes: [u8; 2] = r.get(off_at, &place)?;
        let offset = p.i16(off_bytes);
        let body = off_at + 2;
        let entry_place = || format!("parameter {name} (entry {entry} at byte {pos})");
        // Parse the entry's content to know where it ends without trusting the offset.
        let (param, data_end) = if group_id < 0 {
            (None, body)
        } else {
            let (param, dend) = read_values(r, body, end, &place, &entry_place())?;
            (Some(param), dend)
        };
        let desc_len = r.bytes.get(data_end).copied().unwrap_or(0) as usize;
        let content_end = data_end + 1 + desc_len;
        let entry_at = EntryAt {
            entry,
            pos,
            off_at,
            data_end,
            content_end,
        };
        let next = next_entry(r, p, &entry_at, &name, (start, end), warnings)?;
        match param {
            None => {
                groups.insert(-(group_id as i16), name);
            }
            Some(param) => {
                if data_end > next {
                    return Err(r.err(
                        entry_place(),
                        format!("its values run past the entry's end (byte {next})"),
                    ));
                }
                if data_end < next && content_end > next {
                    warnings.push(&src, format!("parameter {name}: description length {desc_len} overruns the entry; description ignored"));
                } else if data_end == next && offset != 0 {
                    warnings.push(
                        &src,
                        format!("parameter {name}: entry has no description length byte"),
                    );
                }
                raw.push((group_id, name, param));
            }
        }
        if offset == 0 {
            break;
        }
        pos = next;
        entry += 1;
        if entry > 100_000 {
            return Err(r.err("parameter section", "too many entries"));
        }
    }
    let mut params = Params::new();
    let mut orphans = 0usize;
    for (gid, name, param) in raw {
        match groups.get(&(gid as i16)) {
            Some(g) => {
                params.insert((g.clone(), name), param);
            }
            None => orphans += 1,
        }
    }
    if orphans > 0 {
        warnings.push(
            &src,
            format!("{orphans} parameters belong to no declared group and were ignored"),
        );
    }
    Ok(params)
}
/// Reads a parameter's type, dimensions and values starting at `body`; returns it and the byte
/// after its values.
fn read_values(
    r: &Reader,
    body: usize,
    end: usize,
    place: &str,
    entry_place: &str,
) -> Result<(Param, usize), C3dError> {
    let ty = r.get::<1>(body, place)?[0] as i8;
    let ndims = r.get::<1>(body + 1, place)?[0] as usize;
    let elem = match ty {
        -1 | 1 => 1usize,
        2 => 2,
        4 => 4,
        other => {
            return Err(r.err(
                entry_place,
                format!("unknown data type {other} (expected -1, 1, 2 or 4)"),
            ));
        }
    };
    let dims_bytes = r
        .bytes
        .get(body + 2..body + 2 + ndims)
        .ok_or_else(|| r.err(place, "dimensions run past the end of the file"))?;
    let dims: Vec<usize> = dims_bytes.iter().map(|&d| d as usize).collect();
    let count: usize = dims.iter().fold(1usize, |a, &d| a.saturating_mul(d));
    let dstart = body + 2 + ndims;
    let dend = dstart.saturating_add(count.saturating_mul(elem));
    if dend > end {
        return Err(r.err(
            entry_place,
            format!(
                "its {count} values of {elem} bytes run past the parameter section (byte {end})"
            ),
        ));
    }
    let data = r
        .bytes
        .get(dstart..dend)
        .ok_or_else(|| r.err(place, "data runs past the end of the file"))?
        .to_vec();
    Ok((Param { ty, dims, data }, dend))
}

/// Where one parameter-section entry lies.
struct EntryAt {
    entry: usize,
    pos: usize,
    /// Byte of its offset to the next entry.
    off_at: usize,
    /// Byte after its values, and after its description.
    data_end: usize,
    content_end: usize,
}

/// The byte of the entry after `at`: its offset where that is valid, else (reported) the entry's
/// own size where that lands on a plausible entry.
fn next_entry(
    r: &Reader,
    p: Processor,
    at: &EntryAt,
    name: &str,
    (start, end): (usize, usize),
    warnings: &mut Warnings,
) -> Result<usize, C3dError> {
    let src = r.path.display().to_string();
    let EntryAt {
        entry,
        pos,
        off_at,
        data_end,
        content_end,
    } = *at;
    let off_bytes: [u8; 2] = r.get(off_at, "parameter section")?;
    let offset = p.i16(off_bytes);
    let entry_place = || format!("parameter {name} (entry {entry} at byte {pos})");
    let valid_next = |next: usize| next > off_at + 1 && next <= end && next >= data_end;
    let next = if offset == 0 {
        end
    } else if offset > 0 && valid_next(off_at + offset as usize) {
        off_at + offset as usize
    } else {
        let swapped = p.i16([off_bytes[1], off_bytes[0]]);
        let alt = if swapped > 0 && off_at + swapped as usize == content_end {
            Some(content_end)
        } else {
            None
        };
        let alt = alt.or_else(|| {
            let plausible =
                content_end <= end && r.bytes.get(content_end + 1).is_some_and(|&g| g != 0);
            plausible.then_some(content_end)
        });
        match alt {
            Some(nx) => {
                warnings.push(&src, format!("{}: offset {offset} to the next entry is invalid; the entry's own size is used", entry_place()));
                nx
            }
            None => {
                return Err(r.err(
                    format!("parameter section, entry {entry} ({name}) at byte {pos}"),
                    format!("offset {offset} to the next entry points outside the parameter section (bytes {start}..{end})"),
                ));
            }
        }
    };
    Ok(next)
}
