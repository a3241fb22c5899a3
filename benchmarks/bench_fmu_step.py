"""Per-step cost of the RailTrack FMU: fast vs exact method, both runtimes, N = 1, 2, 4, memory and range, the FE peer.

    python benchmarks/bench_fmu_step.py [--steps 4000] [--python-steps 1000] [--no-long] [--instructions]
                                        [--sleepers-only]

Each step is doStep + setReal(F, x) + getReal(w), the co-simulation pattern, with the contacts 2.5 m apart
moving at 40 m/s and a 772 Hz force, dt = 25 us. Steady state only: every run first moves the contacts
for one memory length untimed (a history that still holds the static start is cheaper for the exact
method). Masters: a loop in C linked with the FMU's sources/ (benchmarks/native_step.c: the runtime's own
cost; "SSE2 loops": the same binary with RAILGREEN_SIMD=sse2, as on a CPU without AVX2), and fmpy's FMU2Slave
(Python, ctypes), beside a trivial pythonfmu FMU (fmpy's own cost). The peer
is a Newmark step of the time-domain FE model of the same track (benchmarks/fe_newmark.py, ~30 000 DOFs,
banded Cholesky). Everything is built and timed in this one run: read the ratios, absolute times drift
with the machine's load (the fast method's C-loop times are the least of three runs). Last, the fast method at
an MBS tool's communication steps (0.1 and 1 ms: 4 and 40 kernel samples a step). --no-long skips the 1 s memory
builds (a few minutes of kernel build the first time, 1.5 GB for the exact method's table). The quantity streams'
cost: N = 2 with 5 sleepers (Q_pad, Q_ballast, z_sleeper: three more streams) or 2 observers reading v, a, M (three
more), reading w only or every output (NATIVE_STEP_OUTPUTS=all), against none, C loop (and its instructions with
--instructions); --sleepers-only runs that part alone.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Callable

import pythonfmu
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fe_newmark import fe_newmark_us_per_step
from railgreen.build import build_railtrack_fmu
from railgreen.fmus.fmi.native import CFLAGS, fmi_headers
from railgreen.kernel import OBSERVER_QUANTITIES, KernelSettings
from railgreen.track import TrackParameters, default_track_path

ROOT = Path(__file__).resolve().parents[1]

DT = 2.5e-5
SPEED, SPACING, FREQUENCY = 40.0, 2.5, 772.0


def contact_inputs(n: int, t: float) -> list[float]:
    """F[1..n] (N) then x[1..n] (m) at time t: the benchmark's moving bogie-like load."""
    forces = [1e5 * (1 + 0.1 * math.sin(2 * math.pi * FREQUENCY * t))] * n
    return forces + [-1.0 + SPEED * t - SPACING * i for i in range(n)]


def fmpy_us_per_step(fmu: Path, n: int | None, warmup: int, steps: int, step: float = DT) -> float:
    """fmpy FMU2Slave loop of communication steps `step` s, timed after `warmup` steps; n = None for the trivial FMU
    (input u, output y)."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    names_in = ["u"] if n is None else [f"F[{i + 1}]" for i in range(n)] + [f"x[{i + 1}]" for i in range(n)]
    names_out = ["y"] if n is None else [f"w[{i + 1}]" for i in range(n)]
    in_refs, out_refs = [vr[name] for name in names_in], [vr[name] for name in names_out]
    inputs = (lambda t: [1.0]) if n is None else (lambda t: contact_inputs(n, t))
    slave.setReal(in_refs, inputs(0.0))
    slave.exitInitializationMode()
    for k in range(warmup + steps):
        if k == warmup:
            start = time.perf_counter()
        slave.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
        slave.setReal(in_refs, inputs((k + 1) * step))
        slave.getReal(out_refs)
    elapsed = time.perf_counter() - start
    slave.terminate()
    slave.freeInstance()
    return elapsed / steps * 1e6


def c_program(fmu: Path, tmp: Path) -> Path:
    """benchmarks/native_step.c compiled with the FMU's sources/ and its generated header (RailTrack's or
    RailContact's; once per FMU), beside its unpacked resources/."""
    folder = tmp / (fmu.stem + "_src")
    program = folder / "native_step"
    if not program.exists():
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(folder)
        sources = [str(ROOT / "benchmarks" / "native_step.c"), *map(str, sorted((folder / "sources").glob("*.c")))]
        (header,) = (folder / "sources").glob("*_config.h")
        subprocess.run(["cc", *(f for f in CFLAGS if f != "-fPIC"), f"-I{fmi_headers()}", f"-I{folder / 'sources'}",
                        f'-DRG_CONFIG_HEADER="{header.name}"', *sources, "-o", str(program), "-lm", "-lpthread"],
                       check=True)
    return program


