"""Write the reproduction page, ``docs/reproduction.md``, from the recorded benchmark results.

For each experiment of the two source papers -- the free-energy policy gradient paper (the
via-point task, Fig. 1; the rhythmic task, Fig. 2) and the PGSD paper (the two-link arm,
§IV-A; the RC car, §IV-B; the quadruped jump, §IV-C) -- the page puts the paper's claim
beside fepg's figure, the command that measured it, the date it was measured and a verdict
computed from the numbers. The claims (a short quote or paraphrase with its section or
figure, and how the claim is read as a number), the notes on how fepg's set-up differs and
the reasons given when a claim is not reproduced are the only hand-written text: they are
the data in ``CLAIMS`` below. Every figure is parsed from the raw outputs the benchmark
scripts wrote to ``benchmarks/results/``; a line the parser expects and does not find stops
the script with the file and the line named (:class:`ResultsError`), and no page is
written, so the page never shows a stale or an empty figure.

Verdict rule (:func:`verdict`). A claim is read either as a value p or as a range [a, b]
(one end may be infinite). fepg's figure is a median m with an interval [lo, hi]: the 95%
order-statistic interval of the median (``bench_family.txt``) or the range over the
evaluation seeds (the per-seed tables of ``bench_pgsd_arm.txt`` and ``bench_pgsd_car.txt``).

- **reproduced**: p lies inside [lo, hi]; for a range, [lo, hi] lies inside [a, b];
- **close**: otherwise, if m is within ``REL_TOL`` = 25% (relative) of p, or of the end of
  [a, b] it misses (m inside [a, b] with part of the interval outside is close too);
- **differs**: otherwise; the row gives the reason.

A claim no results file measures is listed as "not recorded", with the command that would
measure it; it gets no verdict.

Run:  python benchmarks/make_reproduction.py                  (writes docs/reproduction.md)
      python benchmarks/make_reproduction.py --out FILE       (writes FILE instead)
      python benchmarks/make_reproduction.py --results DIR    (reads DIR/bench_*.txt)

Re-run it whenever a benchmark rewrites one of the results files it reads.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import re
import statistics
import sys
from collections.abc import Callable, Sequence

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
DEFAULT_OUT = ROOT / "docs" / "reproduction.md"

REL_TOL = 0.25
"""The relative tolerance of a "close" verdict."""
VERDICTS = ("reproduced", "close", "differs")
"""The verdicts :func:`verdict` gives."""
NOT_RECORDED = "not recorded"
"""The status of a claim no results file measures (it has no verdict)."""

FILES = {
    "arm": "bench_pgsd_arm.txt",
    "car": "bench_pgsd_car.txt",
    "family": "bench_family.txt",
}
"""The results files the page is made from, by the key the claims use."""


class ResultsError(RuntimeError):
    """A results file lacks a line the page needs, or records a run that cannot be used.

    Parameters
    ----------
    path : str
        The file, as shown to the user.
    message : str
        What was expected of it.
    """

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(
            f"{path}: {message}. Re-run the benchmark that writes this file (its command is "
            "in benchmarks/README.md), or teach benchmarks/make_reproduction.py its format."
        )


# == the verdict ===========================================================================
@dataclasses.dataclass(frozen=True)
class Reading:
    """The paper's claim as numbers: a value (``low == high``) or a range.

    Attributes
    ----------
    low, high : float
        The value, or the ends of the range (``-inf`` / ``inf`` for an open end).
    """

    low: float
    high: float

    @property
    def is_value(self) -> bool:
        """Whether the claim is one value rather than a range."""
        return self.low == self.high

    def describe(self, fmt: Callable[[float], str]) -> str:
        """The claim as text, ``"= 1"``, ``"≥ 90%"``, ``"≤ 1.0e-02"`` or ``"1 to 2"``.

        Parameters
        ----------
        fmt : callable
            Formats one number.

        Returns
        -------
        str
        """
        if self.is_value:
            return f"= {fmt(self.low)}"
        if math.isinf(self.high):
            return f"≥ {fmt(self.low)}"
        if math.isinf(self.low):
            return f"≤ {fmt(self.high)}"
        return f"{fmt(self.low)} to {fmt(self.high)}"


def value(p: float) -> Reading:
    """A claim read as one value p.

    Parameters
    ----------
    p : float

    Returns
    -------
    Reading
    """
    return Reading(float(p), float(p))


def at_least(a: float) -> Reading:
    """A claim read as the range [a, ∞).

    Parameters
    ----------
    a : float

    Returns
    -------
    Reading
    """
    return Reading(float(a), math.inf)


def at_most(b: float) -> Reading:
    """A claim read as the range (−∞, b].

    Parameters
    ----------
    b : float

    Returns
    -------
    Reading
    """
    return Reading(-math.inf, float(b))


def between(a: float, b: float) -> Reading:
    """A claim read as the range [a, b].

    Parameters
    ----------
    a, b : float
        The ends, a < b.

    Returns
    -------
    Reading
    """
    if not a < b:
        raise ValueError(f"a range needs a < b, got {a!r}, {b!r}")
    return Reading(float(a), float(b))


def verdict(
    reading: Reading, median: float, low: float, high: float, rel_tol: float = REL_TOL
) -> str:
    """The verdict on a claim given fepg's median and interval (the module's rule).

    Parameters
    ----------
    reading : Reading
        The paper's claim: a value p or a range [a, b].
    median : float
        fepg's figure, m.
    low, high : float
        Its interval, [lo, hi] (lo ≤ m ≤ hi).
    rel_tol : float
        The relative tolerance of "close".

    Returns
    -------
    str
        ``"reproduced"`` if p ∈ [lo, hi] (a value) or [lo, hi] ⊆ [a, b] (a range);
        else ``"close"`` if |m − p| ≤ rel_tol |p|, or, for a range, m's distance to the
        end it misses is ≤ rel_tol times that end's magnitude (0 when m is inside);
        else ``"differs"``. A NaN figure differs.
    """
    if any(math.isnan(x) for x in (median, low, high)):
        return "differs"
    if not low <= median <= high:
        raise ValueError(f"the interval [{low}, {high}] does not hold the median {median}")
    if reading.is_value:
        p = reading.low
        if low <= p <= high:
            return "reproduced"
        gap, ref = abs(median - p), abs(p)
    else:
        if reading.low <= low and high <= reading.high:
            return "reproduced"
        if median < reading.low:
            gap, ref = reading.low - median, abs(reading.low)
        elif median > reading.high:
            gap, ref = median - reading.high, abs(reading.high)
        else:  # the median satisfies the claim, part of the interval does not
            gap, ref = 0.0, 0.0
    return "close" if gap <= rel_tol * ref else "differs"


# == reading the results files =============================================================
class ResultFile:
    """The lines of one results file, with searches that fail naming the file.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    shown : str
        How error messages and the page name it.
    """

    def __init__(self, path: pathlib.Path, shown: str) -> None:
        self.path, self.name = path, shown
        try:
            self.lines = path.read_text(encoding="utf-8").splitlines()
        except FileNotFoundError:
            raise ResultsError(shown, "the file does not exist") from None

    def search(self, pattern: str, expected: str, start: int = 0) -> tuple[int, re.Match]:
        """The first line from ``start`` on that matches ``pattern``.

        Parameters
        ----------
        pattern : str
            A regular expression (``re.search``).
        expected : str
            The line, described for the error message.
        start : int
            The index of the first line searched.

        Returns
        -------
        index : int
        match : re.Match

        Raises
        ------
        ResultsError
            If no line matches.
        """
        rx = re.compile(pattern)
        for i in range(start, len(self.lines)):
            m = rx.search(self.lines[i])
            if m:
                return i, m
        where = f" after line {start}" if start else ""
        raise ResultsError(self.name, f"expected a line {expected}{where}, found none")

    def find(self, pattern: str, start: int = 0) -> re.Match | None:
        """The first match of ``pattern`` from ``start`` on, or None (an optional line).

        Parameters
        ----------
        pattern : str
        start : int

        Returns
        -------
        re.Match or None
        """
        rx = re.compile(pattern)
        return next((m for line in self.lines[start:] if (m := rx.search(line))), None)

    def date(self) -> str:
        """The date and time the run was measured, as recorded (ISO 8601).

        Returns
        -------
        str
        """
        _, m = self.search(
            r"^date[\s:]+(\d{4}-\d\d-\d\dT\d\d:\d\d(?::\d\d)?(?:[+-]\d\d:\d\d|Z)?)",
            "'date YYYY-MM-DDThh:mm:ss…' (when the run was measured)",
        )
        return m[1]

    def fingerprint(self) -> str:
        """The fingerprint of the fepg sources the run measured, as recorded.

        Returns
        -------
        str
        """
        _, m = self.search(r"fepg sources? ([0-9a-f]{12})\b", "'fepg source(s) <12 hex digits>'")
        return m[1]


def _number(text: str, file: ResultFile, what: str) -> float:
    """A printed number: ``97.8%`` → 0.978, ``≥2000`` → 2000, ``inf``, ``1.5e+05``."""
    t = text.strip().lstrip("≥")
    try:
        return float(t[:-1]) / 100 if t.endswith("%") else float(t)
    except ValueError:
        raise ResultsError(file.name, f"expected a number for {what}, found {text!r}") from None


def _per_seed_table(
    file: ResultFile, header: str, columns: str, n_seeds: int, end: str
) -> dict[str, list[float]]:
    """A whitespace-aligned per-seed table: column name -> the values of the seeds, in order.

    ``header`` finds the header line, ``columns`` matches each column name in it (the whole
    line must be made of them), and the table ends at the line whose first word is ``end``.
    """
    i, _ = file.search(header, f"matching {header!r} (the header of the per-seed table)")
    names = re.findall(columns, file.lines[i])
    if re.sub(columns, "", file.lines[i]).strip():
        raise ResultsError(
            file.name,
            f"line {i + 1} has columns the page does not know: {file.lines[i].strip()!r}",
        )
    table: dict[str, list[float]] = {name: [] for name in names}
    rows = 0
    for line in file.lines[i + 1 :]:
        words = line.split()
        if not words or words[0] == end:
            break
        if len(words) != len(names):
            raise ResultsError(
                file.name, f"expected {len(names)} columns in the per-seed row {line.strip()!r}"
            )
        for name, word in zip(names, words, strict=True):
            table[name].append(_number(word, file, f"column {name!r}"))
        rows += 1
    if rows != n_seeds:
        raise ResultsError(
            file.name,
            f"expected {n_seeds} per-seed rows (one per evaluation seed) under line {i + 1}, "
            f"found {rows}",
        )
    return table


def _plot_flag(file: ResultFile, pattern: str) -> str:
    """`` --plot DIR`` if the file records that plots were written to DIR, else ``""``."""
    m = file.find(pattern)
    return f" --plot {m[1]}" if m else ""


def _full_run(file: ResultFile, mode: str) -> None:
    """Refuse a ``--quick`` smoke run: its figures are not the benchmark's."""
    if mode != "full":
        raise ResultsError(
            file.name,
            "records a --quick smoke run; the page needs a full run (without --quick)",
        )


