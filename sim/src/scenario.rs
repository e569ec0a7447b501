//! Scenario loading: TOML text → [`Scenario`], refusing unknown fields, wrong types and
//! out-of-range values with the file, the field, the bad value and what is allowed.

use interfaces::scenario::Scenario;
use std::fmt;
use std::path::Path;

/// Embedded presets: (name, TOML text).
pub const PRESETS: &[(&str, &str)] = &[
    ("baseline", include_str!("../presets/baseline.toml")),
    ("chapter7", include_str!("../presets/chapter7.toml")),
    ("final-approach", include_str!("../presets/final-approach.toml")),
];

/// Why a scenario could not be loaded.
#[derive(Debug)]
pub struct LoadError {
    /// The file (or `preset:NAME`) the scenario came from.
    pub source_name: String,
    /// Dotted path of the offending field, when known.
    pub field: Option<String>,
    /// What is wrong, including the bad value and what is allowed.
    pub message: String,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.field {
            Some(field) => write!(f, "{}: field `{}`: {}", self.source_name, field, self.message),
            None => write!(f, "{}: {}", self.source_name, self.message),
        }
    }
}

impl std::error::Error for LoadError {}

/// The largest scenario file read: the baseline is 9 kB; anything near this is not a scenario.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// Longest message a load error carries (the parser quotes the offending line, which in a
/// malformed file can be the whole file).
const MAX_MESSAGE_CHARS: usize = 600;

/// `message` cut to [`MAX_MESSAGE_CHARS`], saying how much was cut.
fn bounded(message: &str) -> String {
    let n = message.chars().count();
    if n <= MAX_MESSAGE_CHARS {
        return message.to_owned();
    }
    let head: String = message.chars().take(MAX_MESSAGE_CHARS).collect();
    format!("{head}… ({} more characters)", n - MAX_MESSAGE_CHARS)
}

/// Parses and validates scenario text; `source_name` is used in error messages.
pub fn parse(source_name: &str, text: &str) -> Result<Scenario, LoadError> {
    let de = toml::Deserializer::parse(text).map_err(|e| LoadError {
        source_name: source_name.to_owned(),
        field: None,
        message: bounded(&format!("not valid TOML: {}", e.to_string().trim_end())),
    })?;
    let scenario: Scenario = serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        LoadError {
            source_name: source_name.to_owned(),
            field: if path == "." || path.is_empty() { None } else { Some(path) },
            message: bounded(inner.message().trim_end()),
        }
    })?;
    scenario.validate().map_err(|e| LoadError {
        source_name: source_name.to_owned(),
        field: Some(e.field.to_owned()),
        message: format!("value {} is out of range; allowed: {}", e.value, e.allowed),
    })?;
    Ok(scenario)
}

/// Loads and validates a scenario file.
pub fn load_file(path: &Path) -> Result<Scenario, LoadError> {
    let name = path.display().to_string();
    let too_big = |n: u64| LoadError {
        source_name: name.clone(),
        field: None,
        message: format!("the file is {n} bytes; a scenario file is at most {MAX_SCENARIO_BYTES} bytes"),
    };
    if let Ok(m) = std::fs::metadata(path)
        && m.len() > MAX_SCENARIO_BYTES
    {
        return Err(too_big(m.len()));
    }
    let text = std::fs::read_to_string(path).map_err(|e| LoadError {
        source_name: name.clone(),
        field: None,
        message: format!("cannot read: {e}"),
    })?;
    parse(&name, &text)
}

/// The TOML text of an embedded preset.
pub fn preset_text(name: &str) -> Option<&'static str> {
    PRESETS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Loads an embedded preset.
pub fn load_preset(name: &str) -> Result<Scenario, LoadError> {
    let text = preset_text(name).ok_or_else(|| LoadError {
        source_name: format!("preset:{name}"),
        field: None,
        message: format!(
            "no such preset; available: {}",
            PRESETS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
        ),
    })?;
    parse(&format!("preset:{name}"), text)
}