def _loop_command(program: Path, warmup: int, steps: int, step: float = DT,
                  positions: tuple[float, ...] = ()) -> list[str]:
    """native_step's arguments; positions: each contact's x at t = 0 (m; none: 1 m and SPACING apart behind 0)."""
    return [str(program), str(program.parent / "resources"), repr(step), str(warmup), str(steps), repr(SPEED),
            repr(SPACING), repr(FREQUENCY), *map(repr, positions)]


def _loop_environment(simd: str, read_all: bool) -> dict[str, str]:
    """native_step's environment: the SIMD flavour (RAILGREEN_SIMD) and which outputs it reads (w, or all)."""
    return {**os.environ, "RAILGREEN_SIMD": simd, "NATIVE_STEP_OUTPUTS": "all" if read_all else "w"}


def c_us_per_step(fmu: Path, tmp: Path, warmup: int, steps: int, repeats: int = 1, simd: str = "",
                  step: float = DT, positions: tuple[float, ...] = (), read_all: bool = False) -> float:
    """The same loop in C, linked with the FMU's sources/ (the runtime's cost alone): the least of `repeats` runs.
    simd "sse2": the hot loops' SSE2 compilation even where the CPU has AVX2 (RAILGREEN_SIMD, rail_simd.h);
    read_all: every output read after each step (else the contacts' w)."""
    command = _loop_command(c_program(fmu, tmp), warmup, steps, step, positions)
    environment = _loop_environment(simd, read_all)
    return min(float(subprocess.run(command, check=True, capture_output=True, text=True, env=environment).stdout.split()[0])
               for _ in range(repeats))


def instructions_per_step(command: Callable[[int], list[str]], warmup: int, steps: int,
                          environment: dict[str, str] | None = None) -> float:
    """Instructions per steady step of a loop counted by valgrind's callgrind (the same count on any idle or busy
    machine of one instruction set): the difference of a run of warmup + steps and one of warmup + 1 steps.
    command(n): the loop running n timed steps after `warmup`."""
    def counted(n: int) -> int:
        log = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", *command(n)],
                             check=True, capture_output=True, text=True, env=environment).stderr
        return int(re.search(r"Collected : (\d+)", log).group(1))

    return (counted(steps + 1) - counted(1)) / steps


def c_instructions_per_step(fmu: Path, tmp: Path, warmup: int, steps: int, simd: str = "", step: float = DT,
                            positions: tuple[float, ...] = (), read_all: bool = False) -> float:
    """:func:`instructions_per_step` of the C loop (simd, step, positions, read_all as :func:`c_us_per_step`)."""
    return instructions_per_step(lambda n: _loop_command(c_program(fmu, tmp), warmup, n, step, positions), warmup,
                                 steps, _loop_environment(simd, read_all))


def fmpy_instructions_per_step(fmu: Path, n: int, warmup: int, steps: int) -> float:
    """:func:`instructions_per_step` of the fmpy loop (:func:`fmpy_us_per_step`, this script run with --fmpy-loop),
    one BLAS thread (OpenBLAS's idle threads spin, and callgrind counts their instructions too)."""
    command = (lambda k: [sys.executable, __file__, "--fmpy-loop", str(fmu), str(n), str(warmup), str(k)])
    return instructions_per_step(command, warmup, steps, {**os.environ, "OPENBLAS_NUM_THREADS": "1"})


