//! `lander thesis`'s directory (`report::thesis::write`), written once per test binary: every
//! table and figure it lists exists, the tables have the thesis' shape, and they show the trends
//! the thesis states in the text we have (its result tables and figures are withheld in our copy).

use covariance::trade::{CaseResult, StudyResult};
use std::path::PathBuf;
use std::sync::OnceLock;

struct Written {
    dir: PathBuf,
    artefacts: Vec<report::thesis::Artefact>,
}

fn written() -> &'static Written {
    static W: OnceLock<Written> = OnceLock::new();
    W.get_or_init(|| {
        tests::strict();
        let dir = std::env::temp_dir().join(format!("lander-thesis-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let artefacts = report::thesis::write(&dir, &|_| {}).expect("the thesis directory is written");
        Written { dir, artefacts }
    })
}

fn study(file: &str) -> StudyResult {
    let text = std::fs::read_to_string(written().dir.join(file)).expect("study JSON");
    serde_json::from_str(&text).expect("a study result")
}

/// The value labelled `name` (read back from JSON, a case's names are the labels' output keys).
fn value(c: &CaseResult, name: &str) -> f64 {
    let k = covariance::names::key(name);
    c.values.iter().find(|(n, _)| *n == k).map(|(_, v)| *v).unwrap_or_else(|| panic!("no value {name} ({k})"))
}

fn param<'a>(c: &'a CaseResult, name: &str) -> &'a str {
    let k = covariance::names::key(name);
    c.params.iter().find(|(n, _)| *n == k).map(|(_, v)| v.as_str()).unwrap_or_else(|| panic!("no param {name} ({k})"))
}

/// The data rows of a Markdown table file and the number of cells in each.
fn md_rows(file: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(written().dir.join(file)).expect("table");
    text.lines()
        .filter(|l| l.starts_with('|') && !l.starts_with("| ---"))
        .skip(1)
        .map(|l| l.trim_matches('|').split('|').map(|c| c.trim().to_owned()).collect())
        .collect()
}

#[test]
fn every_listed_artefact_exists_and_the_index_names_it() {
    let w = written();
    let index = std::fs::read_to_string(w.dir.join("README.md")).expect("index");
    for a in &w.artefacts {
        let p = w.dir.join(&a.file);
        assert!(p.metadata().map(|m| m.len() > 0).unwrap_or(false), "{} missing or empty", a.file);
        assert!(index.contains(&a.file) && index.contains(&a.produced_by), "the index lacks {}", a.file);
        if a.file.ends_with(".svg") {
            assert!(std::fs::read_to_string(&p).unwrap().contains("<svg"), "{} is not SVG", a.file);
            // Every figure also as PNG.
            let png = a.file.replace(".svg", ".png");
            assert!(w.artefacts.iter().any(|b| b.file == png), "{} has no PNG", a.file);
        }
        if a.file.ends_with(".png") {
            let bytes = std::fs::read(&p).unwrap();
            assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000, "{} is not a PNG figure", a.file);
        }
    }
    for item in [
        "Table 7.3",
        "Fig. 7.1",
        "Table 8.6",
        "Table 8.7",
        "Fig. 8.3",
        "Fig. 8.4",
        "Fig. 8.5",
        "Fig. 8.6",
        "Fig. 8.7",
        "Fig. 8.8",
    ] {
        assert!(w.artefacts.iter().any(|a| a.thesis.starts_with(item)), "nothing reproduces {item}");
    }
}

/// Table 7.3's shape: 3 locations × (position, velocity) × (DR, CT, ALT, magnitude) = 24 rows,
/// a column per variation (the nominal and Table 7.2's eight).
#[test]
fn table_7_3_has_the_thesis_shape() {
    let rows = md_rows("table-7.3.md");
    assert_eq!(rows.len(), 24);
    assert!(rows.iter().all(|r| r.len() == 1 + 9), "{rows:?}");
    assert_eq!(study("table-7.3.json").cases.len(), 9);
}

/// Section 8.5: "In Section 7.1, we identified two major drivers of inertial navigation error —
/// the initial navigation filter covariance matrix quality (... DSN) and the surface-relative
/// gravity model uncertainty". Of Table 7.2's improvements, the improved gravity model and the
/// improved DSN state reduce the touchdown position error the most; before PDI the DSN state
/// dominates. An altimeter switched on only after PDI (15 km, PDI at 17.5 km) is worse than the
/// nominal everywhere, and the terrain uncertainty orders the altitude error at 3 km.
#[test]
fn table_7_3_shows_the_drivers_of_inertial_navigation_error() {
    let r = study("table-7.3.json");
    let case = |v: &str| r.cases.iter().find(|c| param(c, "variation") == v).unwrap_or_else(|| panic!("no case {v}"));
    let td = |v: &str| value(case(v), "touchdown position magnitude [m]");
    let improvements = [
        "gravity 2 mGal",
        "DSN improved",
        "altimeter on at 30 km",
        "altimeter on at 25 km",
        "terrain 6.67 m",
        "perfect altimeter",
    ];
    let mut ranked: Vec<(&str, f64)> = improvements.iter().map(|v| (*v, td(v))).collect();
    ranked.sort_by(|a, b| a.1.total_cmp(&b.1));
    eprintln!("touchdown |p| by variation: {ranked:?} (nominal {:.1} m)", td("nominal"));
    let top: Vec<&str> = ranked.iter().take(2).map(|x| x.0).collect();
    assert!(top.contains(&"gravity 2 mGal") && top.contains(&"DSN improved"), "the two largest drivers: {top:?}");
    assert!(ranked.iter().all(|x| x.1 <= td("nominal")), "an improvement made it worse: {ranked:?}");
    let pre = |v: &str| value(case(v), "pre-PDI position magnitude [m]");
    assert!(improvements.iter().all(|v| *v == "DSN improved" || pre("DSN improved") < pre(v)));
    for loc in ["pre-PDI", "final descent 3 km", "touchdown"] {
        let q = format!("{loc} position magnitude [m]");
        assert!(value(case("altimeter on at 15 km"), &q) > value(case("nominal"), &q), "{q}");
    }
    let alt = |v: &str| value(case(v), "final descent 3 km position ALT [m]");
    assert!(alt("terrain 6.67 m") < alt("nominal") && alt("nominal") < alt("terrain 66.7 m"));
}