def parse_pgsd_arm(file: ResultFile) -> dict:
    """The figures of ``bench_pgsd_arm.py``'s output.

    Parameters
    ----------
    file : ResultFile

    Returns
    -------
    dict
        ``per_seed`` (column -> values over the seeds), ``late`` (the last step),
        ``n_seeds``, ``command``, ``date``, ``fingerprint``.
    """
    _, m = file.search(
        r"^date .*, jobs (\d+), (full|--quick): (\d+) evaluation seeds .*, (\d+) steps "
        r"\((\d+) lap\(s\) of (\d+)\), H = (\d+), start (\S+)$",
        "'date …, jobs N, full: K evaluation seeds …, N steps (L lap(s) of M), H = h, "
        "start S' (the run's set-up)",
    )
    _full_run(file, m[2])
    n_seeds, late = int(m[3]), int(m[4])
    columns = (
        r"PGSD frozen|TG frozen|RF\(resets\)/PGSD|RF\(none\)/PGSD|PGSD/TG|PGSD/LQR|"
        r"PGSD@\d+|TG@\d+|LQR@\d+|seed"
    )
    per_seed = _per_seed_table(file, r"^\s+seed\s+PGSD@\d+", columns, n_seeds, "min")
    for name in (f"PGSD@{late}", "PGSD/TG", "PGSD/LQR", "RF(resets)/PGSD", "RF(none)/PGSD"):
        if name not in per_seed:
            raise ResultsError(file.name, f"expected a column {name!r} in the per-seed table")
    command = f"python benchmarks/bench_pgsd_arm.py --jobs {m[1]} --start {m[8]}" + _plot_flag(
        file, r"^plots written to (\S+)$"
    )
    return {"per_seed": per_seed, "late": late, "n_seeds": n_seeds, "start": m[8],
            "command": command, "date": file.date(), "fingerprint": file.fingerprint()}  # fmt: skip


