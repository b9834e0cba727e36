#!/usr/bin/env python3
"""Adopt the completed stages of an `arena paper` directory written with records schema 2 into
a study directory (schema 3), so that `arena study` does not run them again.

    scripts/adopt-paper-runs.py PAPER_DIR STUDY_DIR test1=baseline test2=manhattan test3=sqe_k1

Only for stages whose behaviour is unchanged between the two versions: the runs of tests 1-3 of
`arena paper` (commit f275aa7, schema 2) are byte-identical to those of the study's variants of
the same configuration and draws (checked: `arena paper --quick` with both binaries gives the same
ticks.csv, telemetry.csv and segments.csv for every test). Schema 3 only adds fields with
defaults (`LstmSettings.inputs`, observed) and renames the plan (`paper.json` -> `study.json`,
which the study writes itself), so the adoption moves each mapped run directory to its variant's
name, moves the LSTMs to `lstm/<baseline>-observed/`, and rewrites `schema_version` 2 -> 3 in
every JSON record it moves; nothing else in a record changes. Only complete stages are adopted
(a run with `status: completed`, an LSTM with its model and outcome record); the rest is left
where it was. Every adopted stage is listed in STUDY_DIR/adopted.json with where it came from.
"""

import json
import shutil
import sys
from pathlib import Path


def bump(path: Path) -> None:
    record = json.loads(path.read_text())
    if record.get("schema_version") != 2:
        raise SystemExit(f"{path}: schema_version {record.get('schema_version')}, expected 2")
    record["schema_version"] = 3
    path.write_text(json.dumps(record, indent=2) + "\n")


def main() -> None:
    if len(sys.argv) < 4:
        raise SystemExit(__doc__)
    paper, study = Path(sys.argv[1]), Path(sys.argv[2])
    mapping = dict(arg.split("=", 1) for arg in sys.argv[3:])
    baseline = mapping.get("test1")
    adopted = []
    for seed_dir in sorted(paper.glob("seed_*")):
        target = study / seed_dir.name
        for test, variant in mapping.items():
            run = seed_dir / test
            summary = run / "summary.json"
            if not summary.is_file() or json.loads(summary.read_text()).get("status") != "completed":
                continue
            dest = target / variant
            if dest.exists():
                raise SystemExit(f"{dest} exists already")
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(str(run), str(dest))
            for record in dest.rglob("*.json"):
                bump(record)
            adopted.append({"from": str(run), "to": str(dest)})
        lstm = seed_dir / "lstm"
        for model in sorted(lstm.glob("robot_*.safetensors")):
            outcome = model.with_suffix(".json")
            losses = Path(f"{model}.losses.csv")
            if not (outcome.is_file() and losses.is_file()) or baseline is None:
                continue
            dest = target / "lstm" / f"{baseline}-observed"
            dest.mkdir(parents=True, exist_ok=True)
            for f in (model, outcome, losses):
                shutil.move(str(f), str(dest / f.name))
            bump(dest / outcome.name)
            adopted.append({"from": str(model), "to": str(dest / model.name)})
    log = study / "adopted.json"
    previous = json.loads(log.read_text()) if log.is_file() else []
    log.write_text(json.dumps(previous + adopted, indent=2) + "\n")
    print(f"adopted {len(adopted)} stage(s) into {study}")


if __name__ == "__main__":
    main()
