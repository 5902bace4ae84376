"""``umsnn-mj leaderboard``: every robustness scorecard in one ranked table per plant.

Reads each ``scorecard.json`` that ``umsnn-mj robustness`` wrote (under ``runs/robustness/``
by default, or the folders given), built-in and user laws alike, and writes into a folder of
its own (``runs/leaderboard/``): ``leaderboard.md`` (per plant, laws ranked by overall score,
one column per perturbation family), ``leaderboard.csv`` (one row per plant, scorecard, law)
and ``leaderboard_<plant>.png`` (overall score per law, one bar each).

A law that appears in several scorecards of one plant (a quick and a full one, say) is listed
once per scorecard, each row naming the scorecard's folder, seeds and rollouts, since scores of
different scorecards are not of the same experiment. Ranking: overall score, then the name.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

from umsnn_mj.errors import ConfigError

MARKER = ".umsnn-leaderboard"  # the file that says a folder is a leaderboard's own


def find_scorecards(folders) -> list[Path]:
    out = []
    for f in folders:
        p = Path(f)
        if p.is_file() and p.name == "scorecard.json":
            out.append(p)
        elif p.is_dir():
            out += sorted(p.rglob("scorecard.json"))
        else:
            raise ConfigError(f"leaderboard: {p}: no such scorecard folder or scorecard.json")
    return sorted(set(out))


def collect(paths) -> list[dict]:
    rows = []
    for path in paths:
        try:
            card = json.loads(path.read_text())
            plant, laws = card["plant"], card["laws"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"leaderboard: {path} is not a robustness scorecard ({exc})") from None
        fams = list(card.get("families", {}))
        for law, s in laws.items():
            rows.append(
                {
                    "plant": plant,
                    "law": law,
                    "overall": s.get("overall"),
                    "families": {f: s.get("families", {}).get(f) for f in fams},
                    "scorecard": str(path.parent),
                    "seeds": card.get("seeds"),
                    "rollouts": card.get("rollouts"),
                    "quick": bool(card.get("quick")),
                }
            )
    return rows


def rank(rows: list[dict]) -> dict[str, list[dict]]:
    by_plant: dict[str, list[dict]] = {}
    for r in rows:
        by_plant.setdefault(r["plant"], []).append(r)
    for plant in by_plant:
        by_plant[plant].sort(
            key=lambda r: (-(r["overall"] if r["overall"] is not None else -1.0), r["law"], r["scorecard"])
        )
    return dict(sorted(by_plant.items()))


def _cell(x) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def markdown(ranked: dict[str, list[dict]]) -> str:
    lines = [
        "# Leaderboard: robustness scorecards",
        "",
        "Overall score: the mean over perturbation families of the fraction of rollouts that "
        "succeeded at the family's non-zero levels (see each scorecard's task).",
        "",
    ]
    for plant, rows in ranked.items():
        fams = list(dict.fromkeys(f for r in rows for f in r["families"]))
        lines += [
            f"## {plant}",
            "",
            "| rank | law | overall | " + " | ".join(fams) + " | seeds | rollouts | scorecard |",
            "|---|---|---|" + "---|" * (len(fams) + 3),
        ]
        for i, r in enumerate(rows, 1):
            cells = [_cell(r["families"].get(f)) for f in fams]
            lines.append(
                f"| {i} | {r['law']} | **{_cell(r['overall'])}** | "
                + " | ".join(cells)
                + f" | {r['seeds'] if r['seeds'] is not None else 'n/a'} | "
                f"{r['rollouts'] if r['rollouts'] is not None else 'n/a'} | {r['scorecard']} |"
            )
        lines.append("")
    return "\n".join(lines)


def csv_text(ranked: dict[str, list[dict]]) -> str:
    fams = list(dict.fromkeys(f for rows in ranked.values() for r in rows for f in r["families"]))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["plant", "rank", "law", "overall", *fams, "seeds", "rollouts", "quick", "scorecard"])
    for plant, rows in ranked.items():
        for i, r in enumerate(rows, 1):
            w.writerow(
                [
                    plant,
                    i,
                    r["law"],
                    r["overall"],
                    *[r["families"].get(f) for f in fams],
                    r["seeds"],
                    r["rollouts"],
                    r["quick"],
                    r["scorecard"],
                ]
            )
    return buf.getvalue()


def figure(plant: str, rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [r["law"] + (" (quick)" if r["quick"] else "") for r in rows]
    ys = [100 * (r["overall"] or 0.0) for r in rows]
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * len(rows) + 2), 3.2))
    ax.bar(range(len(rows)), ys, color="tab:blue")
    ax.set_xticks(range(len(rows)), labels, rotation=20, ha="right")
    ax.set_ylabel("overall score (% succeeded)")
    ax.set_ylim(0, 105)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(f"{plant}: leaderboard")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _own_folder(out: Path, force: bool) -> None:
    """Write only into a folder this command made (its marker file), or a new one."""
    if out.exists():
        if not out.is_dir():
            raise ConfigError(f"leaderboard --out {out}: exists and is not a folder")
        if not (out / MARKER).is_file() and any(out.iterdir()):
            raise ConfigError(f"leaderboard --out {out}: a folder the leaderboard did not make; choose another --out")
        if (out / MARKER).is_file() and not force:
            raise ConfigError(f"leaderboard --out {out}: holds an earlier leaderboard; add --force to replace it")
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("written by umsnn-mj leaderboard\n")


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def leaderboard(folders=(), *, out=None, force: bool = False) -> list[Path]:
    folders = list(folders) or ["runs/robustness"]
    paths = find_scorecards(folders)
    if not paths:
        raise ConfigError(
            f"leaderboard: no scorecard.json under {', '.join(map(str, folders))} "
            f"(umsnn-mj robustness PLANT writes one)"
        )
    ranked = rank(collect(paths))
    out = Path(out) if out else Path("runs/leaderboard")
    _own_folder(out, force)
    _write(out / "leaderboard.md", markdown(ranked) + "\n")
    _write(out / "leaderboard.csv", csv_text(ranked))
    written = [out / "leaderboard.md", out / "leaderboard.csv"]
    for plant, rows in ranked.items():
        written.append(figure(plant, rows, out / f"leaderboard_{plant}.png"))
    return written


def leaderboard_cli(folders, *, out=None, force: bool = False) -> int:
    written = leaderboard(folders, out=out, force=force)
    print((written[0]).read_text())
    for p in written:
        print(p)
    return 0
