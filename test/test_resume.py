"""Crash-safe learning: SIGKILL at random moments + resume = the Q-table of a run never killed, bit for bit;
kills during saves leave one consistent artefact; no worse policy replaces a better one; modes follow the umask.

Kill moments are random (seeded per test run and printed); a kill is only sent once the process has
written a checkpoint beyond the last one, so it lands while learning, not during interpreter start-up.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rlga_ros.core import artifacts, checkpoint

LEARN = [sys.executable, "-m", "rlga_ros.cli", "learn"]
RUN = ["--seed", "3", "--budget-minutes", "8", "--checkpoint-every", "100", "--no-plot"]  # 1600 steps


def _rng(request) -> random.Random:
    seed = random.SystemRandom().randrange(2**32)
    sys.stdout.write(f"\n{request.node.name}: kill-moment seed {seed}\n")
    return random.Random(seed)


def _commands(out: Path) -> int:
    try:
        return json.loads((out / checkpoint.NAME).read_text())["commands"]
    except (OSError, ValueError, KeyError):
        return -1


HANG_GUARD_S = 600  # not a speed bound: only ends a test that would otherwise hang


def _kill_while_learning(cmd, out: Path, rng: random.Random, env=None, max_delay=0.4, kill=None) -> bool:
    """Start ``cmd``; once it has written a new checkpoint, SIGKILL it after a random delay. True if it was
    killed (it had not finished)."""
    before = _commands(out)
    log = out.parent / f"{out.name}.log"
    with open(log, "ab") as f:
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
    t0 = time.monotonic()
    while p.poll() is None and _commands(out) <= before:
        assert time.monotonic() - t0 < HANG_GUARD_S, f"no checkpoint written: {log.read_text()[-3000:]}"
        time.sleep(0.005)
    time.sleep(rng.uniform(0.0, max_delay))
    alive = p.poll() is None
    (kill or (lambda q: q.kill()))(p)
    p.wait()
    assert alive or p.returncode in (0, 3), log.read_text()[-3000:]
    return alive


def test_sigkill_at_random_moments_then_resume_is_bit_identical(tmp_path, request):
    rng = _rng(request)
    ref = tmp_path / "ref"
    subprocess.run(LEARN + RUN + ["--out", str(ref)], check=False, capture_output=True)
    q_ref = artifacts.load(ref).q
    out = tmp_path / "killed"
    kills = 0
    cmd = LEARN + RUN + ["--out", str(out)]
    for _ in range(4):
        kills += _kill_while_learning(cmd, out, rng)
        if _commands(out) >= 0:
            cmd = LEARN + ["--resume", str(out)]
    assert kills >= 1
    done = subprocess.run(LEARN + ["--resume", str(out)], capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert done.returncode in (0, 3), done.stderr
    art = artifacts.load(out)
    assert np.array_equal(art.q, q_ref), f"max |dQ| = {np.abs(art.q - q_ref).max()}"
    assert art.meta["result"] == {
        **artifacts.load(ref).meta["result"],
        "wall_seconds": art.meta["result"]["wall_seconds"],
    }
    assert json.loads((out / checkpoint.NAME).read_text())["finished"]
    again = subprocess.run(LEARN + ["--resume", str(out)], capture_output=True, text=True)
    assert "already finished" in again.stdout and again.returncode == done.returncode


def test_resume_refuses_a_changed_run(tmp_path):
    out = tmp_path / "run"
    p = subprocess.run(
        LEARN + ["--seed", "3", "--budget-minutes", "2", "--checkpoint-every", "150", "--no-plot", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 3, p.stderr
    doc = json.loads((out / checkpoint.NAME).read_text())
    doc["finished"] = False
    doc["commands"] = 150
    doc["digest"] = checkpoint.read(out)["digest"]  # the finished state's digests at command 150: wrong
    (out / checkpoint.NAME).write_text(json.dumps(doc))
    bad = subprocess.run(LEARN + ["--resume", str(out)], capture_output=True, text=True)
    assert bad.returncode == 2
    assert "differs from the checkpoint at command 150" in bad.stderr and "learner.q" in bad.stderr, bad.stderr
    doc["config"]["ttd"]["beta"] = "x"
    (out / checkpoint.NAME).write_text(json.dumps(doc))
    bad = subprocess.run(LEARN + ["--resume", str(out)], capture_output=True, text=True)
    assert bad.returncode == 2 and "checkpoint.json" in bad.stderr and "ttd.beta" in bad.stderr, bad.stderr
    none = subprocess.run(LEARN + ["--resume", str(tmp_path / "nothing")], capture_output=True, text=True)
    assert none.returncode == 2 and "no checkpoint" in none.stderr
    mixed = subprocess.run(LEARN + ["--resume", str(out), "--seed", "5"], capture_output=True, text=True)
    assert mixed.returncode == 2 and "--seed" in mixed.stderr


# -- saves -------------------------------------------------------------------------------------------

_SAVER = r"""
import sys, numpy as np
from rlga_ros.core import artifacts
out, k = sys.argv[1], 0
som = sys.argv[2]
while True:
    k += 1
    q = np.full((220, 9), -float(k)); q[:, k % 9] = 0.0
    meta = {"n_states": 220, "n_actions": 9, "marker": k, "result": {"converged": False, "checks": []}}
    artifacts.save(out, {"q": q, "policy": np.argmax(q, axis=1), "marker": np.array([k])}, meta, som_file=som,
                   extra_files={"metrics.json": (str(k) + "\n").encode()})
    print(k, flush=True)