class Bench:
    """Builds the FMUs of one configuration on demand and times them (us/step)."""

    def __init__(self, tmp: Path, steps: int, python_steps: int) -> None:
        self.tmp, self.steps, self.python_steps = tmp, steps, python_steps
        self.trivial: Path | None = None  # the trivial pythonfmu FMU (fmpy's own cost), once built

    def fmu(self, runtime: str, method: str, n: int, memory: float, span: float, sleepers: int = 0,
            observers: int = 0) -> Path:
        """The FMU of a configuration; sleepers: that many sleeper outputs where the contacts pass in the timed steps
        (from x = 3.14 m, k = 4, 5, ...); observers: that many observers reading v, a and M besides w (from midway
        between those sleepers on, x = 4 d, 5 d, ...)."""
        out = self.tmp / f"{runtime}-{method}-{n}-{memory}-{span}-{sleepers}-{observers}.fmu"
        if not out.exists():
            settings = KernelSettings(dt=DT, memory=memory, influence_range=span)
            d = TrackParameters.from_toml(default_track_path()).d
            positions = tuple((k + 0.5) * d for k in range(4, 4 + sleepers))
            build_railtrack_fmu(contacts=n, out=out, progress=False, runtime=runtime, method=method, settings=settings,
                                sleepers=positions, observers=tuple(k * d for k in range(4, 4 + observers)),
                                observer_quantities=OBSERVER_QUANTITIES if observers else ())
        return out

    def native(self, method: str, n: int, memory: float = 0.1, span: float = 6.0, simd: str = "",
               step: float = DT, sleepers: int = 0, observers: int = 0, read_all: bool = False) -> float:
        """The C loop of communication steps `step` s; the fast method's few microseconds are the least of 3 runs
        (the exact one's: one run)."""
        warmup, steps = int(round(memory / step)), max(100, int(round(self.steps * DT / step)))
        return c_us_per_step(self.fmu("native", method, n, memory, span, sleepers, observers), self.tmp, warmup,
                             steps, repeats=3 if method == "fast" else 1, simd=simd, step=step, read_all=read_all)

    def instructions(self, n: int, memory: float = 0.1, span: float = 6.0, simd: str = "", sleepers: int = 0,
                     observers: int = 0, read_all: bool = False) -> float:
        """The fast C loop's instructions per steady step (:func:`c_instructions_per_step`, 1000 steps)."""
        return c_instructions_per_step(self.fmu("native", "fast", n, memory, span, sleepers, observers), self.tmp,
                                       int(round(memory / DT)), 1000, simd=simd, read_all=read_all)

    def fmpy(self, runtime: str, method: str, n: int, memory: float = 0.1, span: float = 6.0,
             step: float = DT) -> float:
        steps = max(100, int(round((self.steps if runtime == "native" else self.python_steps) * DT / step)))
        return fmpy_us_per_step(self.fmu(runtime, method, n, memory, span), n, int(round(memory / step)), steps,
                                step)


#: the quantity streams' configurations print_quantity_streams compares: (label, sleepers, observers, read_all)
QUANTITY_CASES = (("5 sleepers, w read", 5, 0, False), ("5 sleepers, all read", 5, 0, True),
                  ("2 observers v a M, w read", 0, 2, False), ("2 observers v a M, all read", 0, 2, True))


def print_quantity_streams(bench: Bench, instructions: bool) -> None:
    """The native C loop's cost with quantity streams (the sleepers' Q_pad, Q_ballast, z_sleeper; the observers' v,
    a, M) against none, N = 2, fast method (least of 3 rounds), reading only w or every output: a stream's values are
    evaluated only when one of its outputs is read, its far field advanced every step."""
    count = shutil.which("valgrind") is not None and instructions
    base = min(bench.native("fast", 2) for _ in range(3))
    plain = bench.instructions(2) if count else None
    print(f"\nquantity streams, native C loop, N = 2, fast: none {base:.2f} us/step"
          + (f", {plain:.0f} instructions" if count else ""))
    for label, sleepers, observers, read_all in QUANTITY_CASES:
        time = min(bench.native("fast", 2, sleepers=sleepers, observers=observers, read_all=read_all)
                   for _ in range(3))
        line = f"  {label}: {time:.2f} us/step ({time / base:.2f} x)"
        if count:
            steps = bench.instructions(2, sleepers=sleepers, observers=observers, read_all=read_all)
            line += f", {steps:.0f} instructions ({steps / plain:.2f} x)"
        print(line, flush=True)


def _row(label: str, values: list[float | None], width: int = 13) -> str:
    return f"{label:<34}" + "".join(f"{'-' if v is None else f'{v:.2f}':>{width}}" for v in values)


