//! One output language: every `--json` output of every subcommand, every `--csv` file and every
//! JSON file `lander thesis` writes, walked against the naming convention (README, "Output
//! conventions"):
//!
//! - every key is snake_case (`^[a-z][a-z0-9_]*$`), except the keys of a data map (topic names
//!   under `messages` and `messages_per_topic`);
//! - every number that is not an integer carries its unit as the suffix ([`UNITS`]) of its key
//!   or of an enclosing key (`position_rel_site_m: {downrange: ..}`), or is dimensionless by name
//!   ([`DIMENSIONLESS`]: a fraction, a ratio, a normalized statistic), itself or an enclosing
//!   key, or sits in an object whose string field `unit` names it;
//! - no vector is a positional array: an array of 2 to 9 numbers is refused (a labelled object
//!   says which component is which); a matrix (an array of arrays) only as a covariance whose key
//!   ends in `_m2`, `_m2_s2` or `_rad2` (rows and columns in the axes its documentation names);
//! - no list of (name, value) pairs;
//! - phases, events and run ends are the same snake_case words everywhere, and no value is a Rust
//!   enum's Debug name (`PitchUp`, `FinalDescent3Km`).
//!
//! A CSV header follows the key rules, its numeric columns the unit rule, its `phase` and `event`
//! columns the vocabulary.

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

/// Unit suffixes.
const UNITS: [&str; 27] = [
    "_m",
    "_km",
    "_m_s",
    "_m_s2",
    "_s",
    "_ns",
    "_us",
    "_ms",
    "_rad",
    "_mrad",
    "_deg",
    "_arcsec",
    "_rad_s",
    "_deg_s",
    "_ppm",
    "_pct",
    "_hz",
    "_m2",
    "_m2_s2",
    "_rad2",
    "_g",
    "_n_m",
    "_bytes",
    "_per_s",
    "_mb",
    "_kb",
    "_rad_rtsec",
];

/// Words that make a number dimensionless: fractions and shares, ratios, normalized statistics
/// (NEES, NIS, z, R², p-values), interval ends of those, counts kept as floats, quaternion
/// components, unit vectors (`direction`).
const DIMENSIONLESS: [&str; 30] = [
    "relative_difference",
    "direction",
    "fraction",
    "fractions",
    "ratio",
    "ratios",
    "nees",
    "nis",
    "per_dof",
    "r_squared",
    "speedup",
    "faster_than_real_time",
    "eigenvalue",
    "effective_epochs",
    "null_below_90",
    "p_as_few_inside",
    "standard_error",
    "z",
    "alpha",
    "allowance",
    "lower",
    "upper",
    "interval",
    "bounds",
    "presence_word",
    "injected",
    "q_body_to_mci_x",
    "q_body_to_mci_y",
    "q_body_to_mci_z",
    "q_body_to_mci_s",
];

/// Keys whose object maps data (topic names) to values.
const DATA_MAPS: [&str; 2] = ["messages", "messages_per_topic"];

const PHASES: [&str; 6] = ["coast", "braking", "pitch_up", "approach", "terminal_descent", "touchdown"];
const EVENTS: [&str; 10] = [
    "start",
    "pdi",
    "end_of_braking",
    "end_of_pitch_up",
    "end_of_approach",
    "final_descent_3km",
    "terminal_descent",
    "touchdown",
    "contact",
    "grid",
];
const ENDS: [&str; 7] =
    ["touchdown", "frame_limit", "non_finite", "fsw_lost", "supervisor_lost", "plant_lost", "end_of_run"];

fn snake(k: &str) -> bool {
    let mut c = k.chars();
    c.next().is_some_and(|f| f.is_ascii_lowercase())
        && k.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !k.contains("__")
        && !k.ends_with('_')
}

fn has_unit(k: &str) -> bool {
    UNITS.iter().any(|u| k.ends_with(u))
}

fn dimensionless(k: &str) -> bool {
    let words: Vec<&str> = k.split('_').collect();
    DIMENSIONLESS.iter().any(|d| {
        let dw: Vec<&str> = d.split('_').collect();
        words.windows(dw.len()).any(|w| w == dw.as_slice())
    })
}