"""


def test_kills_during_saves_never_leave_a_mix(tmp_path, request, som_file):
    """A process saving in a loop, SIGKILLed at random moments: every time the directory loads, as one save."""
    rng = _rng(request)
    out = tmp_path / "art"
    script = tmp_path / "saver.py"
    script.write_text(_SAVER)
    seen_temps = 0
    for _ in range(25):
        p = subprocess.Popen(
            [sys.executable, str(script), str(out), som_file], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        p.stdout.readline()  # one save done: the next ones are under way
        time.sleep(rng.uniform(0.0, 0.05))
        p.send_signal(signal.SIGKILL)
        p.communicate()
        seen_temps += sum(1 for f in out.iterdir() if f.name.endswith(".tmp"))
        art = artifacts.load(out)
        k = int(art.meta["marker"])
        assert int(art.arrays["marker"][0]) == k and art.q[0, k % 9] == 0.0 and art.q[0, (k + 1) % 9] == -k
        files = artifacts.committed_files(out)
        assert files["metrics.json"].read_text() == f"{k}\n"
    sys.stdout.write(f"\ntemporaries seen after kills: {seen_temps}\n")
    artifacts.save(
        out,
        {"q": np.zeros((220, 9)), "policy": np.zeros(220, dtype=np.int64)},
        {"n_states": 220, "n_actions": 9, "result": {"converged": False, "checks": []}},
        som_file=som_file,
    )
    assert not [f.name for f in out.iterdir() if f.name.startswith(".")]
    assert not (out / "metrics.json").exists()  # it belonged to the replaced save


def test_a_mix_of_two_saves_is_detected(tmp_path, policy_dir):
    import shutil

    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(policy_dir, a)
    shutil.copytree(policy_dir, b)
    art = artifacts.load(a)
    q = art.q.copy()
    q[0, 0] -= 1.0
    artifacts.save(b, {**art.arrays, "q": q}, art.meta, som_file=art.som_path, overwrite=True)
    shutil.copy(b / "policy.npz", a / "policy.npz")  # a's meta, b's policy
    with pytest.raises(artifacts.ArtifactError, match="policy.npz: does not match manifest.json"):
        artifacts.load(a)


def _converged_meta(meta: dict) -> dict:
    return {
        **meta,
        "result": {
            **meta["result"],
            "converged": True,
            "checks": [{"robot_steps": 1, "minutes": 0.0, "proper_steps": 2000, "converged": True}],
        },
    }


def test_no_worse_policy_replaces_a_converged_one(tmp_path, policy_dir):
    import shutil

    out = tmp_path / "conv"
    shutil.copytree(policy_dir, out)
    art = artifacts.load(out)
    artifacts.save(out, art.arrays, _converged_meta(art.meta), som_file=art.som_path, overwrite=True)
    before = (out / "policy.npz").read_bytes()
    # a fresh learner in that directory: refused before it learns anything, the policy untouched
    p = subprocess.run(
        LEARN + ["--seed", "3", "--budget-minutes", "1", "--no-plot", "--out", str(out)], capture_output=True, text=True
    )
    assert p.returncode == 2 and "holds a converged policy" in p.stderr and "--overwrite" in p.stderr, p.stderr
    assert (out / "policy.npz").read_bytes() == before
    with pytest.raises(artifacts.ArtifactRefused, match="holds a converged policy"):
        artifacts.save(out, art.arrays, {**art.meta, "run_id": "another run"}, som_file=art.som_path)
    assert artifacts.load(out).meta["result"]["converged"]
    # a later state of the same run, or a converged one, or asked for: allowed
    later = {**art.meta, "result": {**art.meta["result"], "learning_steps": 10**6}}
    artifacts.save(out, art.arrays, later, som_file=art.som_path)
    p = subprocess.run(
        LEARN + ["--seed", "3", "--budget-minutes", "1", "--no-plot", "--out", str(out), "--overwrite"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 3 and "did NOT converge" in p.stderr, p.stderr
    assert not artifacts.load(out).meta["result"]["converged"]


@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_file_modes_follow_the_umask(tmp_path, umask, mode):
    out = tmp_path / "run"
    code = (
        "import os, sys; os.umask(%d); from rlga_ros.cli import main; "
        "sys.exit(main(['learn', '--seed', '3', '--budget-minutes', '0.5', '--out', %r]))" % (umask, str(out))
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 3, p.stderr
    names = [
        "policy.npz",
        "meta.json",
        "som.npz",
        "metrics.json",
        "negatives.csv",
        "manifest.json",
        "checkpoint.json",
        "trajectory_test.png",
    ]
    assert {n: oct(os.stat(out / n).st_mode & 0o777) for n in names} == {n: oct(mode) for n in names}


# -- through the node graph ----------------------------------------------------------------------------


def _children(pid: int) -> list[int]:
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    kids.append(int(d.name))
            except (OSError, IndexError, ValueError):
                pass
    return kids


def test_graph_killed_and_resumed_matches_headless(tmp_path, request, domain_allocator, som_file):
    """SIGKILL of the whole lock-step graph (launcher, sim, encoder, learner) at a random moment, twice; `rlga
    launch learn --resume` continues (learner and sim re-executed headless and verified): the headless Q-table.

    Each graph gets its own ROS domain: DDS keeps a SIGKILLed participant's endpoints until its lease runs
    out, and a lock-step command sent to the dead sim's reader is lost (docs/LEARNING.md)."""
    pytest.importorskip("rclpy")
    import ros_helpers

    from rlga_ros.core.config import load_learning_config
    from rlga_ros.core.learning import build_run

    rng = _rng(request)
    params = tmp_path / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n"
        f"    som: {som_file}\n"
        "    checkpoint_every: 150\n"
        "    convergence:\n      budget_minutes: 4.0\n      check_every_steps: 200\n"
    )
    out = tmp_path / "out"
    launch = [
        sys.executable,
        "-m",
        "rlga_ros.cli",
        "launch",
        "learn",
        "--mode",
        "lockstep",
        "--params-file",
        str(params),
    ]

    def kill_all(p):
        victims = [p.pid, *_children(p.pid)]
        for pid in victims:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    cmd = launch + ["--seed", "4", "--out", str(out)]
    kills = 0
    for _ in range(2):
        env = ros_helpers.subprocess_env(domain_allocator.next())
        kills += _kill_while_learning(cmd, out, rng, env=env, max_delay=1.0, kill=kill_all)
        cmd = launch + ["--resume", str(out)]
    assert kills >= 1
    done = subprocess.run(
        cmd,
        env=ros_helpers.subprocess_env(domain_allocator.next()),
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
    )
    assert done.returncode in (0, 3), done.stdout[-4000:] + done.stderr[-2000:]
    sys.stdout.write(
        "\n".join(
            ln[:220] for ln in done.stdout.splitlines() if "resumed" in ln or "bit for bit" in ln or "saved" in ln
        )
        + "\n"
    )
    if kills and "resumed from" in done.stdout:
        assert "continuing bit for bit" in done.stdout, done.stdout[-4000:]

    cfg = load_learning_config(
        [], {"som": som_file, "convergence.budget_minutes": 4.0, "convergence.check_every_steps": 200}
    )
    run = build_run(cfg, 4)
    run.run()
    art = artifacts.load(out)
    assert art.meta["result"]["learning_steps"] == run.session.robot_steps == 800
    assert np.array_equal(art.q, run.learner.q), f"max |dQ| = {np.abs(art.q - run.learner.q).max()}"
    assert art.arrays["negative_flags"].tolist() == list(run.session.negative_flags)