/// Tables 8.6-8.7: 18 cases each (3 TRN cycles × 2 gravity levels × 3 DSN qualities), the
/// columns of section 8.5.
#[test]
fn tables_8_6_and_8_7_have_the_thesis_shape() {
    for file in ["table-8.6", "table-8.7"] {
        let rows = md_rows(&format!("{file}.md"));
        assert_eq!(rows.len(), 18, "{file}");
        assert!(rows.iter().all(|r| r.len() == 3 + 6), "{file}: {rows:?}");
        assert_eq!(study(&format!("{file}.json")).cases.len(), 18);
    }
}

/// The trends of the multi-parameter study the thesis states or implies (sections 8.5 and 9:
/// "the initial dispersions of the vehicle in orbit and gravity model of the moon have a much
/// larger influence on the navigation errors and trajectory dispersions than do individual
/// components"; the trigger exists to absorb the initial downrange error): the ΔV dispersion
/// grows with a worse DSN state; the trigger cuts it for the medium and low DSN states; a
/// longer TRN cycle strictly grows the touchdown footprint (each TRN window opens on the truth
/// and the map error decorrelates between fixes: issue 18's finding).
#[test]
fn tables_8_6_and_8_7_show_the_thesis_trends() {
    let (none, trig) = (study("table-8.6.json"), study("table-8.7.json"));
    let find = |r: &StudyResult, cycle: &str, g: &str, dsn: &str| -> CaseResult {
        r.cases
            .iter()
            .find(|c| param(c, "TRN cycle [s]") == cycle && param(c, "gravity [mGal]") == g && param(c, "DSN") == dsn)
            .cloned()
            .unwrap_or_else(|| panic!("no case {cycle} {g} {dsn}"))
    };
    let dv = "ΔV at nominal touchdown [m/s]";
    for r in [&none, &trig] {
        for cycle in ["10", "30", "60"] {
            for g in ["20", "2"] {
                let [h, m, l] = ["high", "medium", "low"].map(|d| value(&find(r, cycle, g, d), dv));
                assert!(h < m && m < l, "ΔV by DSN {h} {m} {l} ({cycle} s, {g} mGal)");
                for d in ["high", "medium", "low"] {
                    let [a, b, c] = ["10", "30", "60"].map(|cy| value(&find(r, cy, g, d), "touchdown position DR [m]"));
                    assert!(a < b && b < c, "footprint by TRN cycle {a} {b} {c} ({g} mGal, {d})");
                }
            }
        }
    }
    for d in ["medium", "low"] {
        let (u, t) = (value(&find(&none, "10", "2", d), dv), value(&find(&trig, "10", "2", d), dv));
        assert!(t < 0.8 * u, "the trigger cuts the ΔV dispersion of a {d} DSN state: {t} vs {u}");
    }
}

/// Section 8.3: TRN "eliminates a large majority of the relative navigation error" when active:
/// flying it lower (off at 0.5 km instead of 4 km, on from 6 km) shrinks the touchdown footprint,
/// with and without the trigger; and the footprint with TRN is a small fraction of the
/// inertial-only one (Table 7.3's touchdown error).
#[test]
fn trn_lower_limit_shrinks_the_footprint() {
    let r = study("figs-8.6-8.7.json");
    for trig in ["great circle", "none"] {
        let at = |off: &str| {
            r.cases
                .iter()
                .find(|c| {
                    param(c, "trigger") == trig && param(c, "TRN on [km]") == "6" && param(c, "TRN off [km]") == off
                })
                .map(|c| value(c, "touchdown position DR [m]"))
                .unwrap_or_else(|| panic!("no case off at {off}"))
        };
        assert!(at("0.5") < 0.5 * at("4"), "{trig}: {} vs {}", at("0.5"), at("4"));
    }
    let inertial = study("table-7.3.json");
    let with_trn = value(&r.cases[0], "touchdown position DR [m]");
    assert!(with_trn < 0.1 * value(&inertial.cases[0], "touchdown position DR [m]"));
}
