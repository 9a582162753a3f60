//! One data line into its columns, and a field into a number.

/// Why a data line is refused.
#[derive(Debug, Clone)]
pub(super) enum Stop {
    /// The line has this many fields, not the header's.
    Fields(usize),
    /// Field `col` is not a number.
    NotNumber { col: usize, text: String },
}

/// One data line as row `row`, pushed onto `out` (one buffer per column);
/// the line's field count is judged before any of its numbers. On an error
/// some columns may hold a value of this row: the caller stops.
pub(super) fn parse_line(
    line: &[u8],
    row: usize,
    out: &mut [Vec<f64>],
    valid: &mut [Option<Vec<bool>>],
    finite: &mut [bool],
) -> Result<(), Stop> {
    let ncol = out.len();
    let fields = || memchr::memchr_iter(b',', line).count() + 1;
    let mut start = 0usize;
    for c in 0..ncol {
        let rest = &line[start..];
        // The usual field: a number that fills it, parsed in one pass.
        if let Some(b'0'..=b'9' | b'-' | b'.') = rest.first()
            && let Ok((v, n)) = fast_float2::parse_partial::<f64, _>(rest)
            && matches!(rest.get(n), None | Some(b','))
        {
            if (n == rest.len()) != (c + 1 == ncol) {
                return Err(Stop::Fields(fields()));
            }
            out[c].push(v);
            finite[c] &= v.is_finite();
            if let Some(m) = &mut valid[c] {
                m.push(true);
            }
            start += n + 1;
            continue;
        }
        let end = memchr::memchr(b',', rest).map_or(line.len(), |i| start + i);
        let last = end == line.len();
        if last != (c + 1 == ncol) {
            return Err(Stop::Fields(fields()));
        }
        let f = trim(&line[start..end]);
        let v = if f.is_empty() {
            None
        } else {
            match number(f) {
                Some(v) => Some(v),
                None => {
                    let n = fields();
                    if n != ncol {
                        return Err(Stop::Fields(n));
                    }
                    return Err(Stop::NotNumber {
                        col: c,
                        text: String::from_utf8_lossy(f).into_owned(),
                    });
                }
            }
        };
        out[c].push(v.unwrap_or(0.0));
        finite[c] &= v.is_none_or(f64::is_finite);
        match v {
            Some(_) => {
                if let Some(m) = &mut valid[c] {
                    m.push(true);
                }
            }
            None => valid[c].get_or_insert_with(|| vec![true; row]).push(false),
        }
        start = end + 1;
    }
    Ok(())
}

/// A field as a number, parsed exactly as `str::parse::<f64>` does. The
/// plain decimal form (`-12.5e-3`) takes a faster parser with the same
/// correctly rounded result; anything else (`inf`, `NaN`, garbage) goes
/// to the standard library.
pub(crate) fn number(f: &[u8]) -> Option<f64> {
    if is_plain_decimal(f)
        && let Ok(v) = fast_float2::parse::<f64, _>(f)
    {
        return Some(v);
    }
    std::str::from_utf8(f).ok()?.parse::<f64>().ok()
}

/// `[+-]? (digits | digits . digits? | . digits) ([eE] [+-]? digits)?`:
/// the decimal grammar `str::parse::<f64>` accepts, without inf/nan.
fn is_plain_decimal(f: &[u8]) -> bool {
    let mut i = 0;
    if matches!(f.first(), Some(b'+' | b'-')) {
        i += 1;
    }
    let int = f[i..].iter().take_while(|b| b.is_ascii_digit()).count();
    i += int;
    let mut frac = 0;
    if f.get(i) == Some(&b'.') {
        i += 1;
        frac = f[i..].iter().take_while(|b| b.is_ascii_digit()).count();
        i += frac;
    }
    if int + frac == 0 {
        return false;
    }
    if matches!(f.get(i), Some(b'e' | b'E')) {
        i += 1;
        if matches!(f.get(i), Some(b'+' | b'-')) {
            i += 1;
        }
        let exp = f[i..].iter().take_while(|b| b.is_ascii_digit()).count();
        if exp == 0 {
            return false;
        }
        i += exp;
    }
    i == f.len()
}

/// Whether every field of a line parses (used only for a last line without
/// newline, to tell a truncated number from a complete one).
pub(super) fn parses(line: &[u8]) -> bool {
    line.split(|&b| b == b',').all(|f| {
        let f = trim(f);
        f.is_empty() || number(f).is_some()
    })
}

pub(super) fn trim(f: &[u8]) -> &[u8] {
    let s = f
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(f.len());
    let e = f
        .iter()
        .rposition(|b| !b.is_ascii_whitespace())
        .map_or(s, |e| e + 1);
    &f[s..e.max(s)]
}

#[cfg(test)]
mod tests {
    use super::{Stop, number, parse_line};

    /// The fast path parses exactly as `str::parse::<f64>`: same values
    /// (bit for bit) and the same refusals, on plain decimals of every
    /// length and on everything the standard parser also takes or refuses.
    #[test]
    fn inv_number_is_str_parse() {
        let mut cases: Vec<String> = [
            "0",
            "-0",
            "+1",
            "1.",
            ".5",
            "-.5e-3",
            "1e308",
            "1e309",
            "-1e-400",
            "4.9e-324",
            "2.2250738585072011e-308",
            "9007199254740993",
            "0.1",
            "123456789012345678901234567890",
            "1.7976931348623157e308",
            "1E5",
            "1e+5",
            "1e",
            "e5",
            ".",
            "-",
            "+",
            "1.2.3",
            "1e5.5",
            "inf",
            "-inf",
            "+infinity",
            "NaN",
            "nan",
            "0x10",
            "1_0",
            " 1",
            "1 ",
            "١",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        // Shortest round-trip forms and long digit strings of random doubles.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f64::from_bits(x);
            if v.is_finite() {
                cases.push(format!("{v}"));
                cases.push(format!("{v:e}"));
                cases.push(format!("{:.25e}", v));
            }
            let small = (x % 2_000_000) as f64 / 997.0 - 1000.0;
            cases.push(format!("{small}"));
            cases.push(format!("{small:.30}"));
        }
        for c in &cases {
            let want = c.parse::<f64>().ok();
            let got = number(c.as_bytes());
            assert_eq!(
                got.map(f64::to_bits),
                want.map(f64::to_bits),
                "`{c}`: fast {got:?}, std {want:?}"
            );
            // The same field inside a line, first and last: the one-pass
            // path of `parse_line` agrees (fields are trimmed first).
            let field = c.trim_matches(|ch: char| ch.is_ascii_whitespace());
            let want = field.parse::<f64>().ok();
            for (k, line) in [(0, format!("{c},7")), (1, format!("7,{c}"))] {
                let mut out = vec![Vec::new(), Vec::new()];
                let mut valid = vec![None, None];
                let got = parse_line(line.as_bytes(), 0, &mut out, &mut valid, &mut [true; 2]);
                match want {
                    Some(w) => {
                        assert!(got.is_ok(), "`{line}`: {got:?}");
                        assert_eq!(out[k][0].to_bits(), w.to_bits(), "`{line}`");
                    }
                    None => assert!(
                        matches!(got, Err(Stop::NotNumber { col, .. }) if col == k),
                        "`{line}`: {got:?}"
                    ),
                }
            }
        }
    }
}
