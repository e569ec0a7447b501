#!/usr/bin/env python3
"""A campaign's Parquet tables read by pyarrow and pandas, readers lander does not use.

usage: tables-check.py DIR README.md

DIR is `lander mc --out DIR` of a whole campaign (campaign.json, runs.parquet,
statistics.parquet). Checks, failing loudly on the first difference:
  * both files' columns are exactly the README's documented ones, names and types (the
    README's `{placeholder}` patterns expanded), each once;
  * the metadata names the campaign that campaign.json describes;
  * runs.parquet has one row per run, in run order, and its contact values give, by pandas'
    own arithmetic, the touchdown σ that campaign.json reports;
  * statistics.parquet's σ at the events are campaign.json's, exactly, and LinCov's σ is there.
"""

import itertools
import json
import math
import re
import sys

import pyarrow.parquet as pq

PLACEHOLDERS = {
    "axis": ["downrange", "crossrange", "up"],
    "body": ["x", "y", "z"],
    "event": ["pdi", "final_descent_3km", "terminal_descent", "touchdown"],
    "sensor": ["imu", "star_tracker", "altimeter", "trn", "velocimeter", "hda"],
    "aiding": ["star_tracker", "altimeter", "trn", "velocimeter", "hda"],
    "counter": ["accepted", "rejected_invalid", "rejected_time", "rejected_gate", "silences", "unused_ambiguous"],
    "block": ["pos", "vel", "att"],
}


def documented(readme, marker):
    """The (name, type) columns of the README table after `<!-- marker -->`, expanded."""
    text = readme.split(f"<!-- {marker} -->", 1)[1].split("<!-- end -->", 1)[0]
    out = []
    for line in text.splitlines():
        m = re.match(r"\|\s*`([^`]+)`\s*\|\s*(\w+)\s*\|", line)
        if not m:
            continue
        pattern, typ = m.groups()
        keys = re.findall(r"\{(\w+)\}", pattern)
        for values in itertools.product(*(PLACEHOLDERS[k] for k in keys)):
            name = pattern
            for k, v in zip(keys, values):
                name = name.replace("{" + k + "}", v, 1)
            out.append((name, typ))
    return out


def schema_of(table):
    return [(f.name, str(f.type)) for f in table.schema]


def check_schema(table, readme, marker, path):
    want, got = documented(readme, marker), schema_of(table)
    if len(set(got)) != len(got) or len(set(want)) != len(want):
        sys.exit(f"{path}: a column is named twice (file or README)")
    if set(want) != set(got):
        missing = sorted(set(want) - set(got))
        extra = sorted(set(got) - set(want))
        sys.exit(f"{path}: columns differ from the README: missing {missing[:8]}, undocumented {extra[:8]}")


def main():
    out_dir, readme_path = sys.argv[1], sys.argv[2]
    readme = open(readme_path, encoding="utf-8").read()
    campaign = json.load(open(f"{out_dir}/campaign.json", encoding="utf-8"))
    campaign = campaign.get("campaign", campaign)
    runs_t = pq.read_table(f"{out_dir}/runs.parquet")
    stats_t = pq.read_table(f"{out_dir}/statistics.parquet")
    check_schema(runs_t, readme, "runs.parquet columns", "runs.parquet")
    check_schema(stats_t, readme, "statistics.parquet columns", "statistics.parquet")

    for t, name in [(runs_t, "runs"), (stats_t, "statistics")]:
        meta = {k.decode(): v.decode() for k, v in (t.schema.metadata or {}).items()}
        if meta.get("lander.seed") != str(campaign["seed"]) or meta.get("lander.runs") != str(campaign["runs"]):
            sys.exit(f"{name}.parquet metadata {meta} is not campaign seed {campaign['seed']} runs {campaign['runs']}")
        for key in ["lander.scenario", "lander.scenario_hash", "lander.commit", "lander.shard_format"]:
            if not meta.get(key):
                sys.exit(f"{name}.parquet metadata has no {key}")

    runs = runs_t.to_pandas()
    n = campaign["runs"]
    if len(runs) != n or list(runs["run"]) != list(range(n)) or set(runs["seed"]) != {campaign["seed"]}:
        sys.exit(f"runs.parquet: {len(runs)} rows, runs {list(runs['run'])[:5]}..., not runs 0..{n} of seed {campaign['seed']}")
    if int(runs["landed"].sum()) != campaign["landed"]:
        sys.exit(f"runs.parquet: {runs['landed'].sum()} landed, campaign.json {campaign['landed']}")
    td = campaign["touchdown"]
    landed = runs[runs["landed"]]
    for i, axis in enumerate(PLACEHOLDERS["axis"]):
        for col, key, label in [(f"contact_pos_{axis}_m", "position_sigma", f"{axis}_m"),
                                (f"contact_vel_{axis}_m_s", "velocity_sigma", f"{axis}_m_s")]:
            mine, theirs = landed[col].std(ddof=1), td[key][label]
            # Two summation orders of the same numbers: equal to rounding (1e-9 relative is ~1e7 ulp).
            if not math.isclose(mine, theirs, rel_tol=1e-9, abs_tol=1e-12):
                sys.exit(f"σ of {col} by pandas {mine!r}, campaign.json {theirs!r}")

    stats = stats_t.to_pandas()
    events = {"pdi": 0, "terminal_descent": 1, "touchdown": 2}
    checked = 0
    for epoch, k in events.items():
        ev = campaign["events"][k]
        for q, key, label in [("nav_error_pos", "nav_error_sigma", "pos_{}_m"), ("nav_error_vel", "nav_error_sigma", "vel_{}_m_s"),
                              ("rel_nav_error_pos", "relative_nav_error_sigma", "{}_m"),
                              ("dispersion_pos", "dispersion_sigma", "pos_{}_m")]:
            for axis in PLACEHOLDERS["axis"]:
                row = stats[(stats.epoch == epoch) & (stats.quantity == q) & (stats.axis == axis)]
                if len(row) != 1:
                    sys.exit(f"statistics.parquet: {len(row)} rows for {epoch} {q} {axis}")
                sigma, want = float(row["sigma"].iloc[0]), ev[key][label.format(axis)]
                if sigma != want:
                    sys.exit(f"statistics.parquet: {epoch} {q} {axis} σ {sigma!r}, campaign.json {want!r}")
                if not float(row["lincov_sigma"].iloc[0]) > 0:
                    sys.exit(f"statistics.parquet: {epoch} {q} {axis} has no LinCov σ")
                checked += 1
    grid = stats[stats.epoch == "grid"]
    if grid.empty or grid["lincov_sigma"].isna().all():
        sys.exit("statistics.parquet: no grid rows with LinCov σ")
    print(f"tables: {runs_t.num_columns} run columns × {len(runs)} runs and {len(stats)} statistics rows "
          f"match the README and campaign.json ({checked} σ exact)")


main()
