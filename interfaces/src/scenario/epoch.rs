//! The scenario's epoch: the UTC instant of flight time zero, written as an RFC 3339 date-time.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A UTC instant to the second, as seconds since 1970-01-01T00:00:00Z without leap seconds (Unix
/// time), written `YYYY-MM-DDTHH:MM:SSZ`. It labels time only: the Moon's orientation at the
/// epoch is `moon.initial_meridian_deg`, not an ephemeris evaluated at this instant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct UtcEpoch(pub i64);

/// Days from 1970-01-01 to the civil date `y-m-d` (proleptic Gregorian; H. Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (m + if m > 2 { -3 } else { 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The civil date of `days` since 1970-01-01 (the inverse of [`days_from_civil`]).
fn civil_from_days(days: i64) -> (i64, i64, i64) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

fn days_in_month(y: i64, m: i64) -> i64 {
    match m {
        2 if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

impl UtcEpoch {
    /// The default epoch, 2028-01-01T00:00:00Z (CHOICE: a date in the decade of the crewed
    /// landings the thesis' Altair lander was designed for; any instant would do).
    pub const DEFAULT: UtcEpoch = UtcEpoch(1_830_297_600);
    /// The earliest epoch a scenario may give: 1970-01-01T00:00:00Z (log times are unsigned
    /// nanoseconds since then).
    pub const MIN: UtcEpoch = UtcEpoch(0);
    /// The latest: 2200-01-01T00:00:00Z (with a flight of up to 1e6 s, log times stay far inside
    /// the u64 nanoseconds that MCAP stores).
    pub const MAX: UtcEpoch = UtcEpoch(7_258_118_400);

    /// Parses `YYYY-MM-DDTHH:MM:SSZ` exactly (the `Z`, no fraction, no offset); `None` for
    /// anything else, an impossible date included.
    pub fn parse(s: &str) -> Option<UtcEpoch> {
        let b = s.as_bytes();
        if b.len() != 20
            || b[4] != b'-'
            || b[7] != b'-'
            || b[10] != b'T'
            || b[13] != b':'
            || b[16] != b':'
            || b[19] != b'Z'
        {
            return None;
        }
        let num = |r: core::ops::Range<usize>| -> Option<i64> {
            b[r].iter().try_fold(0i64, |a, c| c.is_ascii_digit().then(|| a * 10 + i64::from(c - b'0')))
        };
        let (y, mo, d, h, mi, se) = (num(0..4)?, num(5..7)?, num(8..10)?, num(11..13)?, num(14..16)?, num(17..19)?);
        if !(1..=12).contains(&mo) || d < 1 || d > days_in_month(y, mo) || h > 23 || mi > 59 || se > 59 {
            return None;
        }
        Some(UtcEpoch(days_from_civil(y, mo, d) * 86_400 + h * 3600 + mi * 60 + se))
    }

    /// `YYYY-MM-DDTHH:MM:SSZ` (years 0..=9999; outside them the year is clamped: not a valid epoch).
    pub fn format(&self) -> heapless::String<20> {
        let (days, secs) = (self.0.div_euclid(86_400), self.0.rem_euclid(86_400));
        let (y, m, d) = civil_from_days(days);
        let mut out = heapless::String::new();
        let _ = core::fmt::write(
            &mut out,
            format_args!(
                "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}Z",
                y.clamp(0, 9999),
                m,
                d,
                secs / 3600,
                secs % 3600 / 60,
                secs % 60
            ),
        );
        out
    }

    /// Nanoseconds since 1970-01-01T00:00:00Z (zero before it).
    pub fn unix_ns(&self) -> u64 {
        u64::try_from(self.0).unwrap_or(0).saturating_mul(1_000_000_000)
    }
}

impl Default for UtcEpoch {
    fn default() -> Self {
        UtcEpoch::DEFAULT
    }
}

impl Serialize for UtcEpoch {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.format())
    }
}

impl<'de> Deserialize<'de> for UtcEpoch {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = UtcEpoch;
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str("a UTC date-time written YYYY-MM-DDTHH:MM:SSZ, e.g. \"2028-01-01T00:00:00Z\"")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<UtcEpoch, E> {
                UtcEpoch::parse(v).ok_or_else(|| E::invalid_value(serde::de::Unexpected::Str(v), &self))
            }
        }
        d.deserialize_str(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Known instants (from `date -u -d ... +%s`), and every day of 1968-2032 formats and parses
    /// back to itself.
    #[test]
    fn utc_epochs_parse_and_format_as_rfc_3339() {
        for (s, t) in [
            ("1970-01-01T00:00:00Z", 0),
            ("2000-02-29T12:34:56Z", 951_827_696),
            ("2028-01-01T00:00:00Z", 1_830_297_600),
            ("2200-01-01T00:00:00Z", 7_258_118_400),
            ("1969-07-20T20:17:40Z", -14_182_940),
        ] {
            assert_eq!(UtcEpoch::parse(s), Some(UtcEpoch(t)), "{s}");
            assert_eq!(UtcEpoch(t).format().as_str(), s);
        }
        for day in -730..23_000 {
            let e = UtcEpoch(day * 86_400 + 3_661);
            assert_eq!(UtcEpoch::parse(&e.format()), Some(e), "{}", e.format());
        }
        for bad in [
            "2028-02-30T00:00:00Z",
            "2027-02-29T00:00:00Z",
            "2028-13-01T00:00:00Z",
            "2028-01-01T24:00:00Z",
            "2028-01-01T00:00:00",
            "2028-01-01 00:00:00Z",
            "2028-01-01T00:00:00+00:00",
            "2028-1-01T00:00:00Z",
            "+028-01-01T00:00:00Z",
            "",
        ] {
            assert_eq!(UtcEpoch::parse(bad), None, "{bad}");
        }
    }
}
