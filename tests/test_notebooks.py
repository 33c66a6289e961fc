"""The notebooks in notebooks/: stored clean and thin, and each one runs top to bottom
in a fresh kernel with the short-run switch CLUE_DRAKE_SHORT=1 (docs/architecture.md, "Environment")."""

import json
import re
import sys
import time
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ("01_quick_start", "02_systems_by_hand", "03_small_ablation")


def read(name: str) -> nbformat.NotebookNode:
    return nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)


def code_cells(nb) -> list:
    return [c for c in nb.cells if c.cell_type == "code"]


@pytest.fixture(scope="module")
def kernel_dir(tmp_path_factory):
    """A kernel spec of its own, found only by the manager the test builds: this
    interpreter (the venv's), the short switch, the inline plot backend, an empty
    IPython profile whatever the user's Jupyter or IPython set-up holds, and a temp
    folder under pytest's own (the ablation's output folder lands there)."""
    root = tmp_path_factory.mktemp("kernels")
    spec = root / "python3"
    spec.mkdir()
    (root / "tmp").mkdir()
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "clue-drake test kernel", "language": "python",
        "env": {"CLUE_DRAKE_SHORT": "1",
                "MPLBACKEND": "module://matplotlib_inline.backend_inline",
                "IPYTHONDIR": str(root / "ipython"), "TMPDIR": str(root / "tmp")}}))
    return root


def execute(name: str, kernel_dir: Path) -> tuple[nbformat.NotebookNode, float]:
    nb = read(name)
    kernel_name = nb.metadata.kernelspec.name
    km = KernelManager(kernel_name=kernel_name,
                       kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(kernel_dir)]))
    assert km.kernel_spec.argv[0] == sys.executable
    t0 = time.perf_counter()
    try:
        NotebookClient(nb, km=km, timeout=300,
                       resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    finally:
        # nbclient shuts down only the kernels of managers it made itself.
        if km.has_kernel:
            km.shutdown_kernel(now=True)
    return nb, time.perf_counter() - t0


def stream_text(nb) -> str:
    return "".join(o.get("text", "") for c in code_cells(nb) for o in c.outputs
                   if o.output_type == "stream" and o.name == "stdout")


def all_output_text(nb) -> str:
    """Every stream (stdout and stderr) and text output of the notebook's cells."""
    return "".join(o.get("text", "") + o.get("data", {}).get("text/plain", "")
                   for c in code_cells(nb) for o in c.outputs)


# Banners and log lines of libraries, which a learner's outputs should not carry.
BANNERS = ("Jupyter environment detected", "[Open3D INFO]", "INFO:drake:")


def png_count(nb) -> int:
    return sum("image/png" in o.get("data", {}) for c in code_cells(nb) for o in c.outputs)


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_stored_clean_and_thin(name):
    nb = read(name)
    nbformat.validate(nb)
    assert nb.metadata.kernelspec.name == "python3"
    cells = code_cells(nb)
    assert cells and any(c.cell_type == "markdown" for c in nb.cells)
    for i, cell in enumerate(cells):
        assert cell.outputs == [], f"{name}: code cell {i} has stored outputs"
        assert cell.execution_count is None, f"{name}: code cell {i} has an execution count"
        # Thin: the algorithms live in the package, not in notebook functions or classes.
        assert not re.search(r"^\s*(def|class)\s", cell.source, re.M), f"{name}: code cell {i}"
    assert "from clue_drake" in cells[0].source


def test_quick_start_runs_a_short_episode_and_plots_the_maps(kernel_dir):
    nb, seconds = execute("01_quick_start", kernel_dir)
    text = stream_text(nb)
    print(f"01_quick_start: {seconds:.1f} s")
    assert "http://localhost:" in text
    # The short switch cut the budget to 120 steps; this start's toilet is found within
    # them under either renderer (GL, what CI runs, and VTK without a display).
    steps = re.search(r"after (\d+) of 120 steps", text)
    assert steps and 1 <= int(steps.group(1)) < 120, text
    assert re.search(r"^\s*end_reason: success$", text, re.M) and "not found within" not in text
    assert not [b for b in BANNERS if b in all_output_text(nb)]
    for metric in ("success", "spl", "soft_spl", "distance_to_goal", "path_length"):
        assert re.search(rf"^\s*{metric}: \d", text, re.M), metric
    # A toilet is almost always in a bathroom: H is small, the room cue dominates (eq. 9).
    w_room, w_object = map(float, re.search(
        r"w_room = ([\d.]+), w_object = ([\d.]+)", text).groups())
    assert w_room + w_object == pytest.approx(1.0, abs=2e-3) and w_room > 0.5 > w_object
    assert png_count(nb) == 1


def test_systems_by_hand_gives_the_hand_computed_numbers(kernel_dir):
    nb, seconds = execute("02_systems_by_hand", kernel_dir)
    text = stream_text(nb)
    print(f"02_systems_by_hand: {seconds:.1f} s")
    # A cell seen by both views at equal confidence averages their scores (eq. 2):
    # (0.8 + 0.2) / 2 and (0.2 + 0.6) / 2, c = cos^2(20/39.5 * 90 deg) ~ 0.49 (eq. 3).
    both = re.search(r"both views, bearing 20 deg: v_target ([\d.]+)  v_room ([\d.]+)  c ([\d.]+)",
                     text)
    assert both, text
    v_t, v_r, c = map(float, both.groups())
    assert v_t == pytest.approx(0.5, abs=0.02) and v_r == pytest.approx(0.4, abs=0.02)
    assert c == pytest.approx(0.49, abs=0.03)
    assert re.search(r"ahead only \(2, 0\): v_target 0\.80\d  v_room 0\.20\d", text)
    # Eq. 5: A = A0 * cor = 0.3 * 0.9 at the dining table itself.
    assert "v_object at the table: 0.270" in text
    assert not [b for b in BANNERS if b in all_output_text(nb)]
    assert "frontier [" in text and "mode '" in text
    assert png_count(nb) == 1


def test_small_ablation_runs_two_short_episodes_per_method(kernel_dir):
    nb, seconds = execute("03_small_ablation", kernel_dir)
    text = stream_text(nb)
    print(f"03_small_ablation: {seconds:.1f} s")
    for method in ("clue", "target_only", "vlfm"):
        assert re.search(rf"^{method}\s+n=2 ", text, re.M), method
    assert "6 pairs run in " in text
    assert not [b for b in BANNERS if b in all_output_text(nb)]
    runs = re.findall(r" (\S+)\s+steps\s+([1-9]|10)  SPL ", text)  # every run <= 10 steps
    assert len(runs) == 6
    # The short run says what its chart shows, from the rows themselves.
    succeeded = sum(reason == "success" for reason, _ in runs)
    assert f"short run (10 steps): {succeeded} of 6 runs succeeded" in text
    assert png_count(nb) == 1
    assert not list((kernel_dir / "tmp").glob("clue_ablation_*"))  # no folder left behind
