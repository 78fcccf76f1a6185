"""The README's commands, as printed and in order, from a folder outside the checkout.

Each line of the "Run a scene" block runs with this interpreter in place of `.venv/bin/python`
(`python -m coupling` for `.venv/bin/grainbridge`); of the optional parts in `[ ]`, `--quick` is
kept, `--steps N` becomes a short run (the README says how long the full one takes), and the
rest (snapshot schedule, threads) are dropped. Every command must exit 0 and say nothing of a
traceback; the last one coarse-grains the run the one before it wrote. Marked slow (make test
stays under 20 minutes): `make test-slow` and CI run it.
"""
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHORT_STEPS = 200


def readme_commands() -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    block = text.split("## Run a scene", 1)[1].split("```", 2)[1]
    cmds = []
    for line in block.strip().splitlines():
        line = line.split("   #", 1)[0].split("  #", 1)[0].strip()
        if not line:
            continue

        def optional(m):
            part = m.group(1)
            if part == "--quick":
                return part
            if part.startswith("--steps"):
                return f"--steps {SHORT_STEPS}"
            return ""
        line = re.sub(r"\[([^\]]*)\]", optional, line)
        argv = shlex.split(line)
        if argv[0] == ".venv/bin/grainbridge":
            argv = [sys.executable, "-m", "coupling"] + argv[1:]
        elif argv[0] == ".venv/bin/python":
            argv = [sys.executable] + argv[1:]
        else:
            raise AssertionError(f"README command not run by this test: {line}")
        cmds.append(argv)
    return cmds


@pytest.mark.slow          # ~2 min with its subprocesses: in make test-slow, which CI runs after make test
def test_readme_commands_run_as_printed(tmp_path):
    cmds = readme_commands()
    assert len(cmds) >= 10 and any("cg" in c for c in cmds)
    (tmp_path / "demos").symlink_to(ROOT / "demos")
    (tmp_path / "coupling").symlink_to(ROOT / "coupling")      # the example calibration config
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for argv in cmds:
        p = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
        shown = " ".join(argv[1:])
        assert p.returncode == 0, (shown, p.stderr[-2000:])
        assert "Traceback" not in p.stderr, (shown, p.stderr[-2000:])
    assert (tmp_path / "out" / "settle" / "checkpoint.h5").is_file()
    assert (tmp_path / "out" / "settle_cg.csv").is_file() and (tmp_path / "out" / "lmp").is_dir()
