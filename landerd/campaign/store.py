"""``OUT/``: the campaign's identity and its runs, one JSON line each, written as they finish.

``OUT/campaign.json`` holds the campaign (and its fingerprint: the seed, scenarios, dispersions
and configuration that decide every run); a rerun into the same OUT resumes it, and a
different campaign there is refused. ``OUT/runs.jsonl`` gets one line per finished run,
flushed and fsynced at once, so an interrupted campaign (Ctrl-C, SIGKILL, power) loses no
finished run; a torn last line (killed mid-write) is cut off when the file is opened again.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from landerd.campaign.spec import Campaign
from landerd.config import to_dict

CAMPAIGN_FILE = "campaign.json"
RUNS_FILE = "runs.jsonl"
SUMMARY_FILE = "summary.json"


class StoreError(ValueError):
    """OUT holds something this campaign cannot continue."""


class RunStore:
    def __init__(self, out: str | Path, campaign: Campaign) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.campaign = campaign
        self._claim()
        self.path = self.out / RUNS_FILE
        self.records: dict[int, dict[str, Any]] = {}
        self._load()
        self._file = self.path.open("a", encoding="utf-8")

    def _claim(self) -> None:
        ident = self.out / CAMPAIGN_FILE
        mine = {
            "name": self.campaign.name,
            "fingerprint": self.campaign.fingerprint(),
            "seed": self.campaign.seed,
            "scenarios": [dataclasses.asdict(s) for s in self.campaign.scenarios],
            "dispersions": {d.key: d.raw for d in self.campaign.dispersions},
            "config": to_dict(self.campaign.config),
        }
        if ident.exists():
            try:
                theirs = json.loads(ident.read_text())
            except (OSError, ValueError) as exc:
                raise StoreError(f"{ident}: unreadable ({exc}); use another --out") from None
            if theirs.get("fingerprint") != mine["fingerprint"]:
                raise StoreError(
                    f"{self.out} holds the runs of another campaign ({theirs.get('name')!r}, "
                    f"fingerprint {theirs.get('fingerprint')}, this one {mine['fingerprint']}); "
                    "use another --out"
                )
            return
        tmp = ident.with_suffix(".tmp")
        tmp.write_text(json.dumps(mine, indent=1, default=list))
        os.replace(tmp, ident)

    def _load(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        good = data.rfind(b"\n") + 1  # a line without its newline was torn by a kill
        if good < len(data):
            with self.path.open("r+b") as f:
                f.truncate(good)
        for line in data[:good].splitlines():
            if not line.strip():
                continue
            rec = json.loads(line)
            self.records[int(rec["run"])] = rec

    def done(self) -> set[int]:
        return set(self.records)

    def append(self, record: dict[str, Any]) -> None:
        self._file.write(json.dumps(record, allow_nan=False) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())
        self.records[int(record["run"])] = record

    def first(self, runs: int) -> list[dict[str, Any]]:
        """The finished runs among ``0 .. runs-1``, by index."""
        return [self.records[i] for i in sorted(self.records) if i < runs]

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_campaign_file(out: str | Path) -> dict[str, Any]:
    path = Path(out) / CAMPAIGN_FILE
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise StoreError(f"{path}: {exc}") from None


def read_runs(out: str | Path) -> list[dict[str, Any]]:
    path = Path(out) / RUNS_FILE
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]
