"""GreenKernel: interpolation accuracy off the grid, symmetry, static tail, storage, cache, numpy-only runtime."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from railgreen import TrackParameters, build
from railgreen.green import Band, receptance_with_static
from railgreen.kernel import GreenKernel, KernelFileError, KernelSettings, range_taper
from railgreen.kernel_build import _discrete, build_kernel, cached_kernel
from railgreen.receptance import static_receptance

SETTINGS = KernelSettings(dt=1e-4, memory=0.1)
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def built(track: TrackParameters):
    return build_kernel(track, SETTINGS)


def test_interpolation_error_below_a_thousandth_of_the_peak(built, track: TrackParameters) -> None:
    kernel, _ = built
    rng = np.random.default_rng(7)
    d = track.d
    sources = np.concatenate([rng.uniform(-3 * d, 3 * d, 10), [d / 2, -d / 2, 0.0]])  # incl. on sleepers
    receivers = np.concatenate([rng.uniform(-3.5, 3.5, 10), [d / 2, 1.5 * d, 0.013]])  # within the 6 m range
    band = Band(SETTINGS.f_max, SETTINGS.df)
    direct = _discrete(receptance_with_static(track, receivers, sources, band.frequencies), band, SETTINGS)
    direct *= range_taper(np.abs(receivers[:, None] - sources[None, :]), SETTINGS.influence_range, SETTINGS.taper)
    lags = np.arange(SETTINGS.n_lags)[:, None, None]
    table = kernel.evaluate(receivers[None, :, None], sources[None, None, :], lags)
    peak = np.max(np.abs(direct[:-1]))
    assert np.max(np.abs(table[:-1] - direct[:-1])) < 1e-3 * peak
    assert kernel.metadata["accuracy"]["max_error_over_peak"] < 1e-3


def test_mirror_symmetry_of_the_expanded_table(built) -> None:
    kernel, _ = built
    rng = np.random.default_rng(3)
    x, xi = rng.uniform(-4, 4, 50), rng.uniform(-1, 1, 50)
    lags = rng.integers(0, kernel.n_lags, 50)
    # exact up to the stored precision (float32 SVD factors): the p = d/2 column is not bit-symmetric
    np.testing.assert_allclose(kernel.evaluate(-x, -xi, lags), kernel.evaluate(x, xi, lags), rtol=0,
                               atol=1e-6 * np.abs(kernel.support).max())


def test_periodic_in_the_sleeper_spacing(built, track: TrackParameters) -> None:
    kernel, _ = built
    x, xi, lags = np.array([0.3, -1.1]), np.array([0.1, 0.25]), np.array([5, 40])
    shifted = kernel.evaluate(x + 3 * track.d, xi + 3 * track.d, lags)
    np.testing.assert_allclose(shifted, kernel.evaluate(x, xi, lags), rtol=1e-9)


def test_nothing_beyond_the_influence_range(built) -> None:
    kernel, _ = built
    inside = kernel.evaluate(np.array([5.99]), np.array([0.0]), np.arange(kernel.n_lags))
    outside = kernel.evaluate(np.array([6.01]), np.array([0.0]), np.arange(kernel.n_lags))
    assert np.any(inside != 0) and np.all(outside == 0)
    assert 0 < kernel.metadata["peak_at_range_over_peak"] < 0.05  # what the cut leaves out, measured


def test_sum_over_lags_is_the_static_flexibility(built, track: TrackParameters) -> None:
    kernel, _ = built
    x, xi = np.array([0.0, 0.2, 1.7]), np.array([0.05, 0.349, -0.6])
    total = kernel.evaluate(x[:, None, None], xi[None, :, None], np.arange(kernel.n_lags)).sum(axis=-1)
    static = static_receptance(track, x, xi)
    np.testing.assert_allclose(total, static, rtol=0, atol=2e-4 * static.max())


def test_save_load_and_clear_errors(built, tmp_path: Path) -> None:
    kernel, arrays = built
    path = tmp_path / "k.bin"
    kernel.save(path, arrays)
    loaded = GreenKernel.load(path, expected_hash=kernel.metadata["kernel_hash"])
    np.testing.assert_array_equal(loaded.support, kernel.support)
    with pytest.raises(KernelFileError, match="built for"):
        GreenKernel.load(path, expected_hash="0" * 64)
    corrupt = bytearray(path.read_bytes())
    corrupt[len(corrupt) // 2] ^= 0xFF
    (tmp_path / "bad.bin").write_bytes(bytes(corrupt))
    with pytest.raises(KernelFileError, match="checksum"):
        GreenKernel.load(tmp_path / "bad.bin")
    (tmp_path / "short.bin").write_bytes(path.read_bytes()[:-4])
    with pytest.raises(KernelFileError, match="truncated"):
        GreenKernel.load(tmp_path / "short.bin")
    (tmp_path / "text.bin").write_text("not a kernel")
    with pytest.raises(KernelFileError, match="not a readable kernel"):
        GreenKernel.load(tmp_path / "text.bin")


def test_cache_reuses_and_repairs(track: TrackParameters, tmp_path: Path) -> None:
    settings = KernelSettings(dt=4e-4, memory=0.04, grid_step=0.1, f_max=1000.0)
    first, path = cached_kernel(track, settings, tmp_path)
    again, same = cached_kernel(track, settings, tmp_path)
    assert same == path and path.name.startswith(settings.content_hash(track.content_hash()))
    np.testing.assert_array_equal(again.support, first.support)
    path.write_bytes(b"garbage")  # a damaged cache entry is rebuilt, not trusted
    repaired, _ = cached_kernel(track, settings, tmp_path)
    np.testing.assert_array_equal(repaired.support, first.support)


BUILD_ONE = """
import sys
from pathlib import Path
import railgreen.kernel_build as kb
from railgreen.kernel import KernelSettings
from railgreen.track import TrackParameters, default_track_path
built = []
original = kb.build_kernel
kb.build_kernel = lambda *a, **k: (built.append(1), original(*a, **k))[1]
kb.cached_kernel(TrackParameters.from_toml(default_track_path()),
                 KernelSettings(dt=4e-4, memory=0.04, grid_step=0.1, f_max=1000.0), Path(sys.argv[1]))
