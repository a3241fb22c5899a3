"""A study's figures from its tables (matplotlib, the ``plots`` extra): the answers against speed per case with the
spread over seeds or draws, the dynamic force's one-third-octave spectra, the worst run's time history, and with
sleeper outputs the rail-seat loads against the wheel's position and, over tracks of one hanging sleeper each, the
peak forces against the gap."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .study_answers import sleeper_answer
from .track import SLEEPER_POSITION_TOLERANCE, Defect, TrackParameters, read_defects

SPREAD = ("excitation.seed", "draw")  # what a spread is taken over; the other swept values make the cases
SHOWN = (("F_max", "peak contact force"), ("P2", "P2 force"), ("F_min", "minimum contact force"))


def plot_study(out: Path) -> list[Path]:
    """The PNG figures of the study in ``out`` (those its table allows); returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    out = Path(out)
    if not (out / "results.csv").exists():
        return []
    table = pd.read_csv(out / "results.csv")
    ok = table[table["status"] == "ok"]
    if ok.empty:
        return []
    settings = json.loads((out / "study.json").read_text()) if (out / "study.json").exists() else {}
    figures = [force_vs_speed(ok, out / "force_vs_speed.png") if "speed" in ok else None]
    if (out / "spectra.csv").exists():
        figures.append(spectra(ok, pd.read_csv(out / "spectra.csv"), out / "spectra.png",
                               int(settings.get("run", {}).get("spectrum_contact", 1))))
    figures.append(worst_run(ok, out / "series", out / "worst_run.png"))
    sleepers = tuple(settings.get("sleepers", ()))
    if sleepers:
        figures.append(rail_seat_loads(ok, out / "series", settings, out / "rail_seat_loads.png"))
        figures.append(hanging_sleeper(ok, sleepers, out / "hanging_sleeper.png"))
    return [f for f in figures if f is not None]


def cases(table) -> list[tuple[str, object]]:
    """(label, rows) per case: the swept values other than speed and the spread's."""
    keys = case_keys(table)
    if not keys:
        return [("all runs", table)]
    return [(label_of(keys, np.atleast_1d(values)), rows) for values, rows in table.groupby(keys)]


def force_vs_speed(table, path: Path) -> Path | None:
    """The run's answers vs speed, per case: the median over seeds/draws, the band their min and max."""
    import matplotlib.pyplot as plt

    shown = [(name, label) for name, label in SHOWN if name in table and table[name].notna().any()]
    if "speed" not in table or table["speed"].nunique() < 2 or not shown:
        return None
    fig, axes = plt.subplots(len(shown), 1, sharex=True, figsize=(8, 3 * len(shown)), squeeze=False)
    for ax, (name, label) in zip(axes[:, 0], shown):
        for case, rows in cases(table):
            stats = rows.groupby("speed")[name].agg(["median", "min", "max"]) / 1e3
            line, = ax.plot(stats.index, stats["median"], "o-", label=case)
            if len(rows) > len(stats):
                ax.fill_between(stats.index, stats["min"], stats["max"], color=line.get_color(), alpha=0.2)
        ax.set(ylabel=f"{label} (kN)")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("answers vs speed (line: median over seeds/draws; band: min to max)")
    axes[-1, 0].set(xlabel="speed (m/s)")
    return save(fig, path)