/// A Rust enum's Debug form: two capitalised words run together (`PitchUp`, `Pdi` is caught by
/// the vocabulary).
fn camel(v: &str) -> bool {
    let b = v.as_bytes();
    b.first().is_some_and(u8::is_ascii_uppercase)
        && v.chars().all(|c| c.is_ascii_alphanumeric())
        && v.chars().skip(1).any(|c| c.is_ascii_uppercase())
        && v.chars().any(|c| c.is_ascii_lowercase())
}

struct Walk<'a> {
    output: &'a str,
    problems: Vec<String>,
}

impl Walk<'_> {
    fn bad(&mut self, path: &str, what: String) {
        if self.problems.len() < 40 {
            self.problems.push(format!("{}: {path}: {what}", self.output));
        }
    }

    /// `keys`: the chain of keys from the root (array levels repeat their key).
    fn value(&mut self, v: &Value, path: &str, keys: &[&str], unit_sibling: bool) {
        let key = keys.last().copied().unwrap_or("");
        match v {
            Value::Object(m) => {
                let data_map = DATA_MAPS.contains(&key);
                let has_unit_field = m.get("unit").is_some_and(Value::is_string);
                for (k, x) in m {
                    if !data_map && !snake(k) {
                        self.bad(path, format!("key {k:?} is not snake_case"));
                    }
                    let mut ks = keys.to_vec();
                    ks.push(k);
                    self.value(x, &format!("{path}.{k}"), &ks, has_unit_field);
                }
            }
            Value::Array(a) => {
                let numbers = !a.is_empty() && a.iter().all(|x| x.is_number() || x.is_null());
                let matrix =
                    !a.is_empty() && a.iter().all(|x| x.as_array().is_some_and(|r| r.iter().all(Value::is_number)));
                if numbers && (2..=9).contains(&a.len()) && !key.ends_with("_m2") {
                    // A row of a covariance matrix is reached through the matrix's own key.
                    let in_matrix = keys.len() >= 2 && keys[keys.len() - 2] == key && cov(key);
                    if !in_matrix {
                        self.bad(path, format!("a positional array of {} numbers (use a labelled object)", a.len()));
                    }
                }
                if matrix && !cov(key) {
                    self.bad(path, "a matrix whose key does not name a covariance unit".to_owned());
                }
                if a.iter().all(|x| x.as_array().is_some_and(|p| p.len() == 2 && p[0].is_string())) && !a.is_empty() {
                    self.bad(path, "a list of (name, value) pairs (use an object)".to_owned());
                }
                for (i, x) in a.iter().enumerate().take(50) {
                    let mut ks = keys.to_vec();
                    ks.push(key);
                    self.value(x, &format!("{path}[{i}]"), &ks, unit_sibling);
                }
            }
            Value::Number(n) if n.is_f64() => {
                // The unit on the number's key or on an enclosing one (`position_m: {downrange: ..}`).
                let ok = keys.iter().any(|k| has_unit(k) || dimensionless(k)) || unit_sibling;
                if !ok {
                    self.bad(path, format!("the number {n} has no unit in its key {key:?}"));
                }
            }
            Value::String(s) => {
                let vocab: Option<&[&str]> = match key {
                    "phase" | "end_phase" => Some(&PHASES),
                    "event" | "epoch" => Some(&EVENTS),
                    "end" => Some(&ENDS),
                    "name" if keys.contains(&"events") => Some(&EVENTS),
                    _ => None,
                };
                if let Some(words) = vocab
                    && !words.iter().any(|w| s == w || s.starts_with(&format!("{w}:")))
                {
                    self.bad(path, format!("{key} {s:?} is not one of {words:?}"));
                }
                if camel(s) {
                    self.bad(path, format!("the value {s:?} is a Rust Debug name"));
                }
            }
            _ => {}
        }
    }
}

fn cov(key: &str) -> bool {
    ["_m2", "_m2_s2", "_rad2"].iter().any(|u| key.ends_with(u))
}

fn walk_json(output: &str, text: &str) -> Vec<String> {
    let v: Value = serde_json::from_str(text)
        .unwrap_or_else(|e| panic!("{output}: not JSON ({e}): {}", &text[..text.len().min(300)]));
    let mut w = Walk { output, problems: Vec::new() };
    w.value(&v, "", &[], false);
    w.problems
}

