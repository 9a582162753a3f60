//! A bounds check of Parquet's Thrift structures (the footer and the page
//! headers) before polars decodes them.
//!
//! polars-parquet 0.55.2 sizes buffers from counts it reads from the file
//! and aborts the process (an allocation failure, not a catchable panic)
//! on some inconsistent ones found by fuzzing:
//! - a footer list that declares more elements than it holds
//!   (`read_list`'s `Vec::with_capacity(list.size)`; a 2^32-element list
//!   asked for 214 GB), or a field of another type that polars reads as a
//!   list all the same (it dispatches on field ids, not declared types):
//!   [`check_footer`] walks the footer as polars reads it, and refuses a
//!   field of the wrong type and a list or map that claims more elements
//!   than bytes remain;
//! - page-header counts: [`check_chunk`] walks each column chunk's pages
//!   and refuses counts that cannot hold (more values than the chunk,
//!   negative sizes, a page running past its chunk).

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
        let v = *self.b.get(self.p).ok_or("the Thrift data ends early")?;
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
            return Err("the Thrift data ends early".into());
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
                // Every element takes at least one byte.
                if n > (self.b.len() - self.p) as u64 {
                    return Err(format!(
                        "a list declares {n} elements with {} bytes left",
                        self.b.len() - self.p
                    ));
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
                    if n > (self.b.len() - self.p) as u64 {
                        return Err(format!(
                            "a map declares {n} entries with {} bytes left",
                            self.b.len() - self.p
                        ));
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
        self.structure_of(Kind::Any, depth)
    }
    /// Reads a struct of kind `kind`: the fields polars reads whatever their
    /// declared type must have the type the format gives them; any other
    /// field is walked by its declared type, as polars skips it.
    fn structure_of(&mut self, kind: Kind, depth: u32) -> Result<Fields, String> {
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
            match want(kind, id) {
                None => self.value(t, depth, Some((&mut f, id)))?,
                Some(w) => self.wanted(w, t, depth, kind, id)?,
            }
        }
    }
    /// Reads field `id` of a `kind` struct, declared of type `t`, that
    /// polars reads as `w`.
    fn wanted(&mut self, w: Want, t: u8, depth: u32, kind: Kind, id: i16) -> Result<(), String> {
        let fits = match w {
            Want::Int => matches!(t, 4..=6),
            Want::Byte => t == 3,
            Want::Bool => matches!(t, 1 | 2),
            Want::Bin => t == 8,
            Want::Struct(_) => t == 12,
            Want::List(_) => matches!(t, 9 | 10),
        };
        if !fits {
            return Err(format!(
                "{kind:?} field {id} has Thrift type {t}, the format gives it {w:?}"
            ));
        }
        match w {
            Want::Int => {
                self.zigzag()?;
            }
            Want::Byte => {
                self.byte()?;
            }
            Want::Bool => {}
            Want::Bin => {
                let n = self.varint()?;
                self.skip(n)?;
            }
            Want::Struct(k) => {
                self.structure_of(k, depth + 1)?;
            }
            Want::List(e) => {
                let h = self.byte()?;
                let n = if h >> 4 == 15 {
                    self.varint()?
                } else {
                    u64::from(h >> 4)
                };
                let left = (self.b.len() - self.p) as u64;
                if n > left {
                    return Err(format!(
                        "{kind:?} field {id}: a list declares {n} elements with {left} bytes left"
                    ));
                }
                let et = h & 0x0f;
                let fits = match e {
                    Elem::Int => matches!(et, 4..=6),
                    Elem::Bin => et == 8,
                    Elem::Struct(_) => et == 12,
                };
                if n > 0 && !fits {
                    return Err(format!(
                        "{kind:?} field {id}: list elements of Thrift type {et}, the format gives {e:?}"
                    ));
                }
                for _ in 0..n {
                    match e {
                        Elem::Int => {
                            self.zigzag()?;
                        }
                        Elem::Bin => {
                            let n = self.varint()?;
                            self.skip(n)?;
                        }
                        Elem::Struct(k) => {
                            self.structure_of(k, depth + 2)?;
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

/// The Parquet footer's structs that polars-parquet 0.55.2's decoder
/// (`handwritten_thrift/file_metadata_thrift.rs`) reads by field id.
#[derive(Clone, Copy, Debug)]
enum Kind {
    /// Any struct polars skips, or a page header: walked by declared types.
    Any,
    FileMetaData,
    SchemaElement,
    RowGroup,
    ColumnChunk,
    ColumnMetaData,
    Statistics,
    KeyValue,
    SortingColumn,
    ColumnOrder,
    LogicalType,
    DecimalType,
    TimeType,
    TimeUnit,
    IntType,
}

/// What polars reads at a field: it dispatches on the field id and reads
/// its own type there, whatever type the file declares, so a mismatch
/// would make it read (and size a buffer from) bytes this walk skipped.
#[derive(Clone, Copy, Debug)]
enum Want {
    Int,
    Byte,
    Bool,
    Bin,
    Struct(Kind),
    List(Elem),
}

/// A list's elements, as polars reads them.
#[derive(Clone, Copy, Debug)]
enum Elem {
    Int,
    Bin,
    Struct(Kind),
}

/// Field `id` of a `kind` struct as polars reads it (`None`: polars skips
/// it by its declared type), after the Parquet format's `parquet.thrift`.
fn want(kind: Kind, id: i16) -> Option<Want> {
    use Kind as K;
    use Want as W;
    Some(match (kind, id) {
        (K::FileMetaData, 1 | 3) => W::Int,
        (K::FileMetaData, 2) => W::List(Elem::Struct(K::SchemaElement)),
        (K::FileMetaData, 4) => W::List(Elem::Struct(K::RowGroup)),
        (K::FileMetaData, 5) => W::List(Elem::Struct(K::KeyValue)),
        (K::FileMetaData, 6) => W::Bin,
        (K::FileMetaData, 7) => W::List(Elem::Struct(K::ColumnOrder)),
        (K::SchemaElement, 1..=3 | 5..=9) => W::Int,
        (K::SchemaElement, 4) => W::Bin,
        (K::SchemaElement, 10) => W::Struct(K::LogicalType),
        (K::RowGroup, 1) => W::List(Elem::Struct(K::ColumnChunk)),
        (K::RowGroup, 2 | 3 | 5..=7) => W::Int,
        (K::RowGroup, 4) => W::List(Elem::Struct(K::SortingColumn)),
        (K::ColumnChunk, 1) => W::Bin,
        (K::ColumnChunk, 2 | 4..=7) => W::Int,
        (K::ColumnChunk, 3) => W::Struct(K::ColumnMetaData),
        (K::ColumnMetaData, 1 | 4..=7 | 9..=11 | 14 | 15) => W::Int,
        (K::ColumnMetaData, 2) => W::List(Elem::Int),
        (K::ColumnMetaData, 3) => W::List(Elem::Bin),
        (K::ColumnMetaData, 12) => W::Struct(K::Statistics),
        (K::Statistics, 1 | 2 | 5 | 6) => W::Bin,
        (K::Statistics, 3 | 4) => W::Int,
        (K::Statistics, 7 | 8) => W::Bool,
        (K::KeyValue, 1 | 2) => W::Bin,
        (K::SortingColumn, 1) => W::Int,
        (K::SortingColumn, 2 | 3) => W::Bool,
        // Empty structs (union variants): polars skips their fields by type.
        (K::ColumnOrder, 1 | 2) => W::Struct(K::Any),
        (K::LogicalType, 1..=4 | 6 | 11..=15) => W::Struct(K::Any),
        (K::LogicalType, 5) => W::Struct(K::DecimalType),
        (K::LogicalType, 7 | 8) => W::Struct(K::TimeType),
        (K::LogicalType, 10) => W::Struct(K::IntType),
        (K::DecimalType, 1 | 2) => W::Int,
        (K::TimeType, 1) => W::Bool,
        (K::TimeType, 2) => W::Struct(K::TimeUnit),
        (K::TimeUnit, 1..=3) => W::Struct(K::Any),
        (K::IntType, 1) => W::Byte,
        (K::IntType, 2) => W::Bool,
        _ => return None,
    })
}

/// Checks a file's footer (the Thrift `FileMetaData`, without the length
/// and magic that follow it): a well-formed struct in which every field
/// polars reads has the format's type, and every list and map declares no
/// more elements than there are bytes left to hold them.
pub(crate) fn check_footer(footer: &[u8]) -> Result<(), String> {
    let mut r = Rd { b: footer, p: 0 };
    r.structure_of(Kind::FileMetaData, 0)
        .map_err(|e| format!("footer at byte {}: {e}", r.p))?;
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::check_footer;

    #[test]
    fn a_footer_list_longer_than_its_bytes_is_refused() {
        // FileMetaData { 1: version = 1, 2: schema = list<struct> of 2^32-1 }
        // with three bytes after the header: the declared length cannot fit.
        let f = [
            0x15, 0x02, 0x19, 0xfc, 0xff, 0xff, 0xff, 0xff, 0x0f, 0, 0, 0,
        ];
        let e = check_footer(&f).unwrap_err();
        assert!(
            e.contains("declares 4294967295 elements with 3 bytes left"),
            "{e}"
        );
    }

    #[test]
    fn a_field_polars_reads_as_a_list_must_be_one() {
        // FileMetaData { 1: version = 1, 2: an i32 } : polars would read the
        // bytes after field 2's header as a list header.
        let f = [0x15, 0x02, 0x15, 0x02, 0x00];
        let e = check_footer(&f).unwrap_err();
        assert!(e.contains("FileMetaData field 2 has Thrift type 5"), "{e}");
        // The same field as an empty list of structs, then the stop: accepted.
        assert!(check_footer(&[0x15, 0x02, 0x19, 0x0c, 0x00]).is_ok());
    }

    #[test]
    fn a_field_polars_skips_is_walked_by_its_declared_type() {
        // FileMetaData { 1: version, 9: an unknown binary of 2 bytes }.
        assert!(check_footer(&[0x15, 0x02, 0x88, 0x02, 0xaa, 0xbb, 0x00]).is_ok());
        // The same binary claiming 5 bytes: the footer ends early.
        let e = check_footer(&[0x15, 0x02, 0x88, 0x05, 0xaa, 0xbb, 0x00]).unwrap_err();
        assert!(e.contains("ends early"), "{e}");
    }
}