def test_a_stopped_fresh_learner_node_keeps_the_converged_policy(tmp_path, run_node, som_file):
    """The issue's case: a fresh learner in a directory holding a converged policy, stopped: the policy stays.
    The same run may start (its saves are refused until it catches up); another run is refused at start."""
    pytest.importorskip("rclpy")
    import ros_helpers

    from rlga_ros.core.config import load_learning_config
    from rlga_ros.core.learning import build_run

    out = tmp_path / "out"
    run = build_run(load_learning_config([], {"som": som_file}), 3)
    meta = _converged_meta(run.meta())  # as if this run had converged after 4000 steps
    meta["result"]["learning_steps"] = 4000
    artifacts.save(out, run.arrays(), meta, som_file=run.som_path)
    before = (out / "policy.npz").read_bytes()
    same = run_node(
        ros_helpers.node_args(
            "learner", "-p", f"som:={som_file}", "-p", "seed:=3", "-p", f"out_dir:={out}", "-p", "save_every_s:=0.0"
        ),
        grace=20,
    )
    assert ros_helpers.wait_for_log(same, "RLGA_READY", timeout=30), same.read_log()
    ros_helpers.stop_process(same, grace=20)
    assert "holds a converged policy" in same.read_log() and "of this same run; refusing" in same.read_log(), (
        same.read_log()
    )
    assert (out / "policy.npz").read_bytes() == before and artifacts.load(out).meta["result"]["converged"]
    other = run_node(
        ros_helpers.node_args("learner", "-p", f"som:={som_file}", "-p", "seed:=5", "-p", f"out_dir:={out}")
    )
    assert other.wait(timeout=60) == 2
    assert "out_dir:" in other.read_log() and "holds a converged policy" in other.read_log(), other.read_log()
    assert (out / "policy.npz").read_bytes() == before