def parse_pgsd_car(file: ResultFile) -> dict:
    """The figures of ``bench_pgsd_car.py``'s output.

    Parameters
    ----------
    file : ResultFile

    Returns
    -------
    dict
        ``per_seed`` (column -> values over the seeds), ``laps``, ``lap_steps``,
        ``n_seeds``, ``command``, ``date``, ``fingerprint``.
    """
    _, m = file.search(
        r"^date .*, jobs (\d+), (full|--quick): (\d+) evaluation seeds .*, (\d+) steps "
        r"\((\d+) laps of (\d+)\), H = (\d+)",
        "'date …, jobs N, full: K evaluation seeds …, N steps (L laps of M), H = h, …' "
        "(the run's set-up)",
    )
    _full_run(file, m[2])
    n_seeds, laps, lap_steps = int(m[3]), int(m[5]), int(m[6])
    columns = r"PGSD L\d+|TG L\d+|LQR\(ref\)|iLQR|seed"
    per_seed = _per_seed_table(file, r"^\s+seed\s+PGSD L1\b", columns, n_seeds, "min")
    if laps < 3 or "PGSD L3" not in per_seed:
        raise ResultsError(file.name, "expected a column 'PGSD L3' (the third lap) in the table")
    command = (
        "python benchmarks/bench_pgsd_car.py --jobs "
        + m[1]
        + _plot_flag(file, r"^plots written to (\S+)$")
    )
    return {"per_seed": per_seed, "laps": laps, "lap_steps": lap_steps, "n_seeds": n_seeds,
            "command": command, "date": file.date(), "fingerprint": file.fingerprint()}  # fmt: skip


_INTERVAL = re.compile(r"^(≥?\S+) \[(≥?\S+), (≥?\S+)\]$")

FAMILY_COLUMNS = {
    # the current format: targets against the exact optimum m*
    "gap": {
        "final": "final gap to J*: median [CI]",
        "to_target": "to 1%: reached and kept, median [CI]",
        "not_reached": "not reached (kept)",
    },
    # the format before the exact optimum: targets relative to m(θ₀)
    "relative": {
        "final": "final metric / initial: median [CI]",
        "to_target": "to 99%: median [CI]",
        "not_reached": "not reached",
    },
}
"""The columns of ``bench_family.txt``'s regime tables the page reads, by format."""