print("built" if built else "loaded")
"""


def test_processes_asking_for_one_kernel_at_once_build_it_once(tmp_path: Path) -> None:
    """Parallel test workers or two builds: the second waits for the first's kernel instead of building it too."""
    runs = [subprocess.Popen([sys.executable, "-c", BUILD_ONE, str(tmp_path)], stdout=subprocess.PIPE, text=True)
            for _ in range(2)]
    outcomes = sorted(run.communicate(timeout=300)[0].strip() for run in runs)
    assert outcomes == ["built", "loaded"]
    assert len(list(tmp_path.glob("*.bin"))) == 1


def test_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="dt"):
        KernelSettings(dt=0.0)
    with pytest.raises(ValueError, match="memory"):
        KernelSettings(dt=0.1, memory=0.1)


VENDORED = [f"core/{name}" for name in dict.fromkeys((*build.CONTACT_RUNTIME, *build.WHEEL_RUNTIME))] + [
    *(f"fmu_src/fmi/{name}" for name in ("adapter.py", "variables.py", "quantities.py", "model_slave.py")),
    *(f"fmu_src/models/{model}/{name}" for model in ("RailTrack", "RailContact", "Wheel") for name in ("variables.py", "slave.py"))]


@pytest.mark.parametrize("module", VENDORED)
def test_fmu_runtime_imports_numpy_only(module: str) -> None:
    """What the Python runtime vendors into an FMU imports numpy, pythonfmu, the standard library and its own
    package (relative imports), never scipy or matplotlib: the host that loads the FMU may have numpy only."""
    tree = ast.parse((ROOT / module).read_text())
    imported = {alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module.split(".")[0] for node in ast.walk(tree)
                 if isinstance(node, ast.ImportFrom) and node.module and node.level == 0}
    allowed = {"numpy", "pythonfmu", "__future__", "csv", "dataclasses", "hashlib", "json", "math", "pathlib", "struct",
               "typing"}
    assert imported <= allowed, imported - allowed


def test_band_must_lie_below_the_sampling_rate() -> None:
    """A band beyond the kernel's Nyquist frequency would alias: refused with the reason; the fit's poles follow the
    band unless given."""
    with pytest.raises(ValueError, match="Nyquist"):
        KernelSettings(dt=2e-4, f_max=2400.0)
    assert KernelSettings(dt=2e-4, f_max=2200.0).f_max == 2200.0
    assert KernelSettings(f_max=4400.0).fit_modes == 2 * KernelSettings(f_max=2200.0).fit_modes
    assert KernelSettings(f_max=4400.0, far_modes=46).fit_modes == 46
