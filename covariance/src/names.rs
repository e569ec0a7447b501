//! Output keys of the tables' labelled quantities: the one naming convention of every JSON and
//! CSV output (snake_case, the unit as a suffix) derived from the label a text table prints.
//!
//! `key("touchdown position DR [m]")` is `touchdown_position_downrange_m`: words lower-cased and
//! joined by `_`; the axis abbreviations spelled as the axes (`DR` downrange, `CR` and `CT`
//! crossrange, `ALT` up); `ΔV` as `dv`, `|r|` as `magnitude`, `3σ` as `3sigma`;
//! the unit in brackets as the suffix (`m`, `m/s` → `m_s`, `m/s²` → `m_s2`, `s`, `%` → `pct`,
//! `deg`, `arcsec`, `km`).

use serde::Serializer;
use serde::ser::SerializeMap;

fn unit_suffix(u: &str) -> String {
    match u.trim() {
        "m/s" => "m_s".into(),
        "m/s²" | "m/s^2" => "m_s2".into(),
        "%" => "pct".into(),
        "m²" => "m2".into(),
        other => words(other),
    }
}

fn words(text: &str) -> String {
    let text =
        text.replace("ΔV", " dv ").replace("|r|", " magnitude ").replace("3σ", " 3sigma ").replace('σ', " sigma ");
    let mut out: Vec<String> = Vec::new();
    for w in text.split(|c: char| !c.is_ascii_alphanumeric()).filter(|w| !w.is_empty()) {
        let w = w.to_ascii_lowercase();
        out.push(
            match w.as_str() {
                "dr" => "downrange",
                "cr" | "ct" => "crossrange",
                "alt" => "up",
                other => other,
            }
            .to_owned(),
        );
    }
    out.join("_")
}

/// The output key of a table label (see the module doc).
pub fn key(label: &str) -> String {
    match label.rfind('[') {
        Some(i) if label.ends_with(']') => {
            let (text, unit) = (&label[..i], &label[i + 1..label.len() - 1]);
            format!("{}_{}", words(text), unit_suffix(unit))
        }
        _ => words(label),
    }
}

/// The unit suffix of a label (`m_s` of `"... [m/s]"`), empty without a unit.
pub fn unit(label: &str) -> String {
    match label.rfind('[') {
        Some(i) if label.ends_with(']') => unit_suffix(&label[i + 1..label.len() - 1]),
        _ => String::new(),
    }
}

/// Serializes (label, value) pairs as an object keyed by [`key`] of each label, in order.
pub fn serialize_keyed<S: Serializer, T: serde::Serialize>(pairs: &[(String, T)], s: S) -> Result<S::Ok, S::Error> {
    let mut m = s.serialize_map(Some(pairs.len()))?;
    for (k, v) in pairs {
        m.serialize_entry(&key(k), v)?;
    }
    m.end()
}

/// Reads what [`serialize_keyed`] wrote: the pairs keyed by their output keys (the labels
/// themselves are not in the JSON), in key order.
pub fn deserialize_keyed<'de, D: serde::Deserializer<'de>, T: serde::Deserialize<'de>>(
    d: D,
) -> Result<Vec<(String, T)>, D::Error> {
    use serde::Deserialize;
    Ok(std::collections::BTreeMap::<String, T>::deserialize(d)?.into_iter().collect())
}

#[cfg(test)]
mod tests {
    use super::key;

    #[test]
    fn labels_become_keys_with_units() {
        assert_eq!(key("touchdown position DR [m]"), "touchdown_position_downrange_m");
        assert_eq!(key("ΔV at nominal touchdown [m/s]"), "dv_at_nominal_touchdown_m_s");
        assert_eq!(key("PDI nav error |r| [m]"), "pdi_nav_error_magnitude_m");
        assert_eq!(key("PDI nav error rel. position ALT [m]"), "pdi_nav_error_rel_position_up_m");
        // Only the abbreviations are axes: a word is kept as written.
        assert_eq!(key("PDI altitude [km]"), "pdi_altitude_km");
        assert_eq!(key("final descent 3 km velocity CT [m/s]"), "final_descent_3_km_velocity_crossrange_m_s");
        assert_eq!(key("PDI time slip [s]"), "pdi_time_slip_s");
        assert_eq!(key("case"), "case");
        assert_eq!(key("thrust accel. [m/s²]"), "thrust_accel_m_s2");
    }
}