/// The embedded preset `path` names, if no file of that name exists and a preset does: the one
/// rule by which a `--scenario` argument names a preset.
pub fn preset_named(path: &std::path::Path) -> Option<&'static str> {
    let name = path.to_str()?;
    if path.exists() {
        return None;
    }
    PRESETS.iter().find(|(n, _)| *n == name).map(|(n, _)| *n)
}

/// The scenario file `path`, or the embedded preset of that name where no such file exists.
pub fn load_file_or_preset(path: &std::path::Path) -> Result<Scenario, LoadError> {
    match preset_named(path) {
        Some(name) => load_preset(name),
        None => load_file(path),
    }
}

/// A scenario as TOML text that [`parse`] reads back to the same value (every field written, in
/// the order of the types; no comments).
pub fn to_toml(s: &Scenario) -> Result<String, String> {
    toml::to_string(s).map_err(|e| format!("the scenario cannot be written as TOML: {e}"))
}

/// The embedded baseline.
pub fn baseline() -> Scenario {
    match load_preset("baseline") {
        Ok(s) => s,
        // The preset is compiled in and tested; failing here is a build defect, not bad input.
        Err(e) => panic!("embedded baseline preset is invalid: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn baseline_parses_validates_and_round_trips() {
        let s = baseline();
        let text = toml::to_string(&s).unwrap();
        let again = parse("roundtrip", &text).unwrap();
        assert_eq!(s, again);
    }

    fn mutate(from: &str, to: &str) -> String {
        let text = preset_text("baseline").unwrap();
        assert!(text.contains(from), "fixture line not found: {from}");
        text.replacen(from, to, 1)
    }

    #[test]
    fn unknown_field_is_named() {
        let text = mutate("[site]\n", "[site]\nelevation_m = 3.0\n");
        let e = parse("bad.toml", &text).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("elevation_m"), "{e}");
    }

    #[test]
    fn wrong_type_names_field_and_type() {
        let text = mutate("minor_frame_hz = 50", "minor_frame_hz = \"fast\"");
        let e = parse("bad.toml", &text).unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.field.as_deref(), Some("time.minor_frame_hz"), "{msg}");
        assert!(msg.contains("fast") || msg.contains("string"), "{msg}");
    }

    #[test]
    fn out_of_range_names_field_value_and_range() {
        let text = mutate("latitude_deg = ", "latitude_deg = 95.0 #");
        let e = parse("bad.toml", &text).unwrap_err().to_string();
        assert!(
            e.contains("bad.toml") && e.contains("site.latitude_deg") && e.contains("95") && e.contains("-89"),
            "{e}"
        );
        let text = mutate("tau_s = 1e6", "tau_s = -1.0");
        let e = parse("bad.toml", &text).unwrap_err().to_string();
        assert!(e.contains("tau_s") && e.contains("-1") && e.contains("1e-3 ..= 1e12 s"), "{e}");
    }

    #[test]
    fn missing_field_is_named() {
        let text = mutate("coast_pitch_deg = ", "# coast_pitch_deg = ");
        let e = parse("bad.toml", &text).unwrap_err().to_string();
        assert!(e.contains("coast_pitch_deg"), "{e}");
    }

    #[test]
    fn a_huge_malformed_scenario_gets_a_short_error() {
        // One line of 5 MB: the parser would quote all of it.
        let text = format!("name = \"{}", "x".repeat(5 << 20));
        let e = parse("huge.toml", &text).unwrap_err().to_string();
        assert!(e.starts_with("huge.toml: not valid TOML") && e.len() < 2000, "{} bytes", e.len());
        let dir = std::env::temp_dir().join(format!("lander-huge-scenario-{}", std::process::id()));
        std::fs::write(&dir, &text).unwrap();
        let e = load_file(&dir).unwrap_err().to_string();
        let _ = std::fs::remove_file(&dir);
        assert!(e.contains("at most 1048576 bytes"), "{e}");
    }

    /// The epoch: an impossible date and a date outside 1970-2200 name the field and what is
    /// allowed; an absent one is the default; a given one round-trips through the parsed form.
    #[test]
    fn the_epoch_is_a_checked_utc_date_time() {
        let line = "epoch_utc = \"2028-01-01T00:00:00Z\"";
        let e = parse("bad.toml", &mutate(line, "epoch_utc = \"2028-02-30T00:00:00Z\"")).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("time.epoch_utc") && e.contains("YYYY-MM-DDTHH:MM:SSZ"), "{e}");
        let e = parse("bad.toml", &mutate(line, "epoch_utc = \"2300-01-01T00:00:00Z\"")).unwrap_err().to_string();
        assert!(e.contains("time.epoch_utc") && e.contains("2200-01-01T00:00:00Z"), "{e}");
        let e = parse("bad.toml", &mutate(line, "epoch_utc = 2028")).unwrap_err().to_string();
        assert!(e.contains("time.epoch_utc"), "{e}");
        let absent = parse("ok.toml", &mutate(line, "")).unwrap();
        assert_eq!(absent.time.epoch_utc, interfaces::scenario::UtcEpoch::DEFAULT);
        let given = parse("ok.toml", &mutate(line, "epoch_utc = \"2031-07-20T20:17:40Z\"")).unwrap();
        assert_eq!(given.time.epoch_utc.format().as_str(), "2031-07-20T20:17:40Z");
        let text = toml::to_string(&given).unwrap();
        assert_eq!(parse("again.toml", &text).unwrap(), given);
    }

    /// A `[start]` on the final approach: absent by default (every existing file parses as
    /// before), parsed and round-tripped when given, its bad values named by field, and a range
    /// trigger refused with it.
    #[test]
    fn a_final_approach_start_is_optional_and_checked() {
        assert_eq!(baseline().start, None);
        let with = |block: &str| {
            mutate("[orbit]\n", &format!("[start]\n{block}\n[orbit]\n")).replacen(
                "trigger = \"great_circle\"",
                "trigger = \"time\"",
                1,
            )
        };
        let ok = parse("ok.toml", &with("position_lf_m = [-1000.0, 0.0, 500.0]\nvelocity_lf_m_s = [20.0, 0.0, -10.0]"))
            .unwrap();
        let st = ok.start.unwrap();
        assert_eq!(st.engine_axis_lf, [0.0, 0.0, 1.0], "the default engine axis is the local vertical");
        assert_eq!(parse("again.toml", &to_toml(&ok).unwrap()).unwrap(), ok);
        for (block, field, allowed) in [
            ("position_lf_m = [0.0, 0.0, -1.0]\nvelocity_lf_m_s = [0.0, 0.0, 0.0]", "start.position_lf_m", "0 < z"),
            ("position_lf_m = [0.0, 0.0, 2e5]\nvelocity_lf_m_s = [0.0, 0.0, 0.0]", "start.position_lf_m", "1e5 m"),
            ("position_lf_m = [nan, 0.0, 10.0]\nvelocity_lf_m_s = [0.0, 0.0, 0.0]", "start.position_lf_m", "1e5 m"),
            (
                "position_lf_m = [0.0, 0.0, 10.0]\nvelocity_lf_m_s = [1500.0, 1500.0, 0.0]",
                "start.velocity_lf_m_s",
                "2000",
            ),
            (
                "position_lf_m = [0.0, 0.0, 10.0]\nvelocity_lf_m_s = [0.0, 0.0, 0.0]\nengine_axis_lf = [0.0, 0.0, 2.0]",
                "start.engine_axis_lf",
                "unit vector",
            ),
        ] {
            let e = parse("bad.toml", &with(block)).unwrap_err();
            let msg = e.to_string();
            assert_eq!(e.field.as_deref(), Some(field), "{msg}");
            assert!(msg.contains(allowed), "{msg}");
        }
        let range = mutate(
            "[orbit]\n",
            "[start]\nposition_lf_m = [0.0, 0.0, 10.0]\nvelocity_lf_m_s = [0.0, 0.0, 0.0]\n[orbit]\n",
        );
        let e = parse("bad.toml", &range).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("pdi.trigger"), "{e}");
    }

    #[test]
    fn unknown_preset_lists_available() {
        let e = load_preset("nope").unwrap_err().to_string();
        assert!(e.contains("baseline"), "{e}");
    }
}
