#!/usr/bin/env python3
"""Populations assembled from a sweep of plain seeds, without retraining (tv train --population).

Member j of population seed s is the plain run of seed s·K + j (`population.member_seeds`), so a
``tv sweep --seeds 0-(S·K−1)`` of one setting holds every member of the population runs 0 … S−1.
For each population seed whose members are all there (and finished), this script makes the choice
``tv train --population K`` makes (`population.choose_member` over the members' own selection
scores in config.json: the selection conditions only, no validation data), and writes
``OUT/seed-s/`` with the kept member's policy.pt, its config.json (with the population record) and
population.json: folders that ``scripts/edge_validation.py OUT`` and ``scripts/seed_table.py
OUT/seed-*`` read like a sweep's.

Usage: ``python scripts/population_study.py SWEEP/SETTING --size K --out OUT``
(docs/study/population_paper_rule.txt: ``--size 2`` over the defaults' seeds 0-39)
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from tv_rl_tuner.training.artefacts import write_json
from tv_rl_tuner.training.population import POPULATION_FILE, member_seeds, population_record


def assemble(sweep: Path, size: int, out: Path) -> list[dict]:
    """Write ``out/seed-s/`` for every complete population of ``size`` in ``sweep``; return the
    population records (`tv train --population`'s population.json)."""
    done = {int(d.name.split("-", 1)[1]) for d in sweep.glob("seed-*")
            if (d / "policy.pt").is_file() and (d / "config.json").is_file()}
    records = []
    for s in range(max(done, default=-1) // size + 1):
        seeds = member_seeds(s, size)
        if not set(seeds) <= done:
            continue
        dirs = [sweep / f"seed-{m}" for m in seeds]
        record = population_record(s, seeds, dirs, assembled_from=str(sweep))
        best = record["chosen"]
        run = out / f"seed-{s}"
        run.mkdir(parents=True, exist_ok=True)
        shutil.copy2(dirs[best] / "policy.pt", run / "policy.pt")
        config = json.loads((dirs[best] / "config.json").read_text())
        write_json(run / "config.json", {**config, "population": record})
        write_json(run / POPULATION_FILE, record)
        records.append(record)
    return records


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sweep", type=Path, help="a sweep setting's folder (seed-0, seed-1, …)")
    p.add_argument("--size", type=int, default=2, help="members per population (default 2)")
    p.add_argument("--out", type=Path, required=True, help="folder for the population runs")
    args = p.parse_args(argv)
    if not args.sweep.is_dir():
        print(f"population_study: {args.sweep}: no such folder", file=sys.stderr)
        return 2
    if args.size < 1:
        print("population_study: --size must be >= 1", file=sys.stderr)
        return 2
    records = assemble(args.sweep, args.size, args.out)
    if not records:
        print(f"population_study: {args.sweep} holds no complete population of {args.size}",
              file=sys.stderr)
        return 1
    for r in records:
        sc = r["members"][r["chosen"]]["score"]
        print(f"seed {r['seed']}: members {r['seeds']}, kept seed {r['chosen_seed']} "
              f"({sc['wins']}/{sc['n']} selection wins, ratio {sc['mean_ex_ratio']:.3f})")
    print(f"{len(records)} populations of {args.size} → {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