/// The README's entry for `label` (its "Outputs" list: `- \`lander run --json\`: ...`).
fn readme_entry(label: &str) -> String {
    let readme = include_str!("../../../README.md");
    let list =
        readme.split("<!-- outputs -->").nth(1).and_then(|r| r.split("<!-- end -->").next()).expect("the outputs list");
    let head = format!("- `{label}`:");
    let start = list.find(&head).unwrap_or_else(|| panic!("README lists no output {label}"));
    let rest = &list[start + head.len()..];
    rest[..rest.find("\n- `").unwrap_or(rest.len())].to_owned()
}

/// Every top-level key of the JSON `text` is named in the README's entry for `label`.
fn documented(label: &str, text: &str) -> Vec<String> {
    let v: Value = serde_json::from_str(text).unwrap();
    let entry = readme_entry(label);
    v.as_object()
        .map(|m| {
            m.keys()
                .filter(|k| !entry.contains(&format!("`{k}`")))
                .map(|k| format!("{label}: the key {k:?} is not in the README's outputs list"))
                .collect()
        })
        .unwrap_or_default()
}

/// Walks `text` and checks its keys are documented under `label`.
fn walk_documented(label: &str, output: &str, text: &str) -> Vec<String> {
    let mut p = walk_json(output, text);
    p.extend(documented(label, text));
    p
}

