"""The ``unimo`` command line, run as a user would (a real subprocess for the README command)."""

from __future__ import annotations

import json
import subprocess
import sys

import click
import numpy as np
import typer
from typer.testing import CliRunner

from api.cli.main import COMMANDS, app, help_text
from pipeline.motion.formats import read_motions
from tests.conftest import MOCAP_DIR, REPO

runner = CliRunner()


def test_motion_stats_over_the_mocap_folder_prints_a_table_and_writes_json(tmp_path, mocap_files):
    out = tmp_path / "stats.json"
    result = runner.invoke(app, ["motion", "stats", str(MOCAP_DIR), "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "trot1" in result.stdout and "mean (6)" in result.stdout
    report = json.loads(out.read_text())
    assert [m["name"] for m in report["motions"]] == [p.stem for p in mocap_files]
    assert report["summary"]["count"] == 6 and report["skipped"] == {}
    assert report["summary"]["mean"]["yaw_total"] > 0


def test_motion_stats_reports_bad_files_without_hiding_good_ones(tmp_path, mocap_files):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"junk")
    result = runner.invoke(app, ["motion", "stats", str(mocap_files[0]), str(bad)])
    assert result.exit_code == 0
    assert mocap_files[0].stem in result.stdout and "skipped" in result.stderr and "broken.npz" in result.stderr
    result = runner.invoke(app, ["motion", "stats", str(bad)])
    assert result.exit_code == 1


def test_motion_convert_resamples_to_50hz_and_writes_beyondmimic(tmp_path, mocap_files):
    target = tmp_path / "trot.npz"
    args = ["motion", "convert", str(mocap_files[-1]), str(target), "--to", "beyondmimic", "--fps", "50"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    (motion,) = read_motions(target)
    assert motion.fps == 50.0
    assert np.load(target)["body_pos_w"].shape[1] == 13


def test_robot_info_and_export(tmp_path):
    result = runner.invoke(app, ["robot", "info"])
    assert result.exit_code == 0 and "FL_calf_joint" in result.stdout and "landmarks" in result.stdout
    out = tmp_path / "go2_scene.xml"
    assert runner.invoke(app, ["robot", "export", str(out)]).exit_code == 0
    import mujoco

    assert mujoco.MjModel.from_xml_path(str(out)).nq == 19


def test_the_installed_entry_point_runs():
    exe = REPO / ".venv" / "bin" / "unimo"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "api.cli.main"]
    result = subprocess.run([*cmd, "motion", "stats", str(MOCAP_DIR)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "pace1" in result.stdout


def test_the_command_list_and_a_control_command_start_without_the_pipelines_imports():
    """A command's module loads when it runs: `unimo --help` and `unimo status` do not pay torch's, MuJoCo's,
    Warp's and Ray's imports, which only the pipeline's commands need."""
    code = (
        "import sys; from typer.testing import CliRunner; from api.cli.main import app;"
        "listing = CliRunner().invoke(app, ['--help']); assert listing.exit_code == 0, listing.output;"
        "print(all(name in listing.output for name in ('tracker', 'generate-finetune-set', 'apikey')));"
        "print(sorted({'torch', 'mujoco', 'warp', 'ray'} & set(sys.modules)));"
        "result = CliRunner().invoke(app, ['status', '--help']); assert result.exit_code == 0, result.output;"
        "print(sorted({'torch', 'mujoco', 'warp'} & set(sys.modules)))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-3:] == ["True", "[]", "[]"]


def test_the_command_list_says_what_each_commands_own_help_says():
    group = typer.main.get_group(app)
    for name, (module, attribute) in COMMANDS.items():
        assert help_text(module, attribute) == group.get_command(click.Context(group), name).help, name
