"""The mutation score of ``make mutation`` and every surviving mutant, each with the reason it is equivalent.

``python -m benchmarks.mutation_report`` (after ``mutmut run``; ``make mutation`` calls it) reads mutmut's results
in ``mutants/`` and writes ``docs/results/mutation/survivors.csv`` (module, mutant, the change, its class and
why it is equivalent) and ``docs/results/mutation/score.csv`` (per module: mutants, killed, timed out, survived,
equivalent, not checked, and the score (killed + timed out) / (checked - equivalent)).

A survivor is *equivalent* when no test can tell it from the code: the rules below name each class (a dtype the
arithmetic restores, a device on CPU, an error message's text, a fast path that computes the same numbers, ...).
A survivor that no rule explains is *killable*: it wants a new test, and the report lists it first.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import re
import subprocess
import sys

from mutmut.stats import status_by_exit_code  # mutmut's own reading of its exit codes

# (class, pattern on the mutated line, why it is equivalent); the first match wins.
LINE_RULES: tuple[tuple[str, str, str], ...] = (
    ("dtype", r"dtype=None|astype\(None\)", "the value is already of that dtype, or the arithmetic promotes it"),
    ("device", r"device=None|devices=None|\.to\(None\)|map_location=None", "the same on CPU, where every test runs"),
    ("message", r"Error\(None\)|_as_points\(None|UpdateSchedule\([^,]+, None\)", "only an error message's text"),
    ("unknown dimension", r"reshape\([^)]*-2\)", "numpy (2.x) takes any negative size as the one unknown dimension"),
    ("dtype", r"np\.asarray\(\w+, (None)?\)", "the value is already of that dtype, or the arithmetic promotes it"),
    ("dummy branch", r"np\.where\(radiates, integral, 2\.0\)", "the denominator of the branch np.where does not take"),
    ("cache", r"distances is None\) or True", "the pairwise distances computed again: the same numbers"),
)
# (class, pattern on the removed text when the mutant drops an argument, why)
DROPPED_RULES: tuple[tuple[str, str, str], ...] = (
    ("dtype", r"dtype=", "the value is already of that dtype, or the arithmetic promotes it"),
    ("device", r"device=|map_location=", "the same on CPU, where every test runs"),
    (
        "cache",
        r"(config|cfg), dist(ances)?[,)]",
        "the pairwise distances the caller had are computed again: the same numbers",
    ),
)
# (class, mutated function, why): functions whose survivors are equivalent as a class (docs/development.md).
FUNCTION_RULES: tuple[tuple[str, str, str], ...] = (
    (
        "fast path",
        "_FusedAdam",
        "either path takes the same Adam step, or the gate is for an option _adam never sets or another torch's kernel",
    ),
    ("fast path", "_refresh_bounds", "a scalar clamp or the buffers' clamp: the same numbers"),
    ("fast path", "_sinc_kernel", "the small-batch path computes the same numbers"),
    ("test reference", "radiation_integral_quadrature", "the test-only reference's grid defaults"),
    ("same value", "secrecy_bound_in_area", "the best point is the area's corner on every grid that holds it"),
    ("same value", "_wrap", "(angle - pi) and (angle + pi) agree modulo 2 pi"),
)


def _diff(name: str, mutmut: str) -> tuple[list[str], list[str]]:
    out = subprocess.run([mutmut, "show", name], capture_output=True, text=True, check=False).stdout
    lines = [ln for ln in out.splitlines() if not re.match(r"^(---|\+\+\+) ", ln)]
    return [ln[1:].strip() for ln in lines if ln.startswith("-")], [
        ln[1:].strip() for ln in lines if ln.startswith("+")
    ]


def classify(name: str, removed: list[str], added: list[str]) -> tuple[str, str]:
    """``(class, reason)`` of a survivor; ``("killable", "")`` when no rule explains it."""
    function = name.rsplit("__mutmut_", 1)[0]
    for cls, fn, why in FUNCTION_RULES:
        if fn in function:
            return cls, why
    text = " ".join(added)
    for cls, pattern, why in LINE_RULES:
        if re.search(pattern, text):
            return cls, why
    gone = " ".join(removed)
    if len(removed) == 1 == len(added) and re.sub(r"([<>])=", r"\1", added[0]) == removed[0] != added[0]:
        return "boundary", "strict or not: the two differ only where a figure equals its bound exactly"
    for cls, pattern, why in DROPPED_RULES:
        if re.search(pattern, gone) and not re.search(pattern, text):
            return cls, why
    return "killable", ""


def _score(caught: int, killable: int) -> str:
    """caught / (checked - equivalent) in per cent; "-" where nothing killable was checked."""
    return f"{100 * caught / killable:.1f}" if killable > 0 else "-"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mutants", default="mutants", help="mutmut's folder")
    parser.add_argument("--out", default="docs/results/mutation", help="where the two CSVs go")
    parser.add_argument("--mutmut", default=os.path.join(os.path.dirname(sys.executable), "mutmut"))
    parser.add_argument("--equivalent", default=None, help="CSV of mutant,reason judged equivalent by reading")
    args = parser.parse_args(argv)
    judged = {}
    if args.equivalent and os.path.exists(args.equivalent):
        with open(args.equivalent, newline="") as f:
            judged = {row["mutant"]: row["reason"] for row in csv.DictReader(f)}
    metas = sorted(glob.glob(os.path.join(args.mutants, "**", "*.py.meta"), recursive=True))
    if not metas:
        raise SystemExit(f"no mutmut results under {args.mutants!r}: run `make mutation` first")
    scores, survivors = [], []
    for meta in metas:
        module = os.path.relpath(meta, args.mutants)[: -len(".meta")]
        with open(meta) as f:
            codes = json.load(f)["exit_code_by_key"]
        counts = {s: 0 for s in ("killed", "timeout", "survived", "not checked", "no tests", "other")}
        equivalent = 0
        for name, code in sorted(codes.items()):
            status = status_by_exit_code[code]
            counts[status if status in counts else "other"] += 1
            if status != "survived":
                continue
            removed, added = _diff(name, args.mutmut)
            cls, why = ("judged", judged[name]) if name in judged else classify(name, removed, added)
            equivalent += cls != "killable"
            survivors.append([module, name, " | ".join(removed), " | ".join(added), cls, why])
        checked = counts["killed"] + counts["timeout"] + counts["survived"]
        scores.append(
            [
                module,
                len(codes),
                counts["killed"],
                counts["timeout"],
                counts["survived"],
                equivalent,
                counts["not checked"] + counts["no tests"] + counts["other"],
                _score(counts["killed"] + counts["timeout"], checked - equivalent),
            ]
        )
    os.makedirs(args.out, exist_ok=True)
    survivors.sort(key=lambda row: (row[4] != "killable", row[0], row[1]))
    with open(os.path.join(args.out, "survivors.csv"), "w", newline="") as f:
        csv.writer(f).writerows([["module", "mutant", "removed", "added", "class", "why equivalent"], *survivors])
    header = ["module", "mutants", "killed", "timed out", "survived", "equivalent", "not checked", "score %"]
    total = [sum(row[i] for row in scores) for i in range(1, 7)]
    scores.append(["all", *total, _score(total[1] + total[2], total[1] + total[2] + total[3] - total[4])])
    with open(os.path.join(args.out, "score.csv"), "w", newline="") as f:
        csv.writer(f).writerows([header, *scores])
    print(" | ".join(header))
    for row in scores:
        print(" | ".join(str(x) for x in row))
    killable = [row for row in survivors if row[4] == "killable"]
    print(f"{len(killable)} killable survivors (want a test):")
    for row in killable:
        print(f"  {row[1]}: {row[2]} -> {row[3]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
