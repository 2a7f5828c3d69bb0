"""Security: no unpickling anywhere, paths from files stay inside their directory, and
sizes claimed by files are checked before anything is allocated from them (issue #19, 4).

1. An AST scan of every module of the package for deserialisers that run code (pickle and
   friends, ``np.load`` without ``allow_pickle=False``, ``yaml.load`` without a safe loader,
   ``eval``/``exec``, ``torch.load``), with a self-test on synthetic snippets.
2. A dataset's ``data_file`` names and a rollout directory's recorded paths (model, scene,
   links) cannot lead out of their directory: :class:`BadInput` naming file and field, and
   the CLI prints one line and exits 2.
3. Models (``gmm.npz`` + ``model.json``), the authors' ASCII models, datasets, rollout
   particles and a belief replay's settings claiming huge sizes are refused with the clean
   error; the worst of them in a subprocess whose address space is capped at 3 GiB, so a
   loader that allocated from the claim would fail there instead of passing.
"""

from __future__ import annotations

import ast
import io
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import blindsearch
from blindsearch.errors import BadInput
from blindsearch.ingest import EpisodeRecord, read_dataset, write_dataset
from blindsearch.models import GaussianMixture, PolicyModel, load, save
from blindsearch.models.chambrier import import_chambrier
from blindsearch.scene import Scene

PACKAGE = Path(blindsearch.__file__).parent
REPO = PACKAGE.parent

# --------------------------------------------------------------------------------------
# 1. The source scan
# --------------------------------------------------------------------------------------

BANNED_MODULES = {"pickle", "cPickle", "_pickle", "dill", "cloudpickle", "shelve", "marshal"}
BANNED_CALLS = {
    "joblib.load": "joblib.load unpickles",
    "pandas.read_pickle": "read_pickle unpickles",
    "torch.load": "torch.load unpickles",
    "yaml.unsafe_load": "yaml.unsafe_load runs code",
    "yaml.unsafe_load_all": "yaml.unsafe_load_all runs code",
    "yaml.full_load": "yaml.full_load is not the safe loader",
    "yaml.full_load_all": "yaml.full_load_all is not the safe loader",
    "pandas.eval": "pandas.eval evaluates a string",
    "builtins.eval": "eval",
    "builtins.exec": "exec",
}
NUMPY_LOADS = {"numpy.load", "numpy.lib.npyio.load"}
YAML_LOADS = {"yaml.load", "yaml.load_all"}
SAFE_YAML_LOADERS = {"yaml.SafeLoader", "yaml.CSafeLoader", "yaml.BaseLoader",
                     "yaml.CBaseLoader"}
