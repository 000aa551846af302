"""Every file in examples/ runs as its own comment says: a scenario-*.toml with `teleop-mj run --scenario`, a
sweep-*.toml with `teleop-mj sweep`. A new example must be one of the two kinds (this test names any other)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from teleop_mj import cli
from teleop_mj.sweep.table import read

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FILES = sorted(p.name for p in EXAMPLES.iterdir() if not p.name.startswith("."))


def test_there_are_examples_of_both_kinds():
    assert any(f.startswith("scenario-") for f in FILES) and any(f.startswith("sweep-") for f in FILES), FILES


@pytest.mark.parametrize("name", FILES)
def test_each_example_runs(name, tmp_path, capsys):
    path = EXAMPLES / name
    out = tmp_path / "out"
    if name.startswith("scenario-") and name.endswith(".toml"):
        assert f"teleop-mj run --scenario examples/{name}" in path.read_text()  # the comment's command
        code = cli.main(["run", "--scenario", str(path), "--no-video", "--no-rerun", "--no-figures", "--quiet",
                         "--out", str(out)])
        assert code == 0, capsys.readouterr().err
        s = json.loads((out / "summary.json").read_text())
        assert s["status"] == "ok" and s["metrics"]["lifts"] >= 1, s["message"]
    elif name.startswith("sweep-") and name.endswith(".toml"):
        assert f"teleop-mj sweep examples/{name}" in path.read_text()
        code = cli.main(["sweep", str(path), "--out", str(out), "--quiet"])
        assert code == 0, capsys.readouterr().err
        rows = read(out)[1]
        assert rows and {r["status"] for r in rows} == {"ok"}
        assert (out / "summary.png").exists()
    else:
        pytest.fail(f"examples/{name}: name it scenario-*.toml or sweep-*.toml (or teach this test its kind)")
