"""`make figures QUICK=1` end to end: experiments, executed notebooks, figures, report."""

import json
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import nbformat
import numpy as np
import pytest

from replication.analysis import runs
from replication.pipeline import notebooks

ROOT = Path(__file__).resolve().parents[2]
FIGURES = ("fig2", "fig2_paths", "fig3", "fig4", "calibration", "comparison",
           "optimal_vs_learned", "secrecy_maps", "attribution")


@pytest.mark.slow
def test_quick_pipeline_writes_figures(quick_run):
    _, out, _, _ = quick_run
    for name in FIGURES:
        png = out / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        img = mpimg.imread(png)
        assert img.shape[0] > 200 and img.shape[1] > 200, name
        assert float(np.std(img)) > 0.01, f"{name} is blank"
        assert (out / "figures" / f"{name}.pdf").read_bytes()[:4] == b"%PDF"


@pytest.mark.slow
def test_quick_pipeline_executes_every_notebook(quick_run):
    _, out, _, _ = quick_run
    for name in notebooks.NOTEBOOKS:
        nb = nbformat.read(out / "report" / f"{name}.ipynb", as_version=4)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert code and all(c.execution_count for c in code), name
        assert not any(o.get("output_type") == "error" for c in code for o in c.outputs), name
        html = (out / "report" / f"{name}.html").read_text()
        assert "<html" in html and len(html) > 10_000
        # no execution timestamps: a rerun on the same data rewrites them byte for byte
        assert not any("execution" in c.metadata for c in nb.cells), name
        assert "iopub.execute_input" not in html and "shell.execute_reply" not in html


@pytest.mark.slow
def test_quick_pipeline_report_and_caching(quick_run):
    data, out, _, second = quick_run
    md = (out / "REPLICATION.md").read_text()
    for claim in ("C1", "C2", "C3", "C4", "C5", "C6", "C7"):
        assert f"**{claim} (" in md and f"figures/multiverse_{claim}.png" in md
        assert (out / "figures" / f"multiverse_{claim}.png").exists()
    assert "QUICK" in md and "Deviations register" in md and "online_optimum" in md
    # the held-out confirmation (D44), the calibration-wide statement (D45), the sweep's table
    assert "### Held-out confirmation (D44)" in md and "- **Held-out seeds.** On seeds" in md
    assert "- **Across every calibration setting.** " in md and "(D45)." in md
    assert "| scenario | policy | seeds | E[Eq. (8)] exact [95 % CI over seeds] |" in (
        out / "SWEEP.md").read_text()
    assert md.count("** (primary reading; reproduced in ") == 7
    # the second run recomputes nothing and writes the same report, byte for byte
    assert (out / "REPLICATION.md").read_bytes() == quick_run[2].report
    assert second.returncode == 0, second.stderr[-2000:]
    for step in ("calibration", "fig2", "fig3_fig4", "extensions", "comparison", "heldout",
                 "ablation", "attribution", "sweep", "claims"):
        assert f"] {step}: 0 computed," in second.stderr, step
    assert "efficiency" in first_account(quick_run[2].stderr)
    # canonical runs log every step, their .rrd recordings sit next to them
    assert list((data / "runs" / "fig2").glob("*.rrd"))


def first_account(stderr: str) -> str:
    return next(line for line in stderr.splitlines() if "compute account:" in line)


def test_missing_data_names_the_make_target(tmp_path):
    ctx = runs.Context(tmp_path / "nothing", tmp_path / "out", quick=True)
    with pytest.raises(runs.MissingDataError, match=r"make figures QUICK=1"):
        runs.learning_curves(ctx)
    with pytest.raises(runs.MissingDataError, match=r"`make figures`"):
        runs.calibration_table(runs.Context(tmp_path, tmp_path, quick=False))


def test_notebooks_are_thin_and_never_train():
    for name in notebooks.NOTEBOOKS:
        nb = json.loads((ROOT / "notebooks" / f"{name}.ipynb").read_text())
        src = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
        for forbidden in ("train(", "record_run", "run_sweep", "pipeline", "build_markdown"):
            assert forbidden not in src, (name, forbidden)
        assert all(not c.get("outputs") for c in nb["cells"] if c["cell_type"] == "code"), \
            f"{name} is committed with outputs"


@pytest.mark.subprocess  # two CLI processes
def test_figures_cli_rejects_bad_input(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    r = subprocess.run([sys.executable, "-m", "replication", "figures", "--data", str(f)],
                       capture_output=True, text=True, env={**os.environ})
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--data" in r.stderr
    r = subprocess.run([sys.executable, "-m", "replication", "figures", "--jobs", "0"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--jobs" in r.stderr


def test_strip_volatile_removes_timestamps():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("1")])
    nb.cells[0].metadata["execution"] = {"iopub.execute_input": "2026-01-01T00:00:00Z"}
    nb.metadata["widgets"] = {}
    notebooks.strip_volatile(nb)
    assert "execution" not in nb.cells[0].metadata and "widgets" not in nb.metadata


#: measurements, not computed results: their bytes differ between executors (the wall time of
#: the online optimum, claim C6); the cache keeps them fixed between runs on one data folder
MEASURED = {"claims/online_cost.json"}


def _datasets(data: Path) -> dict[str, bytes]:
    """Every dataset file under ``data`` (not the task caches, not the .rrd recordings, whose
    bytes hold a recording id, not the :data:`MEASURED` timings)."""
    return {p.relative_to(data).as_posix(): p.read_bytes() for p in sorted(data.rglob("*"))
            if p.is_file() and "cache" not in p.parts and p.suffix != ".rrd"
            and not p.name.startswith(".")
            and p.relative_to(data).as_posix() not in MEASURED}


@pytest.mark.slow
def test_readme_is_written_only_when_asked(quick_run, tmp_path):
    data, out, _, _ = quick_run
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- summary: generated by make figures from paper/REPLICATION.md -->"
                      "\nstale summary line\n<!-- end of generated summary -->\n")
    before = readme.read_text()
    cmd = [sys.executable, "-m", "replication", "figures", "--quick", "--data", str(data),
           "--out", str(out), "--no-notebooks"]
    assert subprocess.run(cmd, capture_output=True, text=True).returncode == 0
    assert readme.read_text() == before
    r = subprocess.run(cmd + ["--readme", str(readme)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "stale summary line" not in readme.read_text() and "**C1 (" in readme.read_text()


@pytest.mark.slow
def test_quick_pipeline_on_a_dask_cluster_gives_the_same_bytes(quick_run, tmp_path):
    distributed = pytest.importorskip("distributed")
    data, _, _, _ = quick_run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        r = subprocess.run([sys.executable, "-m", "replication", "figures", "--quick", "--data",
                            str(tmp_path / "data"), "--out", str(tmp_path / "out"),
                            "--no-notebooks", "--scheduler", cluster.scheduler_address],
                           capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Dask at" in r.stderr and "efficiency" in first_account(r.stderr)
    local, remote = _datasets(data), _datasets(tmp_path / "data")
    assert sorted(remote) == sorted(local)
    assert [k for k in local if local[k] != remote[k]] == []
