"""A clean stop and a resume: ``solve(..., stop=)`` ends a run between chunks with status
"interrupted" and every finished step kept; ``solve(..., resume=True)`` continues it from the
file's ``/restart`` and ends with the file of an uninterrupted run; ``beamjax run`` stops on
SIGINT / SIGTERM with a summary and exit status 130 / 143, and ``--resume`` continues.

Compiles nothing of its own in-process: the two-link transient of test_api_dynamic.py (chunks of 2
stored steps) and the static two-cantilever scene of test_results.py (chunks of 3 load steps).
"""

import os
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest

import shared
import beamjax.cli as cli
from beamjax.api import RESUME_MAY_CHANGE, Progress, _check_resumable, solve
from beamjax.io.hdf5 import read_results
from beamjax.scene import SceneError, load_scene
from test_api_dynamic import two_link_dict
from test_results import two_beam_dict


def dynamic_scene(**analysis):
    d = two_link_dict()  # 10 stored steps in 5 chunks
    d["analysis"].update(**analysis)
    return load_scene(d)


def static_scene(**analysis):
    d = two_beam_dict()  # 10 load steps (every 2nd stored) in 4 chunks
    d["analysis"].update(**analysis)
    return load_scene(d)


def stop_after(n_chunks):
    """A ``stop`` that asks to stop before chunk n_chunks + 1."""
    asked = [0]

    def stop():
        asked[0] += 1
        return asked[0] > n_chunks

    return stop


def assert_same_file(a, b):
    """Every dataset of results file b equals a's (bit for bit), and so do status and message."""
    A, B = read_results(a), read_results(b)
    assert sorted(A.keys()) == sorted(B.keys())
    for k in A.keys():
        np.testing.assert_array_equal(B[k], A[k], err_msg=k)
    assert (B.status, B.message) == (A.status, A.message)
    with h5py.File(b) as f:  # the restart is that of the last chunk, as in the uninterrupted file
        with h5py.File(a) as g:
            for k in g["restart"]:
                np.testing.assert_array_equal(f["restart"][k][()], g["restart"][k][()], err_msg=k)


@pytest.mark.parametrize("kind", ["dynamic", "static"])
def test_a_run_stopped_twice_and_resumed_ends_as_an_uninterrupted_one(kind, tmp_path):
    scene = dynamic_scene() if kind == "dynamic" else static_scene()
    full, part = tmp_path / "full.h5", tmp_path / "part.h5"
    whole = solve(scene, output=full)
    assert whole.status == "success"

    events = []
    first = solve(scene, output=part, stop=stop_after(1), progress=events.append)
    assert first.status == "interrupted" and "on request" in first.message
    assert read_results(part).status == "interrupted"
    # one chunk: 2 stored time steps (+ the initial state); or load steps 1-3 (0 and 2 stored)
    assert first.n_steps == 3 if kind == "dynamic" else first.n_steps == 2
    assert events[0].phase == "compiling" and all(isinstance(e, Progress) for e in events)
    np.testing.assert_array_equal(first["time"], whole["time"][:first.n_steps])

    second = solve(scene, output=part, stop=stop_after(1), resume=True)
    assert second.status == "interrupted" and second.n_steps > first.n_steps
    np.testing.assert_array_equal(second["time"], whole["time"][:second.n_steps])
    # steps after the restart (a killed process may have written them) are dropped on resume
    third = solve(scene, output=part, resume=True)
    assert third.status == "success"
    for k in whole.keys():
        np.testing.assert_array_equal(third[k], whole[k], err_msg=k)
    assert_same_file(full, part)


def test_resume_refuses_a_changed_scene_and_a_finished_run(tmp_path):
    path = tmp_path / "r.h5"
    scene = dynamic_scene()
    solve(scene, output=path, stop=stop_after(1))
    changed = scene.set("materials.steel.E", 2.0e11)
    with pytest.raises(SceneError, match=r"differs .* at materials\.steel\.E;"):
        solve(changed, output=path, resume=True)
    with pytest.raises(SceneError, match="modal analysis"):
        d = two_link_dict()
        d["analysis"] = {"kind": "modal"}
        solve(load_scene(d), output=path, resume=True)
    # Newton's controls may change (a failed run goes on with more cuts, say)
    assert set(RESUME_MAY_CHANGE) >= {"tolerance", "max_cuts"}
    _check_resumable(dynamic_scene(max_cuts=6, tolerance=1e-10), path)
    with pytest.raises(SceneError, match=r"at analysis\.dt;"):
        _check_resumable(dynamic_scene(dt=5e-4), path)
    assert solve(scene, output=path, resume=True).status == "success"
    with pytest.raises(SceneError, match="finished run"):
        solve(scene, output=path, resume=True)
    with pytest.raises(SceneError, match="cannot read"):
        solve(scene, output=tmp_path / "none.h5", resume=True)


def long_scene_file(tmp_path):
    """The two links for 0.4 s in steps of 1 ms: 100 chunks of 2 stored steps (the program of the
    other tests: t_end only sets the number of chunks the host runs)."""
    d = two_link_dict()
    d["analysis"].update(t_end=0.4)
    path = tmp_path / "scene.toml"
    path.write_text(load_scene(d).to_toml())
    return path


def test_sigint_stops_a_command_line_run_with_its_summary(tmp_path):
    """A real process and a real signal, sent once the run reports its first chunk; the stop comes
    at the end of a later chunk, with exit status 130, the summary and no traceback."""
    scene_file, out = long_scene_file(tmp_path), tmp_path / "r.h5"
    env = dict(os.environ, PYTHONPATH=str(shared.ROOT))
    p = subprocess.Popen([sys.executable, "-m", "beamjax.cli", "run", str(scene_file), "-o", str(out)],
                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in p.stderr:  # the first chunk has run: its restart is in the file
        if line.startswith("t = "):
            break
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    assert "Traceback" not in stderr and "SIGINT: stopping after the current chunk" in stderr
    assert "solve: interrupted: stopped at t = " in stdout and "--resume" in stdout
    stopped = read_results(out)
    assert stopped.status == "interrupted" and 1 < stopped.n_steps < 201


def test_sigterm_stops_and_the_command_line_resumes(tmp_path, monkeypatch, capsys):
    """SIGTERM (here sent by the run to itself after its first chunk) ends the run after the
    current chunk with exit status 143; ``--resume`` then finishes it."""
    scene_file, out = long_scene_file(tmp_path), tmp_path / "r.h5"
    report = cli._ProgressLine.__call__
    sent = []

    def progress(self, p):
        report(self, p)
        if p.phase == "running" and p.steps and not sent:
            sent.append(os.kill(os.getpid(), signal.SIGTERM))

    monkeypatch.setattr(cli._ProgressLine, "__call__", progress)
    assert cli.main(["run", str(scene_file), "-o", str(out)]) == 143
    captured = capsys.readouterr()
    assert "SIGTERM: stopping after the current chunk" in captured.err
    assert "solve: interrupted: stopped at t = 0.004 of 0.4 after 2 of 200" in captured.out
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # the handlers are restored
    monkeypatch.undo()
    assert cli.main(["run", str(scene_file), "-o", str(out), "--resume", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "solve: success: integrated 400 steps" in captured.out
    back = read_results(out)
    assert back.n_steps == 201 and back.status == "success"
    np.testing.assert_allclose(back["time"][[2, -1]], [0.004, 0.4], rtol=1e-12)