IMPORTERS = {"__import__", "importlib.import_module"}


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` for a chain of attributes on a name, else None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return ".".join([node.id, *reversed(parts)])


def scan_source(source: str, filename: str = "<snippet>") -> list[str]:
    """Every use of a code-running deserialiser in ``source``: ``file:line: what``."""
    tree = ast.parse(source, filename)
    # Pass 1: what each imported name stands for (conservatively, file-wide).
    aliases = {"np": "numpy", "pd": "pandas"}
    found: list[str] = []

    def flag(node: ast.AST, what: str) -> None:
        found.append(f"{filename}:{node.lineno}: {what}")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in BANNED_MODULES:
                    flag(node, f"import {a.name}")
                if a.asname:
                    aliases[a.asname] = a.name
                else:
                    root = a.name.split(".")[0]
                    aliases[root] = root
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if mod.split(".")[0] in BANNED_MODULES:
                flag(node, f"from {mod} import ...")
            for a in node.names:
                aliases[a.asname or a.name] = f"{mod}.{a.name}"

    def resolve(func: ast.AST) -> str | None:
        d = _dotted(func)
        if d is None:
            return None
        head, _, rest = d.partition(".")
        head = aliases.get(head, head)
        return f"{head}.{rest}" if rest else head

    # Pass 2: the uses.
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id in ("eval", "exec") \
                and isinstance(node.ctx, ast.Load):
            flag(node, node.id)  # called or passed around: either way it runs strings
            continue
        if not isinstance(node, ast.Call):
            continue
        name = resolve(node.func)
        kw = {k.arg: k.value for k in node.keywords}
        if name in BANNED_CALLS:
            flag(node, BANNED_CALLS[name])
        elif name is not None and name.split(".")[0] in BANNED_MODULES:
            flag(node, f"{name}()")
        elif name in NUMPY_LOADS:
            ap = kw.get("allow_pickle", node.args[2] if len(node.args) > 2 else None)
            if None in kw:
                flag(node, "np.load with **kwargs: allow_pickle cannot be checked")
            elif not (isinstance(ap, ast.Constant) and ap.value is False):
                flag(node, "np.load without allow_pickle=False")
        elif name in YAML_LOADS:
            loader = kw.get("Loader", node.args[1] if len(node.args) > 1 else None)
            if loader is None or resolve(loader) not in SAFE_YAML_LOADERS:
                flag(node, f"{name} without a safe Loader")
        elif name in IMPORTERS:
            arg = node.args[0] if node.args else None
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str) \
                    and arg.value.split(".")[0] in BANNED_MODULES:
                flag(node, f"dynamic import of {arg.value}")
        elif isinstance(node.func, ast.Attribute) and node.func.attr in ("eval", "query") \
                and node.args:
            flag(node, f".{node.func.attr}(expression): DataFrame.eval/query evaluate strings")
    return found


FLAGGED = [
    "import pickle",
    "import cPickle",
    "import dill",
    "import cloudpickle",
    "import pickle as p",
    "import os, pickle",
    "from pickle import loads",
    "from cloudpickle import load as L",
    "import shelve",
    "import marshal",
    "import joblib\njoblib.load('m.joblib')",
    "from joblib import load\nload('m.joblib')",
    "import pandas as pd\npd.read_pickle('x.pkl')",
    "import pandas\npandas.read_pickle('x.pkl')",
    "from pandas import read_pickle as rp\nrp('x.pkl')",
    "import numpy as np\nnp.load('a.npz')",
    "import numpy as np\nnp.load('a.npz', allow_pickle=True)",
    "import numpy as np\nflag = False\nnp.load('a.npz', allow_pickle=flag)",
    "import numpy as np\nnp.load('a.npz', None, True)",
    "import numpy as np\nnp.load('a.npz', **opts)",
    "import numpy\nnumpy.load('a.npy')",
    "import numpy as xp\nxp.load('a.npy')",
    "from numpy import load\nload('a.npy')",
    "import yaml\nyaml.load(text)",
    "import yaml\nyaml.load(text, Loader=yaml.Loader)",
    "import yaml\nyaml.load(text, yaml.FullLoader)",
    "import yaml\nyaml.unsafe_load(text)",
    "import yaml\nyaml.full_load(text)",
    "eval('1 + 1')",
    "exec('x = 1')",
    "f = eval",
    "import builtins\nbuiltins.exec(code)",
    "import torch\ntorch.load('w.pt')",
    "import torch\ntorch.load('w.pt', weights_only=True)",
    "from torch import load\nload('w.pt')",
    "__import__('pickle')",
    "import importlib\nimportlib.import_module('dill')",
    "import pandas as pd\npd.eval('a + b')",
    "df.query('x > 1')",
    "df.eval('y = x * 2')",
    "def f():\n    import pickle\n    return pickle.loads(b'')",
]
CLEAN = [
    "import numpy as np\nnp.load('a.npz', allow_pickle=False)",
    "import numpy as np\nnp.load('a.npz', mmap_mode='r', allow_pickle=False)",
    "import numpy as np\nnp.load('a.npy', None, False)",
    "import numpy as np\nnp.loadtxt('a.txt')\nnp.savez('a.npz', x=1)",
    "import json\njson.load(f)\njson.loads(s)",
    "import yaml\nyaml.load(text, Loader=yaml.SafeLoader)",
    "import yaml\nyaml.safe_load(text)",
    "from yaml import CSafeLoader, load\nload(text, Loader=CSafeLoader)",
    "# import pickle\nnote = 'pickle.loads(x) and eval(x) in a string'",
    "from ast import literal_eval\nliteral_eval('[1, 2]')",
    "model.eval()",
    "store.load(path)",
    "import joblib\njoblib.Parallel(n_jobs=2)",
    "import importlib\nimportlib.import_module('blindsearch.models')",
    "x.evaluate(points)",
]


@pytest.mark.parametrize("snippet", FLAGGED)
def test_scanner_catches(snippet):
    assert scan_source(snippet), snippet


@pytest.mark.parametrize("snippet", CLEAN)
def test_scanner_passes_safe_code(snippet):
    assert scan_source(snippet) == [], snippet


def test_scanner_reports_file_and_line():
    assert scan_source("x = 1\nimport numpy as np\n\nnp.load(p)\n", "m.py") == \
        ["m.py:4: np.load without allow_pickle=False"]


def test_package_source_has_no_code_running_deserialiser():
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 50  # the scan really covered the package
    found = [f for p in files
             for f in scan_source(p.read_text(encoding="utf-8"), str(p.relative_to(REPO)))]
    assert found == [], "\n".join(found)


# --------------------------------------------------------------------------------------
# Helpers: small datasets, models and rollout directories
# --------------------------------------------------------------------------------------


def small_dataset(path: Path, n_eps: int = 2) -> Path:
    rng = np.random.default_rng(0)
    eps = []
    for e in range(n_eps):
        n = 12 + e
        f = pd.DataFrame({"t": np.arange(n) / 30.0, "x": rng.uniform(-0.2, 0.2, n),
                          "y": rng.uniform(-0.2, 0.2, n), "z": np.full(n, 0.05)})
        eps.append(EpisodeRecord(f, {"subject": "s", "trial": e, "start_region": "front"}))
    return write_dataset(path, eps, fps=30.0, scene=Scene.default())


def edit_episodes(ds: Path, **columns) -> None:
    """Overwrite columns of the dataset's episode table (one value per episode, or all)."""
    ep_path = ds / "meta" / "episodes.parquet"
    ep = pd.read_parquet(ep_path)
    for c, v in columns.items():
        ep[c] = v
    ep.to_parquet(ep_path, index=False)


def edit_info(ds: Path, **fields) -> None:
    p = ds / "meta" / "info.json"
    p.write_text(json.dumps({**json.loads(p.read_text()), **fields}))


def a_model(k: int = 4) -> PolicyModel:
    rng = np.random.default_rng(1)
    a = rng.normal(size=(k, 7, 7)) * 0.3
    return PolicyModel(GaussianMixture(rng.dirichlet(np.ones(k)), rng.normal(size=(k, 7)),
                                       a @ a.transpose(0, 2, 1) + 0.01 * np.eye(7)),
                       u_feature="sigma_max", u_bounds=(0.002, 0.25))


def npy_claiming(shape: tuple[int, ...], descr: str = "<f8", data: bytes = b"\0" * 64) -> bytes:
    """An ``.npy`` whose header claims ``shape`` but holds only ``data``."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False,
                                               "shape": shape})
    return buf.getvalue() + data


def npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=a.dtype.hasobject)
    return buf.getvalue()


def write_npz(path: Path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w") as z:
        for k, b in members.items():
            z.writestr(f"{k}.npy", b)


def model_with_arrays(d: Path, members: dict[str, bytes], **header) -> Path:
    """A saved model whose gmm.npz is replaced by ``members`` (header edited, no SHA)."""
    save(a_model(), d)
    write_npz(d / "gmm.npz", members)
    h = json.loads((d / "model.json").read_text())
    del h["arrays"]["sha256"]
    h.update(header)
    (d / "model.json").write_text(json.dumps(h))
    return d


def good_members(k: int = 4) -> dict[str, bytes]:
    g = a_model(k).gmm
    return {"weights": npy(g.weights), "means": npy(g.means), "covariances": npy(g.covariances)}


def write_chambrier(d: Path, k: int = 3) -> Path:
    rng = np.random.default_rng(2)
    a = rng.normal(size=(k, 7, 7)) * 0.1
    cov = a @ a.transpose(0, 2, 1) + 1e-3 * np.eye(7)
    d.mkdir(parents=True)
    np.savetxt(d / "pi.txt", np.full((1, k), 1.0 / k))
    np.savetxt(d / "mu.txt", rng.normal(size=(7, k)))
    np.savetxt(d / "sigma.txt", cov.transpose(1, 2, 0).reshape(7, 7 * k, order="F"))
    return d


def small_rollout(d: Path, config: dict | None = None) -> Path:
    run = d / "run_000"
    run.mkdir(parents=True)
    n = 6
    pd.DataFrame({"t": np.arange(n) / 50.0, "x": np.zeros(n), "y": np.zeros(n),
                  "z": np.full(n, 0.05)}).to_parquet(run / "trajectory.parquet", index=False)
    (d / "config.json").write_text(json.dumps(config or {"controller": "gmr"}))
    return d


def one_line_exit_2(argv: list[str], capsys, *needles: str) -> str:
    from blindsearch.cli import main

    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for s in needles:
        assert s in lines[0], (s, lines[0])
    return lines[0]


# --------------------------------------------------------------------------------------
# 2. Paths read from files stay inside their directory
# --------------------------------------------------------------------------------------


@pytest.fixture
def dataset_and_outside(tmp_path):
    ds = small_dataset(tmp_path / "ds")
    outside = tmp_path / "outside"
    outside.mkdir()
    # A valid data file outside the dataset: following a name to it would "work".
    shutil.copy(ds / "data" / "chunk-000" / "file-000.parquet", outside / "x.parquet")
    return ds, outside


@pytest.mark.parametrize("kind", ["dotdot", "dotdot-passwd", "absolute", "absolute-passwd",
                                  "file-link", "dir-link", "nul", "backslash", "not-a-string"])
def test_dataset_data_file_cannot_leave_the_dataset(dataset_and_outside, kind):
    ds, outside = dataset_and_outside
    name: object
    if kind == "dotdot":
        name = "../outside/x.parquet"
    elif kind == "dotdot-passwd":
        name = "../../../../../../../../etc/passwd"
    elif kind == "absolute":
        name = str(outside / "x.parquet")
    elif kind == "absolute-passwd":
        name = "/etc/passwd"
    elif kind == "file-link":
        (ds / "data" / "chunk-000" / "evil.parquet").symlink_to(outside / "x.parquet")
        name = "data/chunk-000/evil.parquet"
    elif kind == "dir-link":
        (ds / "data" / "elsewhere").symlink_to(outside, target_is_directory=True)
        name = "data/elsewhere/x.parquet"
    elif kind == "nul":
        name = "data/chunk-000/file-000.parquet\0.txt"
    elif kind == "backslash":
        name = "..\\outside\\x.parquet"
    else:
        name = None
    names = pd.read_parquet(ds / "meta" / "episodes.parquet")["data_file"].astype(object)
    if name is None:  # a column of numbers, not names
        names = pd.Series([0, 7])
    else:
        names.iloc[1] = name  # the second episode: every row is checked, not the first only
    edit_episodes(ds, data_file=names)
    with pytest.raises(BadInput) as e:
        read_dataset(ds)
    assert e.value.path == str(ds / "meta" / "episodes.parquet")
    assert e.value.where == f"episode {0 if name is None else 1}, field 'data_file'"


def test_dataset_data_file_inside_is_fine_and_cli_refuses_outside(dataset_and_outside, capsys,
                                                                  tmp_path):
    ds, _ = dataset_and_outside
    # Names that look odd but stay inside are followed.
    (ds / "data" / "chunk-000" / "file-000.parquet").rename(ds / "data" / "f.parquet")
    (ds / "data" / "chunk-000" / "link.parquet").symlink_to(ds / "data" / "f.parquet")
    edit_episodes(ds, data_file=["data/./f.parquet", "data/chunk-000/link.parquet"])
    d = read_dataset(ds)
    assert len(d.episode(0)) == 12 and len(d.episode(1)) == 13
    edit_episodes(ds, data_file="../outside/x.parquet")
    for argv in (["info", str(ds)], ["view", str(ds), "--rrd", str(tmp_path / "v.rrd")]):
        one_line_exit_2(argv, capsys, "episodes.parquet, episode 0, field 'data_file'",
                        "not a relative path inside the dataset")
    assert not (tmp_path / "v.rrd").exists()


@pytest.fixture
def outside_model(tmp_path):
    save(a_model(), tmp_path / "elsewhere")
    return tmp_path / "elsewhere"


@pytest.mark.parametrize("field", ["model_relative", "model"])
def test_rollout_recorded_model_path_cannot_leave_the_directory(tmp_path, outside_model,
                                                                field):
    from blindsearch.viz.rollout_view import record_rollout

    ro = small_rollout(tmp_path / "ro", {field: "../elsewhere" if field == "model_relative"
                                         else str(outside_model)})
    with pytest.raises(BadInput) as e:
        record_rollout(ro, tmp_path / "x.rrd")
    assert e.value.path == str(ro / "config.json") and e.value.where == f"field '{field}'"
    assert "outside the rollout directory" in e.value.message
    assert not (tmp_path / "x.rrd").exists()
    # /etc/passwd (exists on any Linux) is refused the same way, before it is opened.
    if Path("/etc/passwd").exists():
        (ro / "config.json").write_text(json.dumps({field: "/etc/passwd"}))
        with pytest.raises(BadInput, match=rf"config\.json, field '{field}': .*outside"):
            record_rollout(ro, tmp_path / "x.rrd")


def test_rollout_model_inside_is_followed_and_links_out_are_not(tmp_path, outside_model):
    from blindsearch.viz.rollout_view import _model_from_config

    ro = small_rollout(tmp_path / "ro")
    save(a_model(), ro / "model")
    cfg = {"model_relative": "model", "model": "/nowhere/that/exists"}
    m = _model_from_config(cfg, ro, ro / "config.json")
    np.testing.assert_array_equal(m.gmm.means, a_model().gmm.means)
    # A stale path that leads nowhere is passed over (no modes), as before.
    assert _model_from_config({"model": "/nowhere/that/exists"}, ro, ro / "config.json") is None
    shutil.rmtree(ro / "model")
    (ro / "model").symlink_to(outside_model, target_is_directory=True)
    with pytest.raises(BadInput, match="field 'model_relative'"):
        _model_from_config(cfg, ro, ro / "config.json")


def test_rollout_scene_path_and_links_cannot_leave_the_directory(tmp_path):
    from blindsearch.viz.rollout_view import read_rollouts, record_rollout

    toml = tmp_path / "scene.toml"
    shutil.copy(PACKAGE / "scenes" / "default.toml", toml)
    ro = small_rollout(tmp_path / "ro", {"scene": "../scene.toml"})
    with pytest.raises(BadInput) as e:
        record_rollout(ro, tmp_path / "x.rrd")
    assert (e.value.path, e.value.where) == (str(ro / "config.json"), "field 'scene'")
    # A run directory or a trajectory that is a link to elsewhere.
    other = small_rollout(tmp_path / "other")
    ro2 = small_rollout(tmp_path / "ro2")
    (ro2 / "run_001").symlink_to(other / "run_000", target_is_directory=True)
    with pytest.raises(BadInput, match=r"run_001: a link to outside the rollout directory"):
        read_rollouts(ro2)
    (ro2 / "run_001").unlink()
    (ro2 / "run_000" / "trajectory.parquet").unlink()
    (ro2 / "run_000" / "trajectory.parquet").symlink_to(other / "run_000" /
                                                        "trajectory.parquet")
    with pytest.raises(BadInput, match=r"trajectory\.parquet: a link to outside"):
        read_rollouts(ro2)
    (ro2 / "config.json").unlink()
    (ro2 / "config.json").symlink_to(other / "config.json")
    (ro2 / "run_000" / "trajectory.parquet").unlink()
    shutil.copy(other / "run_000" / "trajectory.parquet", ro2 / "run_000")
    with pytest.raises(BadInput, match=r"config\.json: a link to outside"):
        read_rollouts(ro2)


def test_cli_view_rollout_refuses_a_model_outside(tmp_path, outside_model, capsys):
    ro = small_rollout(tmp_path / "ro", {"model_relative": "../elsewhere"})
    one_line_exit_2(["view", str(ro), "--rrd", str(tmp_path / "x.rrd")], capsys,
                    "config.json, field 'model_relative'", "outside the rollout directory")
    assert not (tmp_path / "x.rrd").exists()


def test_model_arrays_must_be_a_regular_file_beside_the_header(tmp_path, outside_model):
    d = tmp_path / "m"
    save(a_model(), d)
    (d / "gmm.npz").unlink()
    (d / "gmm.npz").symlink_to(outside_model / "gmm.npz")
    with pytest.raises(BadInput, match=r"model\.json, field 'arrays\.file': 'gmm\.npz' is a "
                                       "link to outside"):
        load(d)


# --------------------------------------------------------------------------------------
# 3. Sizes and shapes are checked before allocation
# --------------------------------------------------------------------------------------

CAPPED = r"""
import json, resource, sys, warnings
resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))
from blindsearch.errors import BadInput
from blindsearch.models import load
from blindsearch.models.chambrier import import_chambrier
out = {}
for name, kind, path in json.loads(sys.argv[1]):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            (load if kind == "model" else import_chambrier)(path)
        out[name] = "no error"
    except BadInput as e:
        out[name] = "BadInput: " + str(e)
    except BaseException as e:
        out[name] = f"{type(e).__name__}: {e}"
print(json.dumps(out))
"""


def test_huge_claims_are_refused_without_allocating(tmp_path):
    """Run in a process capped at 3 GiB: allocating from any of these claims would fail."""
    g = good_members()
    cases = {
        # the arrays claim 10^9 components (8 GB of weights), the header says nothing
        "npz_components": model_with_arrays(
            tmp_path / "a", {**g, "weights": npy_claiming((10**9,))}, n_components=None),
        # header and arrays agree on 10^9 components
        "header_components": model_with_arrays(
            tmp_path / "b", {"weights": npy_claiming((10**9,)),
                             "means": npy_claiming((10**9, 7)),
                             "covariances": npy_claiming((10**9, 7, 7))},
            n_components=10**9),
        # means claim 4 x 10^9 columns (32 GB) beside 4 weights
        "npz_shape": model_with_arrays(
            tmp_path / "c", {**g, "means": npy_claiming((4, 10**9))}),
    }
    fifo = model_with_arrays(tmp_path / "d", g)  # a pipe never ends: read_bytes would hang
    (fifo / "gmm.npz").unlink()
    os.mkfifo(fifo / "gmm.npz")
    cases["arrays_fifo"] = fifo
    big = write_chambrier(tmp_path / "e")
    with open(big / "sigma.txt", "r+b") as f:  # 16 GiB, sparse: no disk used
        f.truncate(16 * 2**30)
    cases["ascii_huge_file"] = big
    args = [(n, "ascii" if n.startswith("ascii") else "model", str(p)) for n, p in cases.items()]
    env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-c", CAPPED, json.dumps(args)], capture_output=True,
                       text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout)
    expect = {
        "npz_components": ["gmm.npz, field 'weights'", "1000000000 components, more than the "
                           "10000 allowed"],
        "header_components": ["model.json, field 'n_components'", "from 1 to 10000"],
        "npz_shape": ["gmm.npz, field 'means'", "must have shape (4, 7), got (4, 1000000000)"],
        "arrays_fifo": ["gmm.npz", "not a regular file"],
        "ascii_huge_file": ["sigma.txt", f"{16 * 2**30} bytes, more than the"],
    }
    for name, needles in expect.items():
        assert got[name].startswith("BadInput: "), (name, got[name])
        for s in needles:
            assert s in got[name], (name, got[name])


def test_model_header_component_count_is_checked(tmp_path):
    d = tmp_path / "m"
    save(a_model(), d)
    h = json.loads((d / "model.json").read_text())
    for bad in (10**9, 0, -3, 2.5, "4", True):
        (d / "model.json").write_text(json.dumps({**h, "n_components": bad}))
        with pytest.raises(BadInput, match=r"model\.json, field 'n_components': must be a "
                                           "whole number from 1 to 10000"):
            load(d)
    (d / "model.json").write_text(json.dumps({**h, "n_components": 3}))  # arrays hold 4
    with pytest.raises(BadInput, match="field 'n_components': header says 3 components, "
                                       "arrays hold 4"):
        load(d)


@pytest.mark.parametrize(("members", "message"), [
    ({"covariances": npy_claiming((4, 7, 10**6))},
     r"field 'covariances': must have shape \(4, 7, 7\), got \(4, 7, 1000000\)"),
    ({"weights": npy_claiming((2, 2))}, r"field 'weights': must be a non-empty 1-D array"),
    ({"weights": npy_claiming((0,))}, r"field 'weights': must be a non-empty 1-D array"),
    ({"weights": npy_claiming((10**12,), "<U10")}, "field 'weights': must be numeric"),
    ({"means": npy_claiming((4, 7), "|O")}, "field 'means': object arrays are not allowed"),
])
def test_npz_headers_are_checked_before_reading(tmp_path, members, message):
    d = model_with_arrays(tmp_path / "m", {**good_members(), **members})
    with pytest.raises(BadInput, match=message):
        load(d)


class _Tripwire:
    """Unpickling this creates a file: proof that something was unpickled."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_object_arrays_are_refused_without_unpickling(tmp_path):
    marker = tmp_path / "unpickled"
    obj = np.empty(4, dtype=object)
    obj[:] = [_Tripwire(marker)] * 4
    for field in ("weights", "covariances"):
        d = model_with_arrays(tmp_path / field, {**good_members(), field: npy(obj)})
        with pytest.raises(BadInput, match=f"field '{field}': object arrays are not allowed"):
            load(d)
    assert not marker.exists()
    # The rollout view's particle file too.
    ro = small_rollout(tmp_path / "ro")
    write_npz(ro / "run_000" / "particles.npz", {"t": npy(np.zeros(2)), "particles": npy(obj)})
    from blindsearch.viz.rollout_view import read_rollouts

    with pytest.raises(BadInput, match=r"particles\.npz, field 'particles': object arrays"):
        read_rollouts(ro)
    assert not marker.exists()


def test_model_files_over_the_size_limits(tmp_path):
    from blindsearch.models import files

    d = tmp_path / "m"
    save(a_model(), d)
    with open(d / "gmm.npz", "r+b") as f:
        f.truncate(files.MAX_ARRAYS_BYTES + 1)
    with pytest.raises(BadInput, match=rf"gmm\.npz: {files.MAX_ARRAYS_BYTES + 1} bytes, more "
                                       "than"):
        load(d)
    with open(d / "model.json", "r+b") as f:
        f.truncate(files.MAX_HEADER_BYTES + 1)
    with pytest.raises(BadInput, match=r"model\.json: \d+ bytes, more than"):
        load(d)


def test_ascii_model_claiming_too_many_components_or_dimensions(tmp_path):
    d = write_chambrier(tmp_path / "dim")
    with open(d / "mu.txt", "w") as f:  # a dimension of a million: 8 rows are parsed
        f.write("0 0 0\n" * 10**6)
    with pytest.raises(BadInput, match=r"mu\.txt, line 8: more than 7 rows \(a model has 7 "
                                       r"dimensions\)"):
        import_chambrier(d)
    d = write_chambrier(tmp_path / "sig")
    with open(d / "sigma.txt", "w") as f:
        f.write("0 " * 21 + "\n")
        f.write("0 " * 21 + "\n" * 10**5)  # blank lines do not count
        f.write(("0 " * 21 + "\n") * 10)
    with pytest.raises(BadInput, match=r"sigma\.txt, line 8: more than 7 rows"):
        import_chambrier(d)
    d = write_chambrier(tmp_path / "k")
    np.savetxt(d / "pi.txt", np.full((1, 10_001), 1e-4))
    with pytest.raises(BadInput, match=r"pi\.txt, entry 10001: 10001 entries, more than the "
                                       "10000 components"):
        import_chambrier(d)
    np.savetxt(d / "pi.txt", np.full((10_001, 1), 1e-4))  # as a column: the same
    with pytest.raises(BadInput, match=r"pi\.txt, entry 10001: 10001 entries"):
        import_chambrier(d)
    d = write_chambrier(tmp_path / "cols")
    np.savetxt(d / "mu.txt", np.zeros((7, 10_001)))
    with pytest.raises(BadInput, match=r"mu\.txt, line 1: 10001 columns, more than the 10000"):
        import_chambrier(d)


def test_real_ascii_models_still_import():
    ref = REPO.parent / "shared" / "reference-models" / "chambrier2013" / "gmm_used_in_report"
    if not ref.is_dir():
        pytest.skip("no ../shared reference models")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = import_chambrier(ref)
    assert m.n_components == len(np.loadtxt(ref / "pi.txt"))


@pytest.mark.parametrize(("field", "value", "where"), [
    ("total_frames", 10**12, "field 'total_frames'"),
    ("total_episodes", 10**12, "field 'total_episodes'"),
    ("total_frames", -1, "field 'total_frames'"),
    ("total_frames", "25", "field 'total_frames'"),
])
def test_dataset_info_claims_are_checked(tmp_path, field, value, where):
    ds = small_dataset(tmp_path / "ds")
    edit_info(ds, **{field: value})
    with pytest.raises(BadInput) as e:
        read_dataset(ds)
    assert (e.value.path, e.value.where) == (str(ds / "meta" / "info.json"), where)
    assert "must be a whole number" in e.value.message


def test_dataset_info_totals_must_match_the_table(tmp_path):
    ds = small_dataset(tmp_path / "ds")
    edit_info(ds, total_frames=26)  # 12 + 13 = 25
    with pytest.raises(BadInput, match=r"info\.json, field 'total_frames': says 26, but "
                                       r"meta/episodes\.parquet holds 25"):
        read_dataset(ds)


def test_dataset_episode_lengths_are_checked(tmp_path):
    ds = small_dataset(tmp_path / "ds")
    edit_episodes(ds, length=[12, 10**12])
    with pytest.raises(BadInput, match=r"episodes\.parquet, episode 1, field 'length': "
                                       "1000000000000 frames: must be 0 to 10000000"):
        read_dataset(ds)
    edit_episodes(ds, length=[12, -1])
    with pytest.raises(BadInput, match="episode 1, field 'length'"):
        read_dataset(ds)
    edit_episodes(ds, length=[12.0, 13.0])
    with pytest.raises(BadInput, match="field 'length': must be integers"):
        read_dataset(ds)
    # Beyond its data file: caught from the footer when the episode is read.
    edit_episodes(ds, length=[12, 18])
    edit_info(ds, total_frames=30)
    d = read_dataset(ds)
    assert len(d.episode(0)) == 12
    with pytest.raises(BadInput, match=r"episodes\.parquet, episode 1, field 'length': 18 "
                                       "frames, but its row group in .* holds 13"):
        d.episode(1)
    edit_episodes(ds, length=[12, 13], row_group=[0, 5])
    edit_info(ds, total_frames=25)
    with pytest.raises(BadInput, match=r"episode 1, field 'row_group': row group 5 is beyond"):
        read_dataset(ds).episode(1)
    edit_episodes(ds, row_group=[0, -1])
    with pytest.raises(BadInput, match=r"episode 1, field 'row_group': must be >= 0"):
        read_dataset(ds)


def test_dataset_row_counts_come_from_the_footer_before_reading(tmp_path, monkeypatch):
    from blindsearch.ingest import dataset as dataset_mod

    ds = small_dataset(tmp_path / "ds", n_eps=3)
    monkeypatch.setattr(dataset_mod, "MAX_EPISODES", 2)

    def no_read(*a, **k):
        raise AssertionError("the episode table was read before its size was checked")

    import pyarrow.parquet as pq

    monkeypatch.setattr(pd, "read_parquet", no_read)
    monkeypatch.setattr(pq, "read_table", no_read)
    with pytest.raises(BadInput, match=r"episodes\.parquet: 3 episodes, more than the 2"):
        read_dataset(ds)


def test_dataset_info_file_size_and_type(tmp_path):
    from blindsearch.ingest import dataset as dataset_mod

    ds = small_dataset(tmp_path / "ds")
    info = ds / "meta" / "info.json"
    text = info.read_text()
    info.write_text("[1, 2]")
    with pytest.raises(BadInput, match=r"info\.json: not a JSON object"):
        read_dataset(ds)
    info.write_text(text)
    with open(info, "r+b") as f:
        f.truncate(dataset_mod.MAX_INFO_BYTES + 1)
    with pytest.raises(BadInput, match=r"info\.json: \d+ bytes, more than"):
        read_dataset(ds)


def test_rollout_particles_and_trajectory_sizes(tmp_path, monkeypatch):
    from blindsearch.viz import rollout_view
    from blindsearch.viz.rollout_view import read_rollouts

    ro = small_rollout(tmp_path / "ro")
    write_npz(ro / "run_000" / "particles.npz",
              {"t": npy(np.zeros(2)), "particles": npy_claiming((10**6, 10**6, 3), "<f4")})
    with pytest.raises(BadInput, match=r"particles\.npz, field 'particles': the arrays claim "
                                       "more than"):
        read_rollouts(ro)
    assert read_rollouts(ro, load_particles=False)[0][0].particles is None
    (ro / "run_000" / "particles.npz").unlink()
    monkeypatch.setattr(rollout_view, "MAX_TRAJECTORY_ROWS", 5)
    with pytest.raises(BadInput, match=r"trajectory\.parquet: 6 rows, more than the 5"):
        read_rollouts(ro)
    monkeypatch.setattr(rollout_view, "MAX_TRAJECTORY_ROWS", 6)
    (ro / "config.json").write_text("[]")
    with pytest.raises(BadInput, match=r"config\.json: not a JSON object"):
        read_rollouts(ro)


@pytest.mark.parametrize(("cfg", "where"), [
    ({"seed": 1, "params": {"n_particles": 10**12}}, "field 'params.n_particles'"),
    ({"seed": 1, "params": {"n_particles": 0}}, "field 'params.n_particles'"),
    ({"seed": 1, "params": {"n_particles": 50.5}}, "field 'params.n_particles'"),
    ({"seed": "x", "params": {}}, "field 'seed'"),
    ({"seed": -1, "params": {}}, "field 'seed'"),
])
def test_belief_replay_settings_are_checked_before_allocation(tmp_path, cfg, where):
    from blindsearch.viz.belief_replay import replay_episode

    triples = tmp_path / "t.parquet"
    Path(str(triples) + ".config.json").write_text(json.dumps(cfg))
    frames = pd.DataFrame({"t": [0.0, 0.1], "x": 0.0, "y": 0.0, "z": 0.05, "valid": True,
                           "frame_index": [0, 1]})
    with pytest.raises(BadInput) as e:
        replay_episode(frames, Scene.default(), triples, 0)
    assert e.value.where == where and e.value.path == str(triples) + ".config.json"


def test_a_loop_of_links_is_bad_input(tmp_path, capsys):
    from blindsearch.cli import main

    ds = small_dataset(tmp_path / "ds")
    ep = pd.read_parquet(ds / "meta" / "episodes.parquet")
    (ds / "loop").symlink_to(ds / "loop")
    ep["data_file"] = "loop"
    ep.to_parquet(ds / "meta" / "episodes.parquet")
    assert main(["info", str(ds)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "loop" in err[0] and "internal error" not in err[0]