def spectra(table, bands, path: Path, contact: int = 1) -> Path | None:
    """A contact's dynamic-force one-third-octave spectrum, the median over the runs of each speed: one panel per
    case, a swept true/false setting (the cross coupling) as the line style, the speed as the colour."""
    import matplotlib.pyplot as plt

    chosen = bands[(bands["contact"] == contact) & bands["run_id"].isin(table["run_id"])]
    if chosen.empty:
        return None
    keys = case_keys(table)
    styles = [k for k in keys if set(table[k].dropna().unique()) <= {True, False}][:1]
    panels = [k for k in keys if k not in styles]
    merged = chosen.merge(table[["run_id", *(["speed"] if "speed" in table else []), *keys]], on="run_id")
    groups = list(merged.groupby(panels)) if panels else [((), merged)]
    fig, axes = plt.subplots(1, len(groups), figsize=(6 * len(groups), 4.5), sharey=True, squeeze=False)
    speeds = sorted(merged["speed"].unique()) if "speed" in merged else [None]
    colours = plt.get_cmap("viridis")(np.linspace(0, 0.9, len(speeds)))
    for ax, (values, rows) in zip(axes[0], groups):
        for (style, styled) in (rows.groupby(styles) if styles else [((), rows)]):
            on = bool(np.atleast_1d(style)[0]) if styles else True
            for colour, speed in zip(colours, speeds):
                here = styled if speed is None else styled[styled["speed"] == speed]
                median = here.groupby("band_centre_Hz")["F_rms_N"].median()
                label = ", ".join([f"{speed:g} m/s" if speed is not None else "", f"{styles[0]} {on}" if styles else ""])
                ax.loglog(median.index, median.values / 1e3, "-" if on else "--", color=colour, lw=1.2,
                          label=label.strip(", "))
        ax.set(xlabel="one-third-octave band centre (Hz)",
               title=label_of(panels, np.atleast_1d(values)) if panels else "all runs")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set(ylabel=f"contact {contact}: F - F0, band rms (kN)")
    axes[0, -1].legend(fontsize=7, ncol=2)
    fig.suptitle(f"dynamic force spectrum of contact {contact} (median over the runs of each speed)")
    return save(fig, path)


def case_keys(table) -> list[str]:
    """The swept columns (those before the answers) other than the run id, the speed and the spread's."""
    swept = list(table.columns[: list(table.columns).index("F_max")])
    return [c for c in swept if c not in ("run_id", "speed", *SPREAD)]


def label_of(keys: list[str], values) -> str:
    """"wheelbase = 1.8 m, cross_coupling = True": each value with its SI unit (a track file by its name)."""
    return ", ".join(f"{k} = {v:g}{unit_of(k)}" if isinstance(v, float) else
                     f"{k} = {Path(v).name if k == 'track' else v}" for k, v in zip(keys, values))


def unit_of(name: str) -> str:
    """" m", " kg", ... of a swept quantity (empty: none known)."""
    from .study import EXCITATIONS, VEHICLE_QUANTITIES
    from .units import UNIT_NAMES

    dimension = VEHICLE_QUANTITIES.get(name) or next((e[name.removeprefix("excitation.")] for e in EXCITATIONS.values()
                                                      if name.removeprefix("excitation.") in e), None)
    unit = UNIT_NAMES.get(dimension) if isinstance(dimension, tuple) else None
    return f" {unit}" if unit and unit != "1" else ""


def worst_run(table, series: Path, path: Path) -> Path | None:
    """The time history of the run with the largest peak force (if its series was kept)."""
    import matplotlib.pyplot as plt
    import xarray as xr

    worst = table.loc[table["F_max"].idxmax()]
    file = series / f"{worst['run_id']}.nc"
    if not file.exists():
        return None
    with xr.open_dataset(file, engine="scipy") as data:
        t, force = data["time"].values, data["F"].values
    fig, ax = plt.subplots(figsize=(9, 4))
    for i in range(force.shape[1]):
        ax.plot(t * 1e3, force[:, i] / 1e3, lw=0.8, label=f"contact {i + 1}")
    ax.set(xlabel="t (ms)", ylabel="contact force (kN)", title=f"worst run {worst['run_id']}: peak "
                                                               f"{worst['F_max'] / 1e3:.1f} kN")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=4)
    return save(fig, path)


