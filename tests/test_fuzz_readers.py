"""Every reader, fuzzed through the CLI: each input loads (and reads back) or fails with the
one-line error naming the file, exit 2 and nothing written (see ``tests/fuzzing.py``).

Per reader: a stride of the systematic mutations (truncation after every line, every JSON
key deleted, every Parquet column dropped or made text, cuts at fixed bytes) and Hypothesis
drawing random mutation programs (derandomized, so CI is reproducible). The longer run,
whose counts the README quotes, is ``benchmarks/fuzz_readers.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
import fuzzing as fz  # noqa: E402

TARGETS = {t.name: t for t in fz.targets()}
#: Systematic cases per reader in the suite (evenly strided); the script runs them all.
STRUCTURED_PER_READER = 30


@pytest.fixture(scope="module")
def bases(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("fuzz")
    out = {}
    for i, (name, t) in enumerate(TARGETS.items()):
        base = root / f"t{i}" / "base"
        base.mkdir(parents=True)
        t.build(base)
        out[name] = base
    return out


def _assert_contract(what: str, res: fz.Result) -> None:
    assert res.outcome in ("loaded", "clean"), (
        f"{what}: {res.detail} (exit {res.rc}); stderr: {res.stderr.strip()[-400:]}")


@pytest.mark.parametrize("name", list(TARGETS))
def test_structured_mutations(name, bases):
    cases = list(fz.structured_cases(TARGETS[name], bases[name]))
    assert cases
    stride = max(1, len(cases) // STRUCTURED_PER_READER)
    outcomes = set()
    for desc, mutate in cases[::stride]:
        what, res = fz.run_case(TARGETS[name], bases[name], mutate)
        _assert_contract(desc, res)
        outcomes.add(res.outcome)
    # The mutations reach the reader's checks: some inputs are refused.
    assert "clean" in outcomes


@pytest.mark.parametrize("name", list(TARGETS))
@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_random_mutations(name, bases, data):
    def draw(n: int) -> int:
        return data.draw(st.integers(0, n - 1)) if n > 1 else 0

    what, res = fz.run_case(TARGETS[name], bases[name],
                            fz.random_mutation(TARGETS[name], draw))
    event(f"{what.split('(')[0]}: {res.outcome}")
    _assert_contract(what, res)


@pytest.mark.parametrize("name", list(TARGETS))
def test_valid_inputs_load(name, bases):
    """The unmutated fixture loads: the harness's own control."""
    what, res = fz.run_case(TARGETS[name], bases[name], lambda case: "unchanged")
    assert res.outcome == "loaded", f"{res.detail}: {res.stderr}"


def test_harness_flags_broken_contracts(tmp_path, monkeypatch):
    """The classifier is not a rubber stamp: a traceback-style failure, a multi-line error,
    an error not naming the file and an output left behind each count as 'other'."""
    import blindsearch.cli as cli

    out = tmp_path / "out"

    def fake(lines: list[str], rc: int, leave: bool = False):
        def main(argv):
            if leave:
                out.mkdir(exist_ok=True)
            print("\n".join(lines), file=sys.stderr)
            return rc
        return main

    cases = [
        (["blindsearch ingest: internal error: KeyError: 'x'"], 1, False),
        (["blindsearch ingest: error: a.csv: bad", "more"], 2, False),
        (["blindsearch ingest: error: somewhere else: bad"], 2, False),
        (["blindsearch ingest: error: a.csv: bad"], 2, True),
    ]
    for lines, rc, leave in cases:
        monkeypatch.setattr(cli, "main", fake(lines, rc, leave))
        res = fz.run_cli(["ingest", "a.csv"], names=("a.csv",), out=out)
        assert res.outcome == "other", (lines, res)
        if out.exists():
            out.rmdir()
    monkeypatch.setattr(cli, "main", fake(["blindsearch ingest: error: a.csv: bad"], 2))
    assert fz.run_cli(["ingest", "a.csv"], names=("a.csv",), out=out).outcome == "clean"
