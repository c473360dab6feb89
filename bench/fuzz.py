"""Long fuzz runs of the config parser and the MCAP and CSV readers (issue 7, item 5).

    python -m bench.fuzz --examples 5000              # every target, 5000 inputs each
    python -m bench.fuzz --examples 20000 --target mcap-mutations --seed 3

Run it as a module from the repository root, so that ``tests.fuzz_inputs`` imports.

Runs each target of tests/fuzz_inputs.py (the strategies and checks of tests/test_fuzz.py)
with hypothesis for N inputs and, unlike the test, keeps going after a failure: it prints,
per target, the inputs tried, how many were accepted and refused (with one of the project's
errors), and every distinct unexpected failure (exception type and message, first input).
Exit status 1 when any target failed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis.errors import HypothesisWarning

from tests.fuzz_inputs import TARGETS, Unexpected, importer_readers, target_strategy


def fuzz(
    name: str, examples: int, workdir: Path, seed: int | None, save: Path | None = None
) -> tuple[Counter, dict[str, str]]:
    """Run one target; (outcome counts, first input repr per distinct failure)."""
    _, check = TARGETS[name]
    counts: Counter = Counter()
    failures: dict[str, str] = {}

    @settings(
        max_examples=examples,
        deadline=None,
        database=None,
        derandomize=seed is None,
        suppress_health_check=list(HealthCheck),
    )
    @given(target_strategy(name, workdir))
    def run(example):
        counts["tried"] += 1
        try:
            counts[check(example, workdir)] += 1
        except Unexpected as failure:
            counts["unexpected"] += 1
            key = str(failure).splitlines()[0][:200]
            if key not in failures and save is not None:
                save.mkdir(parents=True, exist_ok=True)
                target = save / f"{name}-{len(failures)}"
                if isinstance(example, (bytes, str)):
                    target.write_bytes(
                        example if isinstance(example, bytes) else example.encode("utf-8", "surrogatepass")
                    )
                else:
                    target.write_text(repr(example))
            failures.setdefault(key, repr(example)[:400])

    if seed is not None:
        run = hypothesis_seed(seed)(run)
    run()
    return counts, failures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--examples", "-n", type=int, default=2000, help="inputs per target (default 2000)")
    parser.add_argument("--target", action="append", choices=sorted(TARGETS), help="run only these targets")
    parser.add_argument("--seed", type=int, default=None, help="hypothesis seed (default: derandomized)")
    parser.add_argument("--save", type=Path, default=None, help="write the first input of each failure here")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", HypothesisWarning)
    names = args.target or list(TARGETS)
    if "importers-text" in names and not importer_readers()[1]:
        names.remove("importers-text")
        print("importers-text: skipped (no gearcm.pipelines.formats.recordings readers)")
    total = Counter()
    failed = False
    with tempfile.TemporaryDirectory(prefix="gearcm-fuzz-") as tmp:
        for name in names:
            workdir = Path(tmp) / name
            workdir.mkdir()
            started = time.perf_counter()
            counts, failures = fuzz(name, args.examples, workdir, args.seed, args.save)
            total.update(counts)
            print(
                f"{name}: {counts['tried']} inputs, {counts['accepted']} accepted, {counts['refused']} refused, "
                f"{counts['unexpected']} unexpected ({len(failures)} distinct) in {time.perf_counter() - started:.1f} s"
            )
            for key, example in failures.items():
                failed = True
                print(f"  FAIL {key}\n       first input: {example}")
    print(f"total: {total['tried']} inputs, {total['unexpected']} unexpected")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