fn walk_csv(output: &str, text: &str) -> Vec<String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let first: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let mut problems = Vec::new();
    for (i, h) in header.iter().enumerate() {
        if !snake(h) {
            problems.push(format!("{output}: column {h:?} is not snake_case"));
        }
        let cell = first.get(i).copied().unwrap_or("");
        let numeric = cell.parse::<f64>().is_ok() && cell.contains(['.', 'e', 'E']);
        if numeric && !has_unit(h) && !dimensionless(h) {
            problems.push(format!("{output}: numeric column {h:?} has no unit"));
        }
    }
    for line in text.lines().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        for (h, words) in [("phase", &PHASES[..]), ("event", &EVENTS[..])] {
            if let Some(i) = header.iter().position(|x| *x == h)
                && let Some(c) = cells.get(i)
                && !c.is_empty()
                && !words.contains(c)
            {
                problems.push(format!("{output}: {h} {c:?} is not one of {words:?}"));
                return problems;
            }
        }
    }
    problems
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lander-naming-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Runs `lander args`; its stdout (exit codes 0, 1 and 9-15 are outputs too: a failed verdict
/// still prints its JSON).
fn lander(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_lander")).args(args).output().expect("run lander");
    let code = out.status.code().unwrap_or(-1);
    assert!(
        [0, 1, 3].contains(&code) || (9..=15).contains(&code),
        "lander {args:?} exited {code}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn check(problems: Vec<String>) {
    assert!(problems.is_empty(), "{} naming problems:\n{}", problems.len(), problems.join("\n"));
}

/// The walker finds what it is for (it could not pass on a dialect it should refuse).
#[test]
fn the_walker_refuses_each_dialect() {
    let cases = [
        (r#"{"dV": 1.5}"#, "snake_case"),
        (r#"{"touchdown_dv": 1.5}"#, "no unit"),
        (r#"{"position_m": [1.0, 2.0, 3.0]}"#, "positional"),
        (r#"{"counters": [["imu", 3], ["trn", 4]]}"#, "pairs"),
        (r#"{"phase": "PitchUp"}"#, "not one of"),
        (r#"{"kind": "FinalDescent3Km"}"#, "Debug name"),
        (r#"{"d_true_pos": [[1.0, 0.0], [0.0, 1.0]]}"#, "matrix"),
    ];
    for (text, what) in cases {
        let p = walk_json("case", text);
        assert!(p.iter().any(|x| x.contains(what)), "{text}: {p:?}");
    }
    for ok in [
        r#"{"touchdown_position_lf_m": {"downrange_m": 1.5, "up_m": 0.5}, "phase": "pitch_up"}"#,
        r#"{"d_true_pos_m2": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}"#,
        r#"{"nees_mean": {"position": 2.9}, "rows": [{"unit": "m", "mc_3sigma": 3.5}]}"#,
        r#"{"messages": {"/tf": 3}, "t_s": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]}"#,
    ] {
        check(walk_json("ok", ok));
    }
    assert!(!walk_csv("case", "t_s,phase,pos_x\n0.0,coast,1.5\n").is_empty());
    assert!(!walk_csv("case", "t_s,phase\n0.0,PitchUp\n").is_empty());
}

#[test]
fn in_process_outputs_speak_one_language() {
    let mut problems = Vec::new();
    for (label, args) in [
        ("lander reference --json", &["reference", "--json"][..]),
        ("lander run --json", &["run", "--seed", "3", "--json"]),
        ("lander lincov --json", &["lincov", "--json"]),
        ("lander budget --json", &["budget", "--json"]),
        ("lander mc --json", &["mc", "--runs", "4", "--seed", "1", "--json"]),
        ("lander mc --compare --json", &["mc", "--runs", "4", "--seed", "1", "--compare", "--json"]),
        ("lander faults --json", &["faults", "--runs", "2", "--seed", "1", "--json"]),
        ("lander bench --json", &["bench", "--runs", "1", "--json"]),
        ("lander bench --json", &["bench", "--lincov", "2", "--json"]),
    ] {
        problems.extend(walk_documented(label, &args.join(" "), &lander(args)));
    }
    let fuzz = ["bench", "--fuzz", "10", "--json"];
    problems.extend(walk_json(&fuzz.join(" "), &lander(&fuzz)));
    for (args, file) in [
        (&["reference", "--csv"][..], "reference.csv"),
        (&["lincov", "--csv"], "lincov.csv"),
        (&["trade", "--study", "thrust-accel", "--csv"], "trade.csv"),
    ] {
        let path = tmp(file);
        let mut a = args.to_vec();
        let p = path.to_str().unwrap().to_owned();
        a.push(&p);
        lander(&a);
        problems.extend(walk_csv(&args.join(" "), &std::fs::read_to_string(&path).unwrap()));
    }
    check(problems);
}

#[test]
fn every_trade_study_speaks_one_language() {
    let mut problems = Vec::new();
    for study in ["multi-parameter", "thrust-accel", "trn-altitude", "inertial-nav", "map-correlation"] {
        problems.extend(walk_documented("lander trade --json", study, &lander(&["trade", "--study", study, "--json"])));
    }
    let fa = ["trade", "--study", "final-approach", "--case", "2", "--json"];
    problems.extend(walk_documented("lander trade --json", &fa.join(" "), &lander(&fa)));
    check(problems);
}

#[test]
fn sil_and_its_recordings_speak_one_language() {
    let rec = tmp("sil.mcap");
    let _ = std::fs::remove_file(&rec);
    let r = rec.to_str().unwrap();
    let mut problems = walk_documented(
        "lander sil --json",
        "sil",
        &lander(&["sil", "--seed", "2", "--frames", "20000", "--record", r, "--json"]),
    );
    problems.extend(walk_documented("lander report --json", "report", &lander(&["report", r, "--json"])));
    problems.extend(walk_documented("lander replay --json", "replay", &lander(&["replay", r, "--json"])));
    // A writer that died: the file cut after its first complete chunks.
    let bytes = std::fs::read(&rec).unwrap();
    let cut = tmp("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let out = tmp("recovered.mcap");
    let _ = std::fs::remove_file(&out);
    let recovered = lander(&["recover", cut.to_str().unwrap(), out.to_str().unwrap(), "--json"]);
    problems.extend(walk_documented("lander recover --json", "recover", &recovered));
    check(problems);
}

#[test]
fn the_thesis_files_speak_one_language() {
    let dir = tmp("thesis");
    let _ = std::fs::remove_dir_all(&dir);
    lander(&["thesis", "--out", dir.to_str().unwrap()]);
    let mut problems = Vec::new();
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "json") {
            n += 1;
            problems.extend(walk_json(&p.display().to_string(), &std::fs::read_to_string(&p).unwrap()));
        }
    }
    assert!(n > 0, "lander thesis wrote no JSON");
    check(problems);
}