def test_a_manifest_cannot_point_outside_its_directory(tmp_path, policy_dir):
    import shutil

    d = tmp_path / "a"
    shutil.copytree(policy_dir, d)
    m = json.loads((d / "manifest.json").read_text())
    outside = tmp_path / "outside.npz"
    shutil.copy(d / "policy.npz", outside)
    (d / "policy.npz").write_bytes(b"x")
    m["pending"] = {"policy.npz": "../outside.npz"}
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(artifacts.ArtifactError, match="plain names"):
        artifacts.load(d)
    artifacts.recover(d)  # a save's recovery moves nothing in from outside
    assert outside.exists() and (d / "policy.npz").read_bytes() == b"x"


def test_launch_resume_of_a_finished_run_gives_its_verdict_without_a_graph(tmp_path, capsys, domain_allocator):
    """`rlga launch learn --resume DIR` of a run that already ended answers as `rlga learn --resume DIR` does
    (its learning verdict, 'nothing to resume') instead of starting a graph whose learner then refuses
    (exit 2): a graph fast enough to finish before a kill must not turn a resume into an error."""
    from rlga_ros.cli import main

    out = tmp_path / "done"
    subprocess.run(LEARN + RUN + ["--out", str(out)], capture_output=True)
    doc = json.loads((out / checkpoint.NAME).read_text())
    assert doc["finished"]
    want = 0 if doc.get("converged") else 3
    assert main(["learn", "--resume", str(out)]) == want
    headless = capsys.readouterr().out
    assert main(["launch", "learn", "--resume", str(out), "--domain-id", str(domain_allocator.next())]) == want
    graph = capsys.readouterr().out
    assert "nothing to resume" in graph and "[launch] learn" not in graph, graph
    assert headless.strip() in graph


def test_launch_resume_reads_the_checkpoint_once(tmp_path, monkeypatch, domain_allocator):
    """`rlga launch learn --resume DIR` reads DIR's checkpoint once: the finished check and the nodes'
    arguments (seed 7 and DIR from it, the sim re-executing it) come from the same document."""
    import argparse

    from rlga_ros import launcher

    doc = {"format": checkpoint.FORMAT, "version": checkpoint.VERSION, "config": {}, "seed": 7, "commands": 5}
    doc.update(digest={}, som_sha256="0" * 64, finished=False)
    (tmp_path / checkpoint.NAME).write_text(json.dumps(doc))
    reads, started = [], []
    real_read = checkpoint.read

    def counted(directory):
        reads.append(directory)
        return real_read(directory)

    class Started(Exception):
        pass

    def spawn(cmds, *_args, **_kw):
        started.append(cmds)
        raise Started

    monkeypatch.setattr(checkpoint, "read", counted)
    monkeypatch.setattr(launcher, "spawn", spawn)
    p = argparse.ArgumentParser()
    launcher.add_arguments(p)
    with pytest.raises(Started):
        launcher.run(p.parse_args(["learn", "--resume", str(tmp_path), "--domain-id", str(domain_allocator.next())]))
    assert len(reads) == 1, reads
    (cmds,) = started
    assert "seed:=7" in cmds["learner"] and f"out_dir:={tmp_path.resolve()}" in cmds["learner"]
    assert f"resume:={tmp_path.resolve()}" in cmds["sim"]
