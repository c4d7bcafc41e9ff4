//! Doubles as the text of CSV cells: the shortest digits that read back to the same double
//! (ryu), laid out as Arrow's CSV writer lays them out (double-conversion's shortest form:
//! plain decimals for scientific exponents from -6 to 9, `d.ddde+x` or `d.ddde-x` beyond;
//! 100.0 as `100`, -0.0 as `-0`). Files therefore read the same, byte for byte, whichever of
//! the two wrote them, and a reader of either kind gets every double back exactly.

/// Scientific exponents written as plain decimals: from `10^DECIMAL_LOW` up to, not
/// including, `10^DECIMAL_HIGH` (double-conversion's `decimal_in_shortest_low`/`_high` as
/// Arrow sets them).
const DECIMAL_LOW: i32 = -6;
const DECIMAL_HIGH: i32 = 10;

/// Appends the text of `x` to `out` (`nan`, `inf` and `-inf` for the non-finite).
pub fn push_double(out: &mut Vec<u8>, x: f64, buffer: &mut ryu::Buffer) {
    if x.is_nan() {
        out.extend_from_slice(b"nan");
        return;
    }
    if x.is_sign_negative() {
        out.push(b'-');
    }
    let x = x.abs();
    if x.is_infinite() {
        out.extend_from_slice(b"inf");
        return;
    }
    if x == 0.0 {
        out.push(b'0');
        return;
    }
    let text = buffer.format_finite(x).as_bytes();
    // ryu lays out these as plain decimals too, only with a `.0` after a whole number.
    if (1e-5..1e10).contains(&x) {
        out.extend_from_slice(text.strip_suffix(b".0").unwrap_or(text));
        return;
    }
    // ryu's own layout of the others (`1e-7`, `1e16`, `1.5e22`) read back into digits and an
    // exponent.
    let (mantissa, shift) = match text.iter().position(|&c| c == b'e') {
        Some(e) => (&text[..e], exponent(&text[e + 1..])),
        None => (text, 0),
    };
    let mut digits = [0u8; 24];
    let mut len = 0;
    let mut point = None;
    for &c in mantissa {
        if c == b'.' {
            point = Some(len);
        } else {
            digits[len] = c;
            len += 1;
        }
    }
    let mut point = point.unwrap_or(len) as i32;
    let mut first = 0;
    while digits[first] == b'0' {
        first += 1;
        point -= 1;
    }
    while digits[len - 1] == b'0' {
        len -= 1;
    }
    let digits = &digits[first..len];
    // x = d.ddd * 10^e
    let e = point - 1 + shift;
    if (DECIMAL_LOW..DECIMAL_HIGH).contains(&e) {
        if e < 0 {
            out.extend_from_slice(b"0.");
            out.resize(out.len() + (-e - 1) as usize, b'0');
            out.extend_from_slice(digits);
        } else {
            let whole = e as usize + 1;
            if digits.len() <= whole {
                out.extend_from_slice(digits);
                out.resize(out.len() + whole - digits.len(), b'0');
            } else {
                out.extend_from_slice(&digits[..whole]);
                out.push(b'.');
                out.extend_from_slice(&digits[whole..]);
            }
        }
    } else {
        out.push(digits[0]);
        if digits.len() > 1 {
            out.push(b'.');
            out.extend_from_slice(&digits[1..]);
        }
        out.extend_from_slice(if e < 0 { b"e-" } else { b"e+" });
        let e = e.unsigned_abs();
        for power in [100, 10] {
            if e >= power {
                out.push(b'0' + (e / power % 10) as u8);
            }
        }
        out.push(b'0' + (e % 10) as u8);
    }
}

fn exponent(text: &[u8]) -> i32 {
    let (sign, digits) = match text {
        [b'-', rest @ ..] => (-1, rest),
        _ => (1, text),
    };
    sign * digits.iter().fold(0, |v, &c| 10 * v + i32::from(c - b'0'))
}

/// Appends `rows` CSV lines to `out`, each the row of every block in turn, comma-separated:
/// a block is `(values, width)`, its rows `width` consecutive values (row-major).
pub fn push_rows(out: &mut Vec<u8>, rows: usize, blocks: &[(&[f64], usize)]) {
    let mut buffer = ryu::Buffer::new();
    for r in 0..rows {
        let mut separator = false;
        for &(values, width) in blocks {
            for &x in &values[r * width..(r + 1) * width] {
                if separator {
                    out.push(b',');
                }
                separator = true;
                push_double(out, x, &mut buffer);
            }
        }
        out.push(b'\n');
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn text(x: f64) -> String {
        let mut out = Vec::new();
        push_double(&mut out, x, &mut ryu::Buffer::new());
        String::from_utf8(out).unwrap()
    }

    /// The layout of Arrow's CSV writer (pyarrow 19-22 wrote each of these so; the Python
    /// tests compare whole files with pyarrow's).
    #[test]
    fn doubles_are_laid_out_as_arrow_writes_them() {
        for (x, expected) in [
            (100.0, "100"),
            (-0.0, "-0"),
            (0.0, "0"),
            (1e-7, "1e-7"),
            (1.234e-7, "1.234e-7"),
            (1.5e-5, "0.000015"),
            (1e-6, "0.000001"),
            (0.1, "0.1"),
            (1.0 / 3.0, "0.3333333333333333"),
            (123.456, "123.456"),
            (1e9, "1000000000"),
            (1234567890.0, "1234567890"),
            (1e10, "1e+10"),
            (12345678901.0, "1.2345678901e+10"),
            (1.2345678e14, "1.2345678e+14"),
            (1e21, "1e+21"),
            (-2.5e-300, "-2.5e-300"),
            (5e-324, "5e-324"),
            (f64::MAX, "1.7976931348623157e+308"),
            (f64::NAN, "nan"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            assert_eq!(text(x), expected, "{x:e}");
        }
    }

    /// Every double, of any exponent (random bits) and of the sizes estimates have, reads
    /// back as itself, in as few digits as ryu's own text.
    #[test]
    fn the_text_reads_back_to_the_same_double() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for i in 0..400_000 {
            let x = if i % 2 == 0 {
                f64::from_bits(rng.random())
            } else {
                rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-8..12))
            };
            if !x.is_finite() {
                continue;
            }
            let s = text(x);
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{s}");
            let theirs = ryu::Buffer::new().format(x).to_owned();
            assert_eq!(significant(&s), significant(&theirs), "{s} against {theirs}");
        }
    }

    /// The significant digits of a number's text.
    fn significant(text: &str) -> String {
        let mantissa = text.split('e').next().unwrap();
        let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
        digits.trim_matches('0').to_owned()
    }

    #[test]
    fn rows_interleave_their_blocks() {
        let t = [0.0, 0.01];
        let mean = [1.0, 2.0, 3.0, 4.0];
        let std = [0.5, 0.25];
        let mut out = Vec::new();
        push_rows(&mut out, 2, &[(&t, 1), (&mean, 2), (&std, 1)]);
        assert_eq!(String::from_utf8(out).unwrap(), "0,1,2,0.5\n0.01,3,4,0.25\n");
    }
}
