//! A bounds check of Parquet page headers before polars decodes them.
//!
//! polars-parquet 0.55.2 sizes buffers from page-header counts and aborts
//! the process (allocation failure, not a catchable panic) on some
//! inconsistent headers found by fuzzing. This walks each column chunk's
//! pages (Thrift compact protocol, only the fields needed) and refuses
//! counts that cannot hold: more values than the chunk, negative sizes, a
//! page running past its chunk.

/// A tiny Thrift compact-protocol reader over one buffer.
struct Rd<'a> {
    b: &'a [u8],
    p: usize,
}

/// The integer (and boolean, as 0/1) fields of one struct (field id →
/// value), nested structs kept by id.
#[derive(Default)]
pub(crate) struct Fields {
    ints: Vec<(i16, i64)>,
    structs: Vec<(i16, Fields)>,
}

impl Fields {
    pub(crate) fn int(&self, id: i16) -> Option<i64> {
        self.ints.iter().find(|f| f.0 == id).map(|f| f.1)
    }
    pub(crate) fn sub(&self, id: i16) -> Option<&Fields> {
        self.structs.iter().find(|f| f.0 == id).map(|f| &f.1)
    }
}

impl Rd<'_> {
    fn byte(&mut self) -> Result<u8, String> {
        let v = *self.b.get(self.p).ok_or("page header ends early")?;
        self.p += 1;
        Ok(v)
    }
    fn varint(&mut self) -> Result<u64, String> {
        let mut v = 0u64;
        for shift in (0..70).step_by(7) {
            let b = self.byte()?;
            if shift < 64 {
                v |= u64::from(b & 0x7f) << shift;
            }
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err("varint too long".into())
    }
    fn zigzag(&mut self) -> Result<i64, String> {
        let v = self.varint()?;
        Ok((v >> 1) as i64 ^ -((v & 1) as i64))
    }
    fn skip(&mut self, n: u64) -> Result<(), String> {
        let n = usize::try_from(n).map_err(|_| "length too large")?;
        if self.b.len() - self.p < n {
            return Err("page header ends early".into());
        }
        self.p += n;
        Ok(())
    }
    /// Reads (or skips) one value of compact type `t`.
    fn value(&mut self, t: u8, depth: u32, out: Option<(&mut Fields, i16)>) -> Result<(), String> {
        match t {
            // A boolean field's value is its type: 1 true, 2 false.
            1 | 2 => {
                if let Some((f, id)) = out {
                    f.ints.push((id, i64::from(t == 1)));
                }
            }
            3 => {
                self.byte()?;
            }
            4..=6 => {
                let v = self.zigzag()?;
                if let Some((f, id)) = out {
                    f.ints.push((id, v));
                }
            }
            7 => self.skip(8)?,
            8 => {
                let n = self.varint()?;
                self.skip(n)?;
            }
            9 | 10 => {
                let h = self.byte()?;
                let n = if h >> 4 == 15 {
                    self.varint()?
                } else {
                    u64::from(h >> 4)
                };
                let et = h & 0x0f;
                if n > self.b.len() as u64 {
                    return Err("list longer than the header".into());
                }
                for _ in 0..n {
                    if et == 1 || et == 2 {
                        self.byte()?;
                    } else {
                        self.value(et, depth + 1, None)?;
                    }
                }
            }
            11 => {
                let n = self.varint()?;
                if n > 0 {
                    let kv = self.byte()?;
                    if n > self.b.len() as u64 {
                        return Err("map longer than the header".into());
                    }
                    for _ in 0..n {
                        self.value(kv >> 4, depth + 1, None)?;
                        self.value(kv & 0x0f, depth + 1, None)?;
                    }
                }
            }
            12 => {
                let s = self.structure(depth + 1)?;
                if let Some((f, id)) = out {
                    f.structs.push((id, s));
                }
            }
            _ => return Err(format!("unknown Thrift type {t}")),
        }
        Ok(())
    }
    fn structure(&mut self, depth: u32) -> Result<Fields, String> {
        if depth > 16 {
            return Err("Thrift nesting too deep".into());
        }
        let mut f = Fields::default();
        let mut last: i16 = 0;
        loop {
            let h = self.byte()?;
            if h == 0 {
                return Ok(f);
            }
            let t = h & 0x0f;
            let id = if h >> 4 == 0 {
                self.zigzag()? as i16
            } else {
                last.wrapping_add(i16::from(h >> 4))
            };
            last = id;
            self.value(t, depth, Some((&mut f, id)))?;
        }
    }
}

/// Checks the pages of one column chunk `chunk` (its bytes, from its first
/// page) that holds `num_values` values.
pub(crate) fn check_chunk(chunk: &[u8], num_values: i64) -> Result<(), String> {
    let mut r = Rd { b: chunk, p: 0 };
    let mut seen: i64 = 0;
    while r.p < chunk.len() {
        let at = r.p;
        let h = r
            .structure(0)
            .map_err(|e| format!("page header at chunk offset {at}: {e}"))?;
        let bad = |what: &str| Err(format!("page header at chunk offset {at}: {what}"));
        let (Some(unc), Some(comp)) = (h.int(2), h.int(3)) else {
            return bad("no page sizes");
        };
        if !(0..=i32::MAX as i64).contains(&unc)
            || comp < 0
            || comp as u64 > (chunk.len() - r.p) as u64
        {
            return bad(&format!(
                "page sizes {comp} compressed / {unc} uncompressed do not fit the chunk"
            ));
        }
        for (id, is_data) in [(5, true), (7, false), (8, true)] {
            let Some(ph) = h.sub(id) else { continue };
            let n = ph.int(1).unwrap_or(-1);
            if n < 0 || (is_data && n > num_values - seen) {
                return bad(&format!(
                    "{n} values, the chunk has {} left",
                    num_values - seen
                ));
            }
            if id == 8 {
                let nulls = ph.int(2).unwrap_or(-1);
                let rows = ph.int(3).unwrap_or(-1);
                let def = ph.int(5).unwrap_or(0);
                let rep = ph.int(6).unwrap_or(0);
                if !(0..=n).contains(&nulls)
                    || !(0..=n).contains(&rows)
                    || def < 0
                    || rep < 0
                    || def + rep > comp
                {
                    return bad("inconsistent v2 data page counts");
                }
            }
            if is_data {
                seen += n;
            }
        }
        r.p += comp as usize;
    }
    Ok(())
}

/// The page header at the start of `bytes` and its length in bytes.
pub(crate) fn page_header(bytes: &[u8]) -> Result<(Fields, usize), String> {
    let mut r = Rd { b: bytes, p: 0 };
    let h = r.structure(0)?;
    Ok((h, r.p))
}