def _markdown_table(file: ResultFile, heading: str, expected: str) -> tuple[list[str], dict]:
    """The table under a heading: its header cells and (task, method) -> {column: cell}."""
    h, _ = file.search(heading, expected)
    t, _ = file.search(r"^\| task \| method \|", f"'| task | method | …' under {expected}", h)
    if any(line.startswith("## ") for line in file.lines[h + 1 : t]):
        raise ResultsError(file.name, f"expected a table '| task | method | …' under {expected}")
    header = [c.strip() for c in file.lines[t].strip().strip("|").split("|")]
    rows: dict = {}
    for line in file.lines[t + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != len(header):
            raise ResultsError(file.name, f"expected {len(header)} cells in the row {line!r}")
        rows[cells[0], cells[1]] = dict(zip(header, cells, strict=True))
    return header, rows


def parse_family(file: ResultFile) -> dict:
    """The figures of ``bench_family.py``'s output (its current format or the older one).

    Parameters
    ----------
    file : ResultFile

    Returns
    -------
    dict
        ``tables`` (regime -> (task, method) -> {column: cell}), ``format`` (``"gap"``:
        targets against the exact optimum; ``"relative"``: against m(θ₀)), ``coverage``,
        ``command``, ``date``, ``fingerprint``.
    """
    _, m = file.search(r"^# bench_family( --quick)?\b", "'# bench_family…' (the title)")
    if m[1]:
        _full_run(file, "--quick")
    _, m = file.search(
        r"^date .*?(--jobs \d+|--scheduler \S+?);", "'date …; …, --jobs N; …' (the run's set-up)"
    )
    where = m[1]
    tables, formats = {}, set()
    for regime in ("a", "b"):
        header, rows = _markdown_table(
            file, rf"^## Regime \({regime}\)", f"'## Regime ({regime}) …' (its table's heading)"
        )
        found = [f for f, cols in FAMILY_COLUMNS.items() if set(cols.values()) <= set(header)]
        if not found:
            raise ResultsError(
                file.name,
                f"expected the columns {list(FAMILY_COLUMNS['gap'].values())} (or the older "
                f"{list(FAMILY_COLUMNS['relative'].values())}) in regime ({regime})'s table",
            )
        formats.add(found[0])
        tables[regime] = rows
    if len(formats) != 1:
        raise ResultsError(file.name, "expected the two regimes' tables in the same format")
    _, c = file.search(r"^## Regime \(a\).*coverage ([\d.]+%)", "'## Regime (a) … coverage N%'")
    command = f"python benchmarks/bench_family.py {where}" + _plot_flag(
        file, r"^plot: (\S+)/family_[\w-]+\.png$"
    )
    return {"tables": tables, "format": formats.pop(), "coverage": c[1], "command": command,
            "date": file.date(), "fingerprint": file.fingerprint()}  # fmt: skip


PARSERS: dict[str, Callable[[ResultFile], dict]] = {
    "arm": parse_pgsd_arm,
    "car": parse_pgsd_car,
    "family": parse_family,
}


# == fepg's figures ========================================================================
@dataclasses.dataclass(frozen=True)
class Figure:
    """fepg's figure for one claim: a median, its interval and what they are.

    Attributes
    ----------
    median, low, high : float
        The median and its interval.
    what : str
        The quantity.
    interval : str
        What the interval is.
    extra : str
        Further figures of the same runs (text), or ``""``.
    """

    median: float
    low: float
    high: float
    what: str
    interval: str
    extra: str = ""


def _spread(values: Sequence[float]) -> tuple[float, float, float]:
    """Median, min and max."""
    return statistics.median(values), min(values), max(values)


def per_seed(column: str, what: str) -> Callable[[dict, ResultFile], Figure]:
    """A measure: one column of a per-seed table as median [min, max] over the seeds.

    Parameters
    ----------
    column : str
        The column's name; ``{late}`` is replaced by the run's last step.
    what : str
        The quantity, for the page.

    Returns
    -------
    callable
        ``(parsed, file) -> Figure``.
    """

    def measure(parsed: dict, file: ResultFile) -> Figure:
        name = column.format(late=parsed.get("late"))
        if name not in parsed["per_seed"]:
            raise ResultsError(file.name, f"expected a column {name!r} in the per-seed table")
        values = parsed["per_seed"][name]
        interval = f"median [min, max] over {parsed['n_seeds']} seeds"
        if any(math.isnan(x) for x in values):  # a diverged run: no figure, the claim differs
            nan = math.nan
            return Figure(nan, nan, nan, what, interval, "NaN on a seed (a diverged run)")
        med, lo, hi = _spread(values)
        return Figure(med, lo, hi, what, interval)

    return measure


def family(regime: str, task: str, method: str) -> Callable[[dict, ResultFile], Figure]:
    """A measure: the final gap of one method on one task of ``bench_family.txt``.

    Parameters
    ----------
    regime : str
        ``"a"`` or ``"b"``.
    task, method : str
        The row's labels, as in the file (``"via point"``, ``"free energy"``).

    Returns
    -------
    callable
        ``(parsed, file) -> Figure``: the final gap (the current format: (m_final − m*) /
        (m₀ − m*), m* the metric at the task's exact optimum; the older one: m_final / m₀),
        with the experience to the 1% target in ``extra``.
    """

    def measure(parsed: dict, file: ResultFile) -> Figure:
        row = parsed["tables"][regime].get((task, method))
        if row is None:
            raise ResultsError(
                file.name, f"expected a row '| {task} | {method} | …' in regime ({regime})'s table"
            )
        cols = FAMILY_COLUMNS[parsed["format"]]
        cells = {}
        for key in ("final", "to_target"):
            m = _INTERVAL.match(row[cols[key]])
            if not m:
                raise ResultsError(
                    file.name,
                    f"expected 'median [low, high]' in column {cols[key]!r} of the row "
                    f"'{task} | {method}', found {row[cols[key]]!r}",
                )
            cells[key] = m
        final = [_number(x, file, cols["final"]) for x in cells["final"].groups()]
        unit = "rollouts" if "rollouts" in row.get("per s", "rollouts") else "steps"
        counted = re.match(r"^(\d+)/(\d+)\b", row[cols["not_reached"]])
        if not counted:
            raise ResultsError(
                file.name,
                f"expected 'k/n' in column {cols['not_reached']!r} of the row "
                f"'{task} | {method}', found {row[cols['not_reached']]!r}",
            )
        reached, n = counted[0], counted[2]
        if parsed["format"] == "gap":
            what = "final gap to the optimum, (m − m*) / (m₀ − m*)"
            target = "to 1% of the gap, reached and kept"
        else:
            what = "final metric / its value at θ₀ (this file predates the gap to the optimum)"
            target = "to 1% of the initial metric"
        extra = (f"{cells['to_target'].group(0)} {unit} {target} (not reached on "
                 f"{reached})")  # fmt: skip
        interval = (
            f"median [95% CI, order statistics, coverage {parsed['coverage']}] over {n} seeds"
        )
        return Figure(final[0], final[1], final[2], what, interval, extra)

    return measure


# == the claims: the only hand-written text of the page =====================================
def pct(x: float) -> str:
    """``0.991`` → ``"99.1%"``.

    Parameters
    ----------
    x : float

    Returns
    -------
    str
    """
    return f"{x:.1%}"


def ratio(x: float) -> str:
    """3 significant digits, trailing zeros kept (``0.660``, ``14.4``); no decimals from 100.

    Parameters
    ----------
    x : float

    Returns
    -------
    str
    """
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:#.3g}"


def sci(x: float) -> str:
    """``0.002`` → ``"2.0e-03"``.

    Parameters
    ----------
    x : float

    Returns
    -------
    str
    """
    return f"{x:.1e}"


@dataclasses.dataclass(frozen=True)
class SetUp:
    """How one of fepg's set-ups differs from the paper's.

    Attributes
    ----------
    title : str
        The set-up's name on the page.
    label : str
        The difference in a few words, for the table.
    text : str
        The difference in full, for the notes.
    """

    title: str
    label: str
    text: str


SETUPS: dict[str, SetUp] = {
    "arm": SetUp(
        "Two-link arm (PGSD paper §IV-A)",
        "simulated arm, fepg's own trajectory, noise and PD gains",
        "A simulated two-link arm (two 1 kg, 1 m rods in the vertical plane, torque noise, "
        "dt = 0.008 s) whose end effector follows an ellipse converted to joint space, "
        "500-step laps, from a plain PD start (kp = 40, kd = 8, no feedforward): the paper "
        "gives neither its trajectory nor its noise level nor its gains. The 14 parameters "
        "are the paper's features with a constant in place of its periodic term "
        "sin(2πt/t_total) (with gravity the feedforward torque has a mean a sine cannot "
        "fit). The true gradient uses exact closed-loop CasADi Jacobians, TV-LQR the exact "
        "linearisation about the 4-lap reference; REINFORCE perturbs the parameters, K = 8 "
        "episodes of 50 steps per update, restarted from the ongoing trajectory's current "
        "state (with resets) or as consecutive pieces of it (without). 10 evaluation seeds "
        "(the paper averages 20 runs), step sizes tuned on 3 other seeds.",
    ),
    "car": SetUp(
        "RC car (PGSD paper §IV-B)",
        "simulated car (bicycle model), not the paper's real RC car",
        "Simulated, not the paper's Tamiya TRF415 on a motion-capture track: a dynamic "
        "bicycle with linear tyres (1.5 kg, dt = 0.02 s as the paper's 50 Hz, noise on the "
        "accelerations) on an irregular figure eight at 2 m/s and 1.5 m/s, in the paper's "
        "error state; 16 free parameters of 12 features, H = 25, costs on the deviations, "
        "on controls out of range and on control changes, as the paper's. A lap takes "
        "8.9 s, so three laps are 27 s where the paper's take about 20 s. 10 evaluation "
        "seeds, as the paper's 10 runs.",
    ),
    "jump": SetUp(
        "Quadruped jump (PGSD paper §IV-C)",
        "a toy jump model, not the LittleDog quadruped",
        "fepg's jump is a toy, not the LittleDog robot: a rigid body pivoting about the "
        "hind feet, whose peak pitch after the push decides the outcome (fell short, "
        "success, flipped over), learned with the paper's H = 1 sign rule (θ ← θ − αφ(s) "
        "if it fell short, θ unchanged on success, θ + αφ(s) if it flipped). Its failure "
        "counts are not comparable with the robot's, and no results file records them.",
    ),
    "via point": SetUp(
        "Via point (free-energy paper §VII, Fig. 1)",
        "cost weights rescaled (10⁴ and 10⁻⁷ for the paper's 1 and 1)",
        "The paper's task (a point attractor 0 → 1 passes p* = 0.2 at time index 30, here "
        "t* = 0.3 s at dt = 0.01 s) with the cost's weights rescaled: L = 10⁴ (y(t*) − p*)² "
        "+ 10⁻⁷ · ½θᵀθ·Δt summed, where the paper prints weights 1 and 1 (reaching 0.2 at "
        "0.3 s needs θ of order 10³, so ½θᵀθ would dominate). A 1 s movement, 10 kernels, "
        "K = 10 rollouts per update, a budget of 1000 rollouts; the exploration and the "
        "step are tuned on 3 seeds, then evaluated on 10 others.",
    ),
    "rhythmic": SetUp(
        "Rhythmic movement (free-energy paper §VII-A, Fig. 2)",
        "20 kernels: the attainable error is not zero",
        "The paper's task (a limit cycle learns y = cos ωt, L = ∫ (y − cos ωt)² dt) over 2 "
        "periods of 1 Hz with 20 von Mises kernels, which cannot fit the sinusoid exactly, "
        "so the attainable error is not zero. K = 10 rollouts per update, a budget of 2000 "
        "rollouts; the metric is the rms error over the last period; the exploration and "
        "the step are tuned on 3 seeds, then evaluated on 10 others.",
    ),
    "tests": SetUp(
        "Measured by the tests only",
        "closed-form test problems; not in a results file",
        "These are measured by the test suite against closed forms (a linear SDE with a "
        "quadratic cost, exact values or Monte Carlo within stated tolerances): the tests "
        "assert them and print the fitted slopes with -s, and no results file records "
        "them. bench_sde.txt times simulate and records no orders. The paper's O(dt²) "
        "holds at a fixed number of steps N; at a fixed horizon T = N dt the same "
        "control-cost term is −γRθT dt, of order O(dt).",
    ),
}
"""fepg's set-ups, by the key the claims use."""


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of a paper and how fepg's recorded results answer it.

    Attributes
    ----------
    paper : str
        The paper, section and figure.
    experiment : str
        The experiment, briefly.
    claim : str
        The paper's claim: a short quote or paraphrase.
    quantity : str
        The quantity the claim is read as (its numbers are ``reading``).
    reading : Reading or None
        The claim as numbers; None for a claim no results file measures.
    basis : str
        Where the reading comes from ("our reading: the paper prints no figure" ...).
    source : str or None
        The key of the results file (:data:`FILES`); None when not recorded.
    measure : callable or None
        ``(parsed, file) -> Figure``.
    fmt : callable
        Formats the numbers of the claim and the figure.
    setup : str
        The key of fepg's set-up (:data:`SETUPS`).
    note : str
        What this row adds to its set-up (a method's details), or ``""``.
    reason : str
        Why the claim is not reproduced, shown when the verdict is not "reproduced".
    run : str
        For a claim not recorded: the command that measures it.
    """

    paper: str
    experiment: str
    claim: str
    quantity: str
    reading: Reading | None
    basis: str
    source: str | None
    measure: Callable[[dict, ResultFile], Figure] | None
    fmt: Callable[[float], str]
    setup: str
    note: str = ""
    reason: str = ""
    run: str = ""


_NO_FIGURE = "our reading: the paper prints no figure"
_REGIME_A = (
    "Regime (a): the gradient from its own K noisy rollouts and a fixed decaying step "
    "α / (1 + 0.1 i), no noiseless evaluation."
)
_REGIME_B = (
    "Regime (b): the paper's update θ ← θ − γ ∂ξ/∂θ (eq. 19) leaves γ to a line search; "
    "fepg's is a parabolic line search whose noiseless cost evaluations are counted as "
    "rollouts."
)
_FLOOR = (
    "20 kernels cannot fit the sinusoid exactly, so the rms error has a floor above zero. "
    "A results file in the current format measures the final gap to that floor (the "
    "metric m* at the task's exact optimum); the older format measured the final metric "
    "against its value at θ₀, and on this task the floor itself is near 1% of that."
)

CLAIMS: tuple[Claim, ...] = (
    Claim(
        paper="PGSD paper §IV-A, Figs. 2–4",
        experiment="Two-link arm: PGSD against the initial PD controller",
        claim="Learning from an initial PD controller, PGSD converges fast to a low-cost "
        "policy; Figs. 2–3 show its trajectory after 2000 time steps (4 times through the "
        "trajectory) beside the PD controller's.",
        quantity="reduction of the mean step cost vs PD over the last 250 of 2000 steps",
        reading=at_least(0.9),
        basis=f"{_NO_FIGURE}; 'low-cost' read as ≥ 90% below PD on every seed",
        source="arm",
        measure=per_seed(
            "PGSD@{late}",
            "PGSD's reduction of the step cost vs PD (same noise), last 250 of the 2000 steps",
        ),
        fmt=pct,
        setup="arm",
        reason="PGSD's reduction vs PD is below 90% on some seeds.",
    ),
    Claim(
        paper="PGSD paper §IV-A, Fig. 5",
        experiment="Two-link arm: PGSD against the true (model-based) policy gradient",
        claim="“The learning curve for PGSD is virtually indistinguishable from the true "
        "policy gradient learning curve.”",
        quantity="PGSD / true-gradient final-lap cost",
        reading=value(1.0),
        basis="'virtually indistinguishable' read as a ratio of 1",
        source="arm",
        measure=per_seed("PGSD/TG", "PGSD / true-gradient PG final-lap cost (same noise)"),
        fmt=ratio,
        setup="arm",
        reason="PGSD does as well as the true gradient, as the paper says, but here better "
        "than it rather than level with it. One step size serves all 14 parameters and the "
        "largest stable one is set by the stiffest direction; the exact Jacobians weigh the "
        "elbow's rows more than the shoulder's, so at a stable step the true gradient "
        "learns the shoulder's terms slowly, while the sign matrix weighs both joints alike "
        "(a reading of the fitted D of the sign-matrix validation, not a separate "
        "experiment: the benchmarks page, PGSD on the two-link arm).",
    ),
    Claim(
        paper="PGSD paper §IV-A, Fig. 5",
        experiment="Two-link arm: PGSD against TV-LQR",
        claim="“Not surprisingly, the LQR controller performs best” (non-stationary, built "
        "from the known dynamics); “using only 14 parameters, the true policy gradient and "
        "PGSD algorithm are able to obtain a controller that performs relatively close to "
        "this full LQR controller.”",
        quantity="PGSD / TV-LQR final-lap cost",
        reading=between(1.0, 2.0),
        basis="LQR best: ≥ 1; 'relatively close' read as at most 2x (our reading)",
        source="arm",
        measure=per_seed("PGSD/LQR", "PGSD / TV-LQR final-lap cost (same noise)"),
        fmt=ratio,
        setup="arm",
        reason="PGSD's final lap is outside 1–2x TV-LQR's on some seeds.",
    ),
    Claim(
        paper="PGSD paper §IV-A, Fig. 4",
        experiment="Two-link arm: PGSD against REINFORCE with resets",
        claim="“PGSD drastically outperform[s] the other methods, converging much faster "
        "to a low-cost policy”, although REINFORCE is given the advantage of resets to "
        "states observed along the trajectory.",
        quantity="REINFORCE (resets) / PGSD final-lap cost",
        reading=at_least(2.0),
        basis=f"{_NO_FIGURE}; 'drastically' read as ≥ 2x on every seed",
        source="arm",
        measure=per_seed("RF(resets)/PGSD", "REINFORCE with resets / PGSD final-lap cost"),
        fmt=ratio,
        setup="arm",
        reason="REINFORCE with resets ends within 2x of PGSD on some seeds.",
    ),
    Claim(
        paper="PGSD paper §IV-A, Fig. 4",
        experiment="Two-link arm: PGSD against REINFORCE without resets",
        claim="“The REINFORCE without resets […] does not have such an advantage, but also "
        "performs much worse.”",
        quantity="REINFORCE (no resets) / PGSD final-lap cost",
        reading=at_least(2.0),
        basis=f"{_NO_FIGURE}; 'much worse' read as ≥ 2x on every seed",
        source="arm",
        measure=per_seed("RF(none)/PGSD", "REINFORCE without resets / PGSD final-lap cost"),
        fmt=ratio,
        setup="arm",
        reason="REINFORCE without resets ends within 2x of PGSD on some seeds.",
    ),
    Claim(
        paper="PGSD paper §IV-B, Fig. 9",
        experiment="RC car: PGSD against the initial PD controller",
        claim="“PGSD is able to very quickly — within an average of 20 seconds, about 3 "
        "times around the trajectory — obtain a policy that performs far better than the "
        "initial PD controller.”",
        quantity="reduction of the tracking cost eᵀQe vs PD in lap 3",
        reading=at_least(0.3),
        basis=f"{_NO_FIGURE}; 'far better' read as ≥ 30% below PD on every seed, the "
        "benchmark's target",
        source="car",
        measure=per_seed(
            "PGSD L3",
            "PGSD's reduction of the tracking cost eᵀQe vs PD (same noise) in the third lap",
        ),
        fmt=pct,
        setup="car",
        reason="PGSD's third lap is less than 30% below PD's on some seeds.",
    ),
    Claim(
        paper="PGSD paper §IV-C",
        experiment="Quadruped front-leg jump: the H = 1 sign rule",
        claim="“After 28 failures […] the robot successfully jumped all three steps for "
        "the first time. After 59 failures, the learning process had converged on a stable "
        "controller: the robot succeeded in climbing all three steps for 13 out of the "
        "next 20 trials.”",
        quantity="failures before the first success; successes in 20 trials after learning",
        reading=None,
        basis="",
        source=None,
        measure=None,
        fmt=ratio,
        setup="jump",
        run="fepg run jump --out jump-run",
    ),
    Claim(
        paper="free-energy paper §VII, Fig. 1",
        experiment="Via point: the free-energy gradient, fixed step (regime (a))",
        claim="The point attractor learns to pass via the target p* = 0.2 at t* (time "
        "index 30); Fig. 1(b) shows the cost at every update of the policy parameters "
        "falling until it converges.",
        quantity="final gap to the attainable via error",
        reading=at_most(0.01),
        basis=f"{_NO_FIGURE}; 'converges' read as within 1% of the attainable improvement",
        source="family",
        measure=family("a", "via point", "free energy"),
        fmt=sci,
        setup="via point",
        note=_REGIME_A,
        reason="With a fixed decaying step the last percent of the gap closes slowly; the "
        "line search of regime (b) removes it.",
    ),
    Claim(
        paper="free-energy paper §IV-A eq. (19), §VII, Fig. 1",
        experiment="Via point: the free-energy gradient with a line search (regime (b))",
        claim="As above: the point attractor learns to pass via p* = 0.2 at t*; the cost "
        "converges (the update's step γ is “a positive term used for line search”).",
        quantity="final gap to the attainable via error",
        reading=at_most(0.01),
        basis=f"{_NO_FIGURE}; 'converges' read as within 1% of the attainable improvement",
        source="family",
        measure=family("b", "via point", "free energy, line search"),
        fmt=sci,
        setup="via point",
        note=_REGIME_B,
        reason="The line search's runs end above 1% of the gap on some seeds.",
    ),
    Claim(
        paper="free-energy paper §VII-A, Fig. 2",
        experiment="Rhythmic: the free-energy gradient, fixed step (regime (a))",
        claim="The limit-cycle attractor learns the sinusoid; Fig. 2(b) shows the cost "
        "at every update until convergence.",
        quantity="final gap to the attainable rms error",
        reading=at_most(0.01),
        basis=f"{_NO_FIGURE}; 'until convergence' read as within 1% of the attainable improvement",
        source="family",
        measure=family("a", "rhythmic", "free energy"),
        fmt=sci,
        setup="rhythmic",
        note=_REGIME_A,
        reason=_FLOOR,
    ),
    Claim(
        paper="free-energy paper §IV-A eq. (19), §VII-A, Fig. 2",
        experiment="Rhythmic: the free-energy gradient with a line search (regime (b))",
        claim="As above: the limit cycle learns the sinusoid; the cost converges.",
        quantity="final gap to the attainable rms error",
        reading=at_most(0.01),
        basis=f"{_NO_FIGURE}; 'until convergence' read as within 1% of the attainable improvement",
        source="family",
        measure=family("b", "rhythmic", "free energy, line search"),
        fmt=sci,
        setup="rhythmic",
        note=_REGIME_B,
        reason=_FLOOR,
    ),
    Claim(
        paper="free-energy paper §IV-A, eq. (22)",
        experiment="The update rule as dt → 0",
        claim="Written per dt, the update has terms of order O(dt²) that vanish as "
        "dt → 0; with a control cost ½θᵀRθ the term is −γRθN dt².",
        quantity="the error of the discretised gradient against dt",
        reading=None,
        basis="",
        source=None,
        measure=None,
        fmt=ratio,
        setup="tests",
        run='pytest -s tests/test_gradients_closed_form.py -k "first_order or dt_squared"',
    ),
    Claim(
        paper="free-energy paper §II, eqs. (4)–(5)",
        experiment="Risk seeking against risk averse",
        claim="For ρ → 0 the free energy is E[L] − (ρ/2) Var[L] + O(ρ²) (risk seeking); the "
        "risk-sensitive objective (5) gives E[L] + (ρ/2) Var[L] (risk averse).",
        quantity="the free energy and its gradient against their closed forms",
        reading=None,
        basis="",
        source=None,
        measure=None,
        fmt=ratio,
        setup="tests",
        run='pytest -s tests/test_gradients_closed_form.py -k "free_energy_matches or small_rho"',
    ),
    Claim(
        paper="neither paper: the schemes the experiments are simulated with",
        experiment="Strong and weak orders of the SDE schemes",
        claim="Euler–Maruyama has strong order 0.5 (1 with additive noise) and weak order "
        "1; Milstein and SRI2 have strong order 1 (standard theory).",
        quantity="log-log slopes of the error against the step size",
        reading=None,
        basis="",
        source=None,
        measure=None,
        fmt=ratio,
        setup="tests",
        run="pytest -s tests/test_convergence.py",
    ),
)
"""Every row of the page, in order."""


# == the page ===============================================================================
@dataclasses.dataclass(frozen=True)
class Row:
    """One row of the page: a claim with fepg's figure, command, date and verdict.

    Attributes
    ----------
    number : int
    claim : Claim
    figure : Figure or None
        None for a claim not recorded.
    command : str
    measured : str
        The date of the run, or ``"—"``.
    verdict : str
        One of :data:`VERDICTS`, or :data:`NOT_RECORDED`.
    source : str
        The results file, as shown, or ``""``.
    """

    number: int
    claim: Claim
    figure: Figure | None
    command: str
    measured: str
    verdict: str
    source: str


def _shown(path: pathlib.Path) -> str:
    """A path relative to the repository when it is inside it."""
    try:
        return path.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return path.as_posix()


def _check_command(command: str, number: int) -> None:
    """Every file a command names must exist in the repository."""
    for token in re.findall(r"[\w./-]+\.py\b", command):
        if not (ROOT / token).is_file():
            raise ValueError(f"row {number}'s command names {token}, which does not exist")


def collect(results: pathlib.Path = RESULTS, claims: Sequence[Claim] = CLAIMS) -> tuple:
    """Parse the results files and evaluate every claim.

    Parameters
    ----------
    results : pathlib.Path
        The folder of the results files (:data:`FILES`).
    claims : sequence of Claim

    Returns
    -------
    rows : list of Row
    sources : dict
        File key -> (shown path, parsed figures).

    Raises
    ------
    ResultsError
        If a results file lacks a line the page needs.
    """
    sources: dict = {}
    for key in sorted({c.source for c in claims if c.source is not None}):
        file = ResultFile(results / FILES[key], _shown(results / FILES[key]))
        sources[key] = (file, PARSERS[key](file))
    rows = []
    for number, claim in enumerate(claims, 1):
        if claim.source is None or claim.measure is None or claim.reading is None:
            _check_command(claim.run, number)
            rows.append(Row(number, claim, None, claim.run, "—", NOT_RECORDED, ""))
            continue
        file, parsed = sources[claim.source]
        figure = claim.measure(parsed, file)
        _check_command(parsed["command"], number)
        rows.append(Row(
            number, claim, figure, parsed["command"], parsed["date"],
            verdict(claim.reading, figure.median, figure.low, figure.high), file.name,
        ))  # fmt: skip
    return rows, sources


def _cell(text: str) -> str:
    """Text for a Markdown table cell (no pipes, no line breaks)."""
    return " ".join(text.split()).replace("|", "\\|")


def figure_text(row: Row) -> str:
    """fepg's figure as the page prints it.

    Parameters
    ----------
    row : Row

    Returns
    -------
    str
    """
    if row.figure is None:
        return f"not recorded: run `{row.command}`"
    f, fmt = row.figure, row.claim.fmt
    text = f"{fmt(f.median)} [{fmt(f.low)}, {fmt(f.high)}]: {f.what}, {f.interval}"
    return text + (f"; {f.extra}" if f.extra else "")


def reading_text(claim: Claim) -> str:
    """The claim as numbers, as the page prints it.

    Parameters
    ----------
    claim : Claim

    Returns
    -------
    str
    """
    if claim.reading is None:
        return "—"
    return f"{claim.quantity} {claim.reading.describe(claim.fmt)} ({claim.basis})"


def render(rows: Sequence[Row], sources: dict) -> str:
    """The page (Markdown, MyST).

    Parameters
    ----------
    rows : sequence of Row
    sources : dict
        :func:`collect`'s.

    Returns
    -------
    str
    """
    files = ", ".join(f"`{file.name}`" for file, _ in sources.values())
    out = [
        "<!-- Generated by `python benchmarks/make_reproduction.py`: do not edit. -->",
        "",
        "# Reproduction of the papers' experiments",
        "",
        f"This page is generated by `python benchmarks/make_reproduction.py` from {files}. "
        "Every figure of fepg on it is parsed from those raw outputs of the benchmark "
        "scripts; the papers' claims, how each is read as a number, and the notes on the "
        "set-ups are the only hand-written text (data in the script). Re-run the command "
        "after a benchmark rewrites one of these files. If a file lacks a line the page "
        "needs, the command stops, names the file and the line, and writes no page.",
        "",
        "| results file | measured | fepg sources | command |",
        "|---|---|---|---|",
    ]
    for file, parsed in sources.values():
        out.append(f"| `{file.name}` | {parsed['date']} | {parsed['fingerprint']} "
                   f"| `{parsed['command']}` |")  # fmt: skip
    out += [
        "",
        "The papers are the free-energy policy gradient paper (continuous-time policy "
        "gradients by Girsanov's theorem; its two experiments, the via-point and rhythmic "
        "tasks, are reported as plots only, with no numbers in the text) and the PGSD paper "
        "(policy gradient with the signed derivative: the two-link arm, the RC car and the "
        "LittleDog jump).",
        "",
        "## The verdict rule",
        "",
        "Each claim is read as a value p or as a range [a, b] (the *read as* column; where "
        "the paper prints no figure, the reading is ours and says so). fepg's figure is a "
        "median m with an interval [lo, hi]: for the free-energy tasks the 95% "
        "order-statistic interval of the median over the evaluation seeds, for the arm and "
        "the car the range over the evaluation seeds.",
        "",
        "- **reproduced**: p lies inside [lo, hi]; for a range, all of [lo, hi] lies inside "
        "[a, b];",
        f"- **close**: otherwise, if m is within {REL_TOL:.0%} (relative) of p, or of the "
        "end of [a, b] that it misses (m inside [a, b] with part of [lo, hi] outside is "
        "close too);",
        "- **differs**: otherwise.",
        "",
        f"A claim that no results file measures is marked *{NOT_RECORDED}*, with the "
        "command that measures it, and gets no verdict. Where fepg's set-up differs from "
        "the paper's, the *experiment* column says how in a few words and the notes below "
        "in full; where the verdict is not *reproduced*, they say why.",
        "",
        "## Claims and figures",
        "",
        "| # | experiment | the paper's claim | read as | fepg | verdict | command | measured |",
        "|---:|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        c = row.claim
        status = f"**{row.verdict}**" if row.verdict in VERDICTS else f"*{row.verdict}*"
        cells = [
            str(row.number), f"{c.experiment} ({c.paper}); fepg: *{SETUPS[c.setup].label}*",
            c.claim, reading_text(c), figure_text(row), status, f"`{row.command}`",
            row.measured,
        ]  # fmt: skip
        out.append("| " + " | ".join(_cell(x) for x in cells) + " |")
    out += ["", "## How fepg's set-ups differ from the papers'", ""]
    for key in dict.fromkeys(row.claim.setup for row in rows):
        using = [row for row in rows if row.claim.setup == key]
        sources_used = sorted({row.source for row in using if row.source})
        out += [f"### {SETUPS[key].title}", "", SETUPS[key].text]
        if sources_used:
            out[-1] += " From " + ", ".join(f"`{s}`" for s in sources_used) + "."
        if any(row.claim.note for row in using):
            out.append("")
        notes = dict.fromkeys(row.claim.note for row in using if row.claim.note)
        for note in notes:
            numbers = ", ".join(str(row.number) for row in using if row.claim.note == note)
            out.append(f"- Row{'s' if ',' in numbers else ''} {numbers}: {note}")
        out.append("")
    missed = [row for row in rows if row.verdict in ("close", "differs")]
    out += ["## Why not reproduced", ""]
    if not missed:
        out += ["Every recorded claim is reproduced.", ""]
    for row in missed:
        out += [f"- **{row.number}. {row.claim.experiment}** ({row.verdict}): {row.claim.reason}"]
    return "\n".join(out).rstrip("\n") + "\n"


def generate(results: pathlib.Path = RESULTS, out: pathlib.Path = DEFAULT_OUT) -> list[Row]:
    """Write the page to ``out`` (whole, or not at all) from the files in ``results``.

    Parameters
    ----------
    results : pathlib.Path
        The folder of the results files.
    out : pathlib.Path
        The page.

    Returns
    -------
    list of Row
        The rows written.

    Raises
    ------
    ResultsError
        If a results file lacks a line the page needs (nothing is written then).
    """
    rows, sources = collect(results)
    text = render(rows, sources)
    out = pathlib.Path(out)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(out)
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: write the page; exit status 1 (and no page) on a results error.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (``sys.argv[1:]`` when None).

    Returns
    -------
    int
        The exit status.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument(
        "--out", type=pathlib.Path, default=DEFAULT_OUT,
        help=f"the page to write (default {_shown(DEFAULT_OUT)})",
    )  # fmt: skip
    parser.add_argument(
        "--results", type=pathlib.Path, default=RESULTS,
        help=f"the folder of the results files (default {_shown(RESULTS)})",
    )  # fmt: skip
    args = parser.parse_args(argv)
    try:
        rows = generate(args.results, args.out)
    except ResultsError as err:
        print(f"make_reproduction: error: {err}", file=sys.stderr)
        return 1
    counts = {v: sum(r.verdict == v for r in rows) for v in (*VERDICTS, NOT_RECORDED)}
    summary = ", ".join(f"{n} {v}" for v, n in counts.items() if n)
    print(f"wrote {_shown(args.out)}: {len(rows)} claims ({summary})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