def print_instructions(bench: Bench) -> None:
    """Instructions per steady step of the native C loop, fast method, both compilations of the hot loops."""
    if shutil.which("valgrind") is None:
        print("\n(no valgrind: instruction counts skipped)")
        return
    print("\ninstructions per step, native C loop, fast method (valgrind callgrind, 1000 steady steps):")
    for n in (1, 2, 4):
        wide, plain = (bench.instructions(n, simd=simd) for simd in ("", "sse2"))
        print(f"N = {n}: {wide:9.0f} (AVX2 loops where the CPU has them)   {plain:9.0f} (SSE2 loops)")
    python = fmpy_instructions_per_step(bench.fmu("python", "fast", 2, 0.1, 6.0), 2, int(round(0.1 / DT)), 200)
    trivial = fmpy_instructions_per_step(bench.trivial, 0, 100, 200)
    print(f"Python runtime, fmpy loop, N = 2, fast: {python:9.0f} (the trivial pythonfmu FMU, fmpy's own: {trivial:.0f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="timed steps (native)")
    parser.add_argument("--python-steps", type=int, default=1000, help="timed steps (Python runtime)")
    parser.add_argument("--no-long", action="store_true", help="skip the 1 s memory configurations")
    parser.add_argument("--instructions", action="store_true",
                        help="also count instructions per step with valgrind (machine-independent): the native C "
                             "loop's, and the Python runtime's fmpy loop for 2 contacts")
    parser.add_argument("--sleepers-only", action="store_true",
                        help="only the quantity streams' cost (5 sleepers, 2 observers reading v, a, M, vs none; "
                             "w read or every output; N = 2, native C loop)")
    parser.add_argument("--fmpy-loop", nargs=4, metavar=("FMU", "N", "WARMUP", "STEPS"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.fmpy_loop:  # one fmpy loop alone (fmpy_instructions_per_step counts it); N = 0: the trivial FMU
        fmu, n, warmup, steps = args.fmpy_loop
        fmpy_us_per_step(Path(fmu), int(n) or None, int(warmup), int(steps))
        return
    track = TrackParameters.from_toml(default_track_path())
    with tempfile.TemporaryDirectory() as folder:
        bench = Bench(Path(folder), args.steps, args.python_steps)
        if args.sleepers_only:
            print_quantity_streams(bench, args.instructions)
            return
        trivial = bench.trivial = pythonfmu.FmuBuilder.build_FMU(ROOT / "benchmarks" / "trivial_slave.py",
                                                                 dest=Path(folder))
        print(f"fmpy loop with a trivial pythonfmu FMU: {fmpy_us_per_step(trivial, None, 100, args.steps):.1f} us/step "
              "(the master's own cost)")
        fe, dofs = fe_newmark_us_per_step(track, steps=min(args.steps, 2000), dt=DT)
        print(f"FE peer: Newmark step of {dofs} DOFs (banded Cholesky, scipy): {fe:.0f} us/step\n")
        print("us per step (dt = 25 us: real time needs <= 25); memory 0.1 s, range 6 m unless said")
        print(f"{'':<34}" + "".join(f"{h:>13}" for h in ("fast", "exact", "exact/fast", "FE/fast")))
        for n in (1, 2, 4):
            for label, measure in (("native, C loop", bench.native),
                                   ("native, C loop, SSE2 loops", lambda m, k: bench.native(m, k, simd="sse2")),
                                   ("native, fmpy", lambda m, k: bench.fmpy("native", m, k)),
                                   ("Python, fmpy", lambda m, k: bench.fmpy("python", m, k))):
                fast, exact = measure("fast", n), measure("exact", n)
                print(_row(f"N = {n}, {label}", [fast, exact, exact / fast, fe / fast]))
        if args.instructions:
            print_instructions(bench)
        print("\nindependence of memory and range (native C loop, N = 2; each fast FMU timed in turn with the memory 0.1 s,"
              " range 6 m one, least of 3 rounds):")
        cases = [("range 20 m", dict(span=20.0))] + ([] if args.no_long else [("memory 1.0 s", dict(memory=1.0))])
        for label, options in cases:
            rounds = [(bench.native("fast", 2), bench.native("fast", 2, **options)) for _ in range(3)]
            base, fast = min(r[0] for r in rounds), min(r[1] for r in rounds)
            exact = bench.native("exact", 2, **options)
            line = _row(f"{label}", [fast, exact, exact / fast, fe / fast]) + f"   fast: {fast / base:.2f} x"
            if args.instructions and shutil.which("valgrind") is not None:
                line += f", instructions {bench.instructions(2, **options) / bench.instructions(2):.2f} x"
            print(line)
        python_base = bench.fmpy("python", "fast", 2)
        for label, options in cases:
            python = bench.fmpy("python", "fast", 2, **options)
            print(f"{label}, Python fmpy, fast: {python:.1f} us/step ({python / python_base:.2f} x memory 0.1 s, range 6 m)")
        print_communication_steps(bench)
        print_quantity_streams(bench, args.instructions)


def print_communication_steps(bench: Bench) -> None:
    """The fast method's cost at an MBS tool's communication steps (0.1 and 1 ms, 4 and 40 kernel samples), N = 2,
    and how much faster than real time each master then runs."""
    print("\ncommunication steps of an MBS tool, N = 2, fast: us per step (x faster than real time)")
    print(f"{'step':<10}" + "".join(f"{h:>28}" for h in ("native, C loop", "native, fmpy", "Python, fmpy")))
    for step in (DT, 4 * DT, 40 * DT):
        costs = (bench.native("fast", 2, step=step), bench.fmpy("native", "fast", 2, step=step),
                 bench.fmpy("python", "fast", 2, step=step))
        print(f"{step * 1e3:.3f} ms" + "".join(f"{f'{c:.1f} ({step * 1e6 / c:.1f} x)':>28}" for c in costs))


if __name__ == "__main__":
    main()
