"""`gearcm detect evaluate` on the paper dataset's features, old against new in one run (issue 13, goal 4).

    python bench/evaluate.py                                  # features built into runs/bench/evaluate/
    python bench/evaluate.py runs/paper/features/features.parquet --repeats 3
    python bench/evaluate.py FEATURES --jobs default,1,2      # the --jobs cases to time

The old code is the commit before the throughput work, from the git history
(bench/baseline.py). Every run is the CLI in its own process (``python -P -m
gearcm.pipelines.cli detect evaluate FEATURES --config configs/paper.toml --out DIR``:
imports, the evaluation and the report included), old then new for each case and repeat,
so that both see the same machine; the table shows the fastest repeat of each. Cases:
``default`` is each version's own --jobs default (old: 1, new: every core), a number
passes that --jobs to both.

Then the numbers: every run's report.json (the evaluation table ``metrics``, the
per-scenario table and the rest of the document) against the first old run's -- the max
|old - new| of every numeric column of the evaluation table, and whether anything else
differs -- and, from one library call of each version (``evaluate_features``, the call
the CLI makes), every column of the metrics, per-window scores, per-scenario, folds and
failures tables (skip with --no-tables).

Without a FEATURES argument the paper dataset and its features are built with this tree
into runs/bench/evaluate/ (about 2 minutes on 2 cores), and reused when present.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CONFIG = ROOT / "configs" / "paper.toml"
CLI = ["-m", "gearcm.pipelines.cli"]

#: a child that runs the library call behind `gearcm detect evaluate` and pickles its tables
TABLES_CHILD = """
import pickle, sys
from gearcm.pipelines.formats.tables import read_table
from gearcm.pipelines.stages.detect import evaluate_features, load_detect_section
features, config, out, jobs = sys.argv[1:5]
frame, _ = read_table(features)
result = evaluate_features(features, load_detect_section(config), frame=frame, n_jobs=int(jobs))
names = ("metrics", "scores", "per_scenario", "folds", "failures")
with open(out, "wb") as fh:
    pickle.dump({name: getattr(result, name) for name in names}, fh)
"""


def _python(argv: list[str], old: bool, what: str) -> float:
    """Seconds that ``python -P argv`` takes with the old or the new gearcm; exits on failure."""
    from baseline import run_old

    started = time.perf_counter()
    if old:
        done = run_old(argv, capture_output=True, text=True, cwd=ROOT)
    else:
        done = subprocess.run([sys.executable, "-P", *argv], capture_output=True, text=True, cwd=ROOT)
    elapsed = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"bench: {what} ({'old' if old else 'new'}) failed:\n{done.stdout}\n{done.stderr}")
    return elapsed


def build_features(out: Path) -> Path:
    """The paper dataset's features table under ``out`` (built with this tree unless present)."""
    table = out / "features" / "features.parquet"
    if table.is_file():
        print(f"reusing {table}", flush=True)
        return table
    print(f"building the paper dataset and its features into {out} ...", flush=True)
    _python([*CLI, "simulate", str(CONFIG), "--out", str(out / "dataset")], False, "gearcm simulate")
    argv = [*CLI, "features", str(out / "dataset"), "--config", str(CONFIG), "--out", str(out / "features")]
    _python(argv, False, "gearcm features")
    return table


def _numeric(values: list) -> bool:
    return all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values)


def column_differences(old_rows: list[dict], new_rows: list[dict]) -> list[tuple[str, str]]:
    """Per column of two lists of records (report.json tables): the max |old - new| of a
    numeric column (None, i.e. NaN, equal to None), or whether the values are identical."""
    if len(old_rows) != len(new_rows):
        return [("(rows)", f"{len(old_rows)} old against {len(new_rows)} new")]
    columns = list(dict.fromkeys(key for row in old_rows + new_rows for key in row))
    out = []
    for column in columns:
        a = [row.get(column) for row in old_rows]
        b = [row.get(column) for row in new_rows]
        if _numeric(a) and _numeric(b):
            if any((x is None) != (y is None) for x, y in zip(a, b, strict=True)):
                out.append((column, "NaN in one only"))
                continue
            worst = max((abs(x - y) for x, y in zip(a, b, strict=True) if x is not None), default=0.0)
            out.append((column, f"{worst:.3g}"))
        else:
            differing = sum(x != y for x, y in zip(a, b, strict=True))
            out.append((column, "identical" if not differing else f"{differing} rows differ"))
    return out


