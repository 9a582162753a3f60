//! Where the bytes come from: memory or a file, read in ranges and in blocks of whole lines.

use std::ops::Range;

/// Where the bytes come from: memory, or a file read in blocks.
#[derive(Clone, Copy)]
pub(super) enum Src<'a> {
    Mem(&'a [u8]),
    #[cfg(unix)]
    File(&'a std::fs::File),
}

/// Bytes read at once from a file (a line longer than this grows the block).
const BLOCK: usize = 4 << 20;

impl Src<'_> {
    /// Copies `range` of the source into `buf` (replacing its contents).
    pub(super) fn read_range(&self, range: Range<u64>, buf: &mut Vec<u8>) -> std::io::Result<()> {
        match self {
            Src::Mem(b) => {
                buf.clear();
                buf.extend_from_slice(&b[range.start as usize..range.end as usize]);
                Ok(())
            }
            #[cfg(unix)]
            Src::File(f) => {
                use std::os::unix::fs::FileExt;
                buf.clear();
                buf.resize((range.end - range.start) as usize, 0);
                f.read_exact_at(buf, range.start)
            }
        }
    }

    /// Calls `f` on consecutive blocks of whole lines that together are
    /// `range` (which starts at a line start and ends just after a newline);
    /// stops early when `f` returns false.
    pub(super) fn blocks(
        &self,
        range: Range<u64>,
        mut f: impl FnMut(&[u8]) -> bool,
    ) -> std::io::Result<()> {
        match self {
            Src::Mem(b) => {
                f(&b[range.start as usize..range.end as usize]);
                Ok(())
            }
            #[cfg(unix)]
            Src::File(file) => {
                use std::os::unix::fs::FileExt;
                let mut buf = vec![0u8; BLOCK.min((range.end - range.start) as usize)];
                let mut have = 0usize;
                let mut off = range.start;
                while off < range.end || have > 0 {
                    if have == buf.len() {
                        buf.resize(buf.len().max(1) * 2, 0);
                    }
                    let n = ((range.end - off) as usize).min(buf.len() - have);
                    file.read_exact_at(&mut buf[have..have + n], off)?;
                    off += n as u64;
                    have += n;
                    let end = if off == range.end {
                        have
                    } else {
                        match buf[..have].iter().rposition(|&b| b == b'\n') {
                            Some(i) => i + 1,
                            None => continue,
                        }
                    };
                    if !f(&buf[..end]) {
                        return Ok(());
                    }
                    buf.copy_within(end..have, 0);
                    have -= end;
                }
                Ok(())
            }
        }
    }

    /// The first line start at or after `pos` (`pos` itself when `pos` is
    /// `floor`, the start of the data), or `end`.
    pub(super) fn line_start(&self, pos: u64, floor: u64, end: u64) -> std::io::Result<u64> {
        if pos <= floor {
            return Ok(floor);
        }
        let mut buf = Vec::new();
        let mut at = pos - 1;
        while at < end {
            let to = (at + 64 * 1024).min(end);
            self.read_range(at..to, &mut buf)?;
            if let Some(i) = buf.iter().position(|&b| b == b'\n') {
                return Ok(at + i as u64 + 1);
            }
            at = to;
        }
        Ok(end)
    }

    /// Just after the last newline in `range`, or `range.start` if none.
    pub(super) fn after_last_newline(&self, range: Range<u64>) -> std::io::Result<u64> {
        let mut buf = Vec::new();
        let mut to = range.end;
        while to > range.start {
            let from = to.saturating_sub(64 * 1024).max(range.start);
            self.read_range(from..to, &mut buf)?;
            if let Some(i) = buf.iter().rposition(|&b| b == b'\n') {
                return Ok(from + i as u64 + 1);
            }
            to = from;
        }
        Ok(range.start)
    }
}
