"""A study's results directory: append-safe while it runs, one Parquet table when it ends.

    RESULTS/study.json        the study (its file's content, digest, code version, trial count)
    RESULTS/parts/NNNNNNNN.json  one finished trial's row, written atomically (tmp + rename)
    RESULTS/journal.jsonl     one line per event: session (a start or resume), submit, done
    RESULTS/results.parquet   every row, one per trial, sorted by trial (rewritten at the end)

A killed study leaves its finished trials' part files; the next `sweep` of the same study into the
same directory runs only the trials without one. The journal is what a resume is checked against.
"""
from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

from ..version import package_version


def code_version() -> str:
    """`git describe` of the checkout this package runs from, else the package version."""
    here = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty", "--tags"],
                             capture_output=True, text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            return f"{package_version()}+git.{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return package_version()


class ResultStore:
    def __init__(self, root, study, fresh: bool = False, kind: str = "sweep"):
        from .spec import StudyError
        self.root = Path(root)
        self.parts = self.root / "parts"
        self.journal_path = self.root / "journal.jsonl"
        self.meta_path = self.root / "study.json"
        self.version = code_version()
        if fresh and self.root.exists():
            for p in list(self.parts.glob("*.json")) + [self.journal_path, self.meta_path,
                                                        self.root / "results.parquet"]:
                p.unlink(missing_ok=True)
        self.parts.mkdir(parents=True, exist_ok=True)
        meta = {"name": study.name, "kind": kind, "digest": study.digest(), "study": study.raw,
                "study_path": str(study.path) if study.path else None, "code_version": self.version}
        if self.meta_path.exists():
            old = json.loads(self.meta_path.read_text())
            if old.get("digest") != meta["digest"] or old.get("kind") != kind:
                raise StudyError(f"{self.root} holds the results of another study ({old.get('name')!r}, "
                                 f"digest {old.get('digest')}); give another --out or --fresh to start over")
        else:
            _atomic_write(self.meta_path, json.dumps(meta, indent=1, default=str))
        self.journal = open(self.journal_path, "a", buffering=1)
        self.log("session", pid=os.getpid(), code_version=self.version)

    def log(self, event: str, **fields) -> None:
        self.journal.write(json.dumps({"event": event, "time": time.time(), **fields}) + "\n")

    def done_trials(self) -> set[int]:
        return {int(p.stem) for p in self.parts.glob("*.json")}

    def write(self, row: dict) -> None:
        row = dict(row, code_version=self.version)
        _atomic_write(self.parts / f"{int(row['trial']):08d}.json", json.dumps(row, default=str))
        self.log("done", trial=int(row["trial"]), status=row.get("status"))

    def rows(self) -> list[dict]:
        return sorted((json.loads(p.read_text()) for p in self.parts.glob("*.json")), key=lambda r: r["trial"])

    def consolidate(self, name: str = "results.parquet") -> Path:
        """Every part into one Parquet table (pyarrow), one row per trial."""
        path = self.root / name
        write_table(self.rows(), path)
        return path

    def close(self) -> None:
        self.journal.close()


def write_table(rows: list[dict], path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    columns: list[str] = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    data = {}
    for c in columns:
        values = [r.get(c) for r in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds <= {int, float} and float in kinds:        # one number type per column
            values = [None if v is None else float(v) for v in values]
        elif len(kinds) > 1:
            values = [None if v is None else str(v) for v in values]
        data[c] = values
    tmp = path.with_suffix(path.suffix + ".tmp")
    pq.write_table(pa.table(data), tmp)
    os.replace(tmp, path)


def read_table(path) -> list[dict]:
    """The rows of a results table (Parquet) as dicts."""
    import pyarrow.parquet as pq
    return pq.read_table(path).to_pylist()


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        f.write(text)          # a killed process leaves the old file or the new one, never half of one
    os.replace(tmp, path)