def frame_differences(old, new) -> list[tuple[str, str]]:
    """Per column of two DataFrames: max |old - new| of a numeric column (NaN equal to NaN)
    with a note when not bit-identical, else whether the values are identical."""
    import numpy as np

    if list(old.columns) != list(new.columns) or len(old) != len(new):
        return [("(shape)", f"{old.shape} {list(old.columns)} against {new.shape} {list(new.columns)}")]
    out = []
    for column in old.columns:
        a, b = old[column].to_numpy(), new[column].to_numpy()
        dtype = "" if old[column].dtype == new[column].dtype else f" (dtype {old[column].dtype} -> {new[column].dtype})"
        if a.dtype.kind in "fiub" and b.dtype.kind in "fiub":
            a, b = a.astype(float), b.astype(float)
            if np.any(np.isnan(a) != np.isnan(b)):
                out.append((column, "NaN in one only" + dtype))
                continue
            worst = float(np.max(np.abs(a - b), initial=0.0, where=~np.isnan(a)))
            exact = np.array_equal(a, b, equal_nan=True)
            out.append((column, f"{worst:.3g}" + ("" if exact else " (not bit-identical)") + dtype))
        else:
            differing = sum(not (x == y or (x != x and y != y)) for x, y in zip(a, b, strict=True))
            out.append((column, ("identical" if not differing else f"{differing} rows differ") + dtype))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("features", nargs="?", type=Path, help="a features table (default: built into --out)")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "bench" / "evaluate", help="where to build it")
    parser.add_argument("--repeats", type=int, default=2, help="runs of each case and version (the fastest counts)")
    parser.add_argument("--jobs", default="default,1", help="comma-separated --jobs cases ('default': each version's)")
    parser.add_argument("--no-tables", action="store_true", help="skip the library-level comparison of all tables")
    args = parser.parse_args()
    features = (args.features or build_features(args.out)).resolve()
    cases = [c.strip() for c in args.jobs.split(",") if c.strip()]

    times: dict[tuple[str, str], list[float]] = {}
    documents: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for case in cases:
                for version in ("old", "new"):
                    out = Path(tmp, f"{version}-{case}-{repeat}")
                    argv = [*CLI, "detect", "evaluate", str(features), "--config", str(CONFIG), "--out", str(out)]
                    if case != "default":
                        argv += ["--jobs", case]
                    print(f"[{version}] --jobs {case}, run {repeat + 1} ...", flush=True)
                    times.setdefault((case, version), []).append(_python(argv, version == "old", "detect evaluate"))
                    documents[out.name] = json.loads((out / "report.json").read_text())
        tables = {}
        if not args.no_tables:
            for version in ("old", "new"):
                print(f"[{version}] evaluate_features (the library call), for the tables ...", flush=True)
                path = Path(tmp, f"tables-{version}.pickle")
                _python(["-c", TABLES_CHILD, str(features), str(CONFIG), str(path), "1"], version == "old", "tables")
                with open(path, "rb") as fh:
                    tables[version] = pickle.load(fh)

    from baseline import BASELINE_COMMIT

    reference_name = f"old-{cases[0]}-0"
    reference = documents[reference_name]
    print(
        f"\ngearcm detect evaluate {features} ({len(reference['metrics'])} metric rows), [detect] of "
        f"{CONFIG.relative_to(ROOT)}, {os.cpu_count()} cores; old = {BASELINE_COMMIT}, fastest of {args.repeats}"
    )
    print(f"{'case':<34} {'old s':>8} {'new s':>8} {'ratio':>7}")
    for case in cases:
        old_s, new_s = min(times[(case, "old")]), min(times[(case, "new")])
        label = "default --jobs (old 1, new all cores)" if case == "default" else f"--jobs {case}"
        print(f"{label:<34} {old_s:>8.1f} {new_s:>8.1f} {old_s / new_s:>6.1f}x")
    print(
        f"  (all runs, s: {', '.join(f'{c}/{v} ' + '/'.join(f'{t:.1f}' for t in ts) for (c, v), ts in times.items())})"
    )

    print(f"\nreport.json of every run against {reference_name}:")
    for name, document in documents.items():
        others = sorted(k for k in set(reference) | set(document) if k not in ("metrics", "per_scenario"))
        differing = [k for k in others if reference.get(k) != document.get(k)]
        same_tables = (
            reference["metrics"] == document["metrics"] and reference["per_scenario"] == document["per_scenario"]
        )
        verdict = (
            "identical" if same_tables and not differing else f"DIFFERS (tables equal: {same_tables}; {differing})"
        )
        print(f"  {name:<18} {verdict}")
    newest = next(name for name in documents if name.startswith("new-"))
    print(f"\nevaluation table (report.json metrics), {reference_name} against {newest}: max |old - new| per column")
    for column, difference in column_differences(reference["metrics"], documents[newest]["metrics"]):
        print(f"  {column:<16} {difference}")
    worst = []
    if tables:
        print("\nevaluate_features tables, old against new (max |old - new| per column; NaN = NaN):")
        for name in tables["old"]:
            print(f"  {name} ({len(tables['old'][name])} rows)")
            for column, difference in frame_differences(tables["old"][name], tables["new"][name]):
                print(f"    {column:<32} {difference}")
                worst.append(difference)
    identical = all(document == reference for document in documents.values())
    identical = identical and all(d in ("identical", "0") for d in worst)
    print(f"\nevery reported number unchanged: {'yes, bit for bit' if identical else 'NO'}")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
