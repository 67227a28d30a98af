//! Numbers as text, in messages and in files: plain decimals for moderate magnitudes,
//! scientific notation for very large or very small ones, and always the shortest form
//! that reads back as the same `f64` (so a CSV cell round-trips exactly).
//!
//! ```
//! use slung::numfmt::Num;
//! assert_eq!(Num(0.25).to_string(), "0.25");
//! assert_eq!(Num(1e300).to_string(), "1e300");
//! assert_eq!(Num(-2.5e-7).to_string(), "-2.5e-7");
//! assert_eq!(format!("{:.2}", Num(1e300)), "1.00e300");
//! assert_eq!(format!("{:.2}", Num(3.14159)), "3.14");
//! ```

use std::fmt;

/// Magnitudes at or above this are written in scientific notation.
pub const SCIENTIFIC_ABOVE: f64 = 1e15;
/// Non-zero magnitudes below this are written in scientific notation.
pub const SCIENTIFIC_BELOW: f64 = 1e-4;

/// Displays an `f64` plainly when `1e-4 <= |v| < 1e15` (or `v = 0`), in scientific
/// notation otherwise; NaN and infinities as Rust writes them. A precision (`{:.3}`)
/// is honoured in either form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Num(pub f64);

impl Num {
    /// Whether `v` is written in scientific notation.
    pub fn is_scientific(v: f64) -> bool {
        let a = v.abs();
        v.is_finite() && a != 0.0 && !(SCIENTIFIC_BELOW..SCIENTIFIC_ABOVE).contains(&a)
    }
}

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        match (Num::is_scientific(v), f.precision()) {
            (true, Some(p)) => write!(f, "{v:.p$e}"),
            (true, None) => write!(f, "{v:e}"),
            (false, Some(p)) => write!(f, "{v:.p$}"),
            (false, None) => write!(f, "{v}"),
        }
    }
}

/// Appends `v` to `out` as [`Num`] writes it.
pub fn push(out: &mut String, v: f64) {
    use fmt::Write;
    let _ = write!(out, "{}", Num(v));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_form_reads_back_as_the_same_number() {
        for v in [
            0.0,
            -0.0,
            1.0,
            0.1,
            1e-4,
            9.99e-5,
            123456.789,
            1e15,
            9.99e14,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            -3.25e-17,
        ] {
            let s = Num(v).to_string();
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{v} as {s}");
            assert!(s.len() <= 24, "{s}");
        }
    }

    #[test]
    fn the_switch_points_are_where_the_docs_say() {
        assert_eq!(Num(1e-4).to_string(), "0.0001");
        assert_eq!(Num(9e-5).to_string(), "9e-5");
        assert_eq!(Num(1e14).to_string(), "100000000000000");
        assert_eq!(Num(1e15).to_string(), "1e15");
        assert_eq!(Num(f64::NAN).to_string(), "NaN");
        assert_eq!(Num(f64::NEG_INFINITY).to_string(), "-inf");
        assert_eq!(format!("{:.1}", Num(2.5e-9)), "2.5e-9");
    }
}