def rail_seat_loads(table, series: Path, settings: dict, path: Path) -> Path | None:
    """The rail-seat force Q_pad of each recorded sleeper over the static wheel load F0, against the leading wheel's
    position (x0 + v t, m), for the runs of the first case: the lowest, middle and highest speed as line styles."""
    import matplotlib.pyplot as plt
    import xarray as xr

    rows = cases(table)[0][1]
    speeds = sorted(rows["speed"].unique()) if "speed" in rows else []
    shown = rows[rows["speed"].isin({speeds[0], speeds[len(speeds) // 2], speeds[-1]})] if speeds else rows.iloc[:1]
    files = [(row, series / f"{row['run_id']}.nc") for _, row in shown.iterrows()]
    files = [(row, file) for row, file in files if file.exists()]
    if not files:
        return None
    fig, ax = plt.subplots(figsize=(9, 4.5))
    colours = plt.get_cmap("tab10").colors
    for (row, file), style in zip(files, ("-", "--", ":")):
        with xr.open_dataset(file, engine="scipy") as data:
            static = data.attrs["static_load"] + data.attrs["wheel_mass"] * data.attrs["gravity"]
            x = settings["x0"][0] + data.attrs["speed"] * data["time"].values
            for k, colour in zip(range(data.sizes["sleeper"]), colours):
                label = (f"x = {float(data['x_sleeper'][k]):.3f} m" if style == "-" else None)
                ax.plot(x, data["Q_pad"].values[:, k] / static, style, color=colour, lw=1, label=label)
        ax.plot([], [], style, color="k", lw=1, label=f"{row['speed']:g} m/s")
    positions = np.asarray(settings["sleepers"], float)
    spacing = float(np.min(np.diff(np.sort(positions)))) if positions.size > 1 else 1.0
    ax.set(xlim=(positions.min() - 2 * spacing, positions.max() + 2 * spacing), xlabel="leading wheel's position (m)",
           ylabel="rail-seat force Q_pad / F0", title=f"rail-seat loads ({cases(table)[0][0]})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    return save(fig, path)


def hanging_sleeper(table, sleepers: tuple[float, ...], path: Path) -> Path | None:
    """Over a sweep of track files with one hanging sleeper each (and an intact track: the left-most point): the
    peak contact force and the peak ballast forces of the hanging sleeper and of its two neighbours against the gap,
    one curve per speed. None unless the hanging sleeper and both neighbours are recorded sleepers."""
    import matplotlib.pyplot as plt

    if "track" not in table or table["track"].nunique() < 2:
        return None
    hanging = {track: hanging_defect(track) for track in table["track"].unique()}
    defects = {d.sleeper for d in hanging.values() if d is not None}
    spacing = min((TrackParameters.from_toml(t).d for t in hanging), default=0.0)
    columns = [sleeper_column(sleepers, x) for x in (*defects, *(x + s for x in defects for s in (-spacing, spacing)))]
    if len(defects) != 1 or None in columns:
        return None
    at, before, after = (sleeper_answer("Q_ballast", k) for k in columns)
    intact_at = -0.6  # mm: where the intact track's point is drawn
    gaps = table["track"].map(lambda t: intact_at if hanging[t] is None else 1e3 * hanging[t].gap)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 9))
    speeds = sorted(table["speed"].unique())
    colours = plt.get_cmap("viridis")(np.linspace(0, 0.9, len(speeds)))
    curves = ((axes[0], "F_max", "-"), (axes[1], at, "-"), (axes[2], before, "-"), (axes[2], after, "--"))
    for ax, column, style in curves:
        for speed, colour in zip(speeds, colours):
            here = table["speed"] == speed
            order = np.argsort(gaps[here].values)
            ax.plot(gaps[here].values[order], table.loc[here, column].values[order] / 1e3, "o" + style, color=colour,
                    ms=4, label=f"{speed:g} m/s" if column == "F_max" else None)
        ax.grid(True, alpha=0.3)
    labels = ("peak contact force", "hanging sleeper: peak ballast force", "neighbours: peak ballast force")
    for ax, label in zip(axes, labels):
        ax.set(ylabel=f"{label} (kN)")
    axes[2].plot([], [], "k-", label="the sleeper before")
    axes[2].plot([], [], "k--", label="the sleeper after")
    axes[0].legend(fontsize=8, ncol=3)
    axes[2].legend(fontsize=8)
    ticks = sorted({*gaps.unique()})
    axes[2].set_xticks(ticks, ["intact" if g == intact_at else f"{g:g}" for g in ticks])
    axes[2].set(xlabel="gap under the hanging sleeper (mm)")
    axes[0].set_title(f"a hanging sleeper at x = {next(iter(defects)):.3f} m")
    return save(fig, path)


def hanging_defect(track: str) -> Defect | None:
    """The track file's first hanging sleeper (a defect with a gap; None: none)."""
    defects = read_defects(track, TrackParameters.from_toml(track).d)
    return next((d for d in defects if d.gap is not None), None)


def sleeper_column(sleepers: tuple[float, ...], x: float) -> int | None:
    """The number k (from 1) of the recorded sleeper at x (m), as in the columns Q_pad_max_k (None: not recorded)."""
    matches = [k for k, position in enumerate(sleepers, start=1) if abs(position - x) < SLEEPER_POSITION_TOLERANCE]
    return matches[0] if matches else None


def save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
