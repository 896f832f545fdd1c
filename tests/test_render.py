"""Watching a policy fly (codesign_core.reporting.render): the recording is the environment's episode, the
interpolation flies straight legs at cruise speed, and the animation files are what they claim to be."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec, episode_seeds
from codesign_core.evaluation.episode_recorder import (
    CLAIMED,
    EXPIRED,
    OPEN,
    SERVED,
    episode_instance_seed,
    frame_times,
    interpolate,
    record_episode,
)
from codesign_core.evaluation.harness import evaluate_chunk
from codesign_core.evaluation.heuristics import make_heuristic
from codesign_core.reporting.render import MP4_MISSING, render_episode, render_side_by_side
from codesign_core.vocabulary import Scale

TALENTS = np.array([9.4, 33.0, 3.0])
SMALL = EnvSpec(InstanceSpec(12, 2))


def _recording(policy: str = "nearest", spec: EnvSpec = SMALL, seed: int = 5, talents=TALENTS):
    return record_episode(make_heuristic(policy, 0), spec, talents, seed)


def _frames(path: Path) -> list[bytes]:
    with Image.open(path) as image:
        return [frame.convert("RGB").tobytes() for frame in ImageSequence.Iterator(image)]


@pytest.mark.parametrize("policy", ["nearest", "edf", "feas-rnd"])
def test_recording_matches_an_independent_replay_of_the_core(policy):
    """Every decision instant of the recording is the core's: clock, decider, action, where each UAV is and
    is bound for, range, capacity, task outcomes; the final completion is ``n_success / N``."""
    rec = _recording(policy)
    core = BatchedMRTAFlood(SMALL, 1)
    core.reset(np.array([5]), TALENTS)
    act = make_heuristic(policy, 0)
    k = 0
    while not core.done[0]:
        t = float(core.time_h[0])
        assert rec.time_h[k] == t and rec.decider[k] == core.decider[0]
        np.testing.assert_array_equal(rec.uav_dest_xy_km[k], core.uav_xy_km[0])
        np.testing.assert_array_equal(rec.uav_free_h[k], core.uav_free_h[0])
        np.testing.assert_array_equal(rec.uav_range_km[k], core.uav_range_km[0])
        np.testing.assert_array_equal(rec.uav_capacity[k], core.uav_capacity[0])
        state = interpolate(rec, [t])
        landed = rec.uav_arrive_h[k] <= t  # not in flight: the core's position is where the UAV is
        np.testing.assert_allclose(state.uav_xy_km[0][landed], core.uav_xy_km[0][landed], atol=1e-12)
        np.testing.assert_allclose(state.uav_xy_km[0], rec.uav_xy_km[k], atol=1e-12)
        # the deciding UAV is where the core has it
        np.testing.assert_allclose(state.uav_xy_km[0, rec.decider[k]], core.uav_xy_km[0, core.decider[0]], atol=1e-12)
        # the task states drawn at a decision instant are the core's, with the claims of the decisions
        # still to come at the same instant (the drawing shows the clock time after all of them)
        expected = rec.task_state[k].copy()
        later = np.flatnonzero((rec.time_h == t) & (np.arange(rec.n_decisions) >= k) & (rec.action > 0))
        expected[rec.action[later] - 1] = CLAIMED
        np.testing.assert_array_equal(state.task_state[0], expected)
        assert rec.completion_rate[k] == core.n_success[0] / SMALL.n_tasks
        action = act(core)
        assert rec.action[k] == action[0]
        core.step(action)
        k += 1
    assert k == rec.n_decisions > 0
    assert rec.n_success == core.n_success[0] and rec.completion == core.n_success[0] / SMALL.n_tasks
    np.testing.assert_array_equal(rec.task_outcome, core.task_outcome[0])
    end = interpolate(rec, [rec.last_h])
    assert end.completion_rate[0] == rec.completion and end.n_served[0] == rec.n_success
    assert rec.end_h <= rec.last_h and rec.time_h[-1] <= rec.end_h


def test_interpolated_positions_fly_straight_at_cruise_speed():
    """Between departure and arrival a UAV is on the segment to its destination, at speed x elapsed time
    from where it left; a UAV charging at the depot is at the depot; range and load stay in bounds."""
    rec = _recording("nearest", EnvSpec(InstanceSpec(20, 3)), seed=11)
    times = np.random.default_rng(0).uniform(0.0, rec.last_h, 400)
    state = interpolate(rec, times)
    speed = rec.talents[1]
    checked = 0
    for f, t in enumerate(times):
        for u in range(rec.n_uavs):
            legs = np.flatnonzero((rec.decider == u) & (rec.time_h <= t))
            if legs.size == 0:
                np.testing.assert_allclose(state.uav_xy_km[f, u], rec.depot_xy_km)
                continue
            k = legs[-1]
            a, b, p = rec.depart_xy_km[k], rec.dest_xy_km[k], state.uav_xy_km[f, u]
            length = np.linalg.norm(b - a)
            assert np.linalg.norm(p - a) + np.linalg.norm(b - p) == pytest.approx(length, abs=1e-9)
            if t < rec.arrive_h[k]:
                assert state.uav_flying[f, u]
                assert np.linalg.norm(p - a) == pytest.approx(speed * (t - rec.time_h[k]), abs=1e-9)
                np.testing.assert_allclose(state.uav_target_xy_km[f, u], b)
                checked += 1
            else:
                np.testing.assert_allclose(p, b, atol=1e-12)
            if state.uav_charging[f, u]:
                np.testing.assert_allclose(p, rec.depot_xy_km, atol=1e-12)
    assert checked > 50  # the random times do catch UAVs in flight
    assert (state.uav_range_km >= -1e-9).all() and (state.uav_range_km <= rec.talents[0] + 1e-9).all()
    assert (state.uav_load >= 0).all() and (state.uav_load <= rec.talents[2]).all()
    assert state.uav_charging.any()


def test_task_states_follow_the_clock():
    """Open until claimed, claimed until reached, then served (and counted); unclaimed past the deadline:
    missed. The completion rate never falls."""
    rec = _recording("edf")
    times = frame_times(rec, 60)
    state = interpolate(rec, times)
    for j in range(rec.n_tasks):
        claim, arrival, deadline = rec.task_claim_h[j], rec.task_arrival_h[j], rec.deadline_h[j]
        for f, t in enumerate(times):
            expected = (SERVED if arrival <= t else CLAIMED if claim <= t else
                        EXPIRED if np.isnan(claim) and deadline < t else OPEN)
            assert state.task_state[f, j] == expected
    assert (np.diff(state.completion_rate) >= 0).all()
    np.testing.assert_allclose(state.minutes_left[0], rec.deadline_h * 60.0)


def test_frame_times_are_evenly_spaced_over_the_episode():
    rec = _recording()
    times = frame_times(rec, 25)
    assert times.shape == (25,) and times[0] == 0.0 and times[-1] == rec.last_h
    np.testing.assert_allclose(np.diff(times), rec.last_h / 24)
    for bad in (1, 0, 2.5, True, 10**6):
        with pytest.raises(ValueError, match="n_frames"):
            frame_times(rec, bad)


def test_render_seed_is_the_first_evaluation_episode():
    """``render --seed N`` plays the instance of the first evaluation row of master seed N, and a
    deterministic policy scores there what evaluation scored (evaluation plays a batch of 4)."""
    scale = Scale(12, 2)
    seeds = episode_seeds(7, scale.n_tasks, 4, "dev")
    assert episode_instance_seed(7, scale) == seeds[0]
    row = evaluate_chunk("nearest", scale, TALENTS, seeds).iloc[0]
    rec = _recording("nearest", SMALL, seed=int(seeds[0]))
    assert rec.n_success == row["n_success"]


def test_gif_of_a_50x5_nearest_episode_has_distinct_frames(tmp_path):
    """At least 20 distinct frames, and the map itself (not only the clock) changes between them."""
    out = render_episode("nearest", "fixed:9.4,33,3", "50x5", 0, tmp_path / "nearest.gif", n_frames=30, fps=10)
    assert out == tmp_path / "nearest.gif" and out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert out.stat().st_size < 20 * 2**20
    frames = _frames(out)
    assert len(set(frames)) >= 20
    with Image.open(out) as image:
        width, height = image.size
        assert (width, height) == (480, 512)
        maps = set()
        for frame in ImageSequence.Iterator(image):  # the axes area, below the titles and above the legend
            maps.add(hashlib.sha256(frame.convert("RGB").crop((0, 64, width, 438)).tobytes()).hexdigest())
    assert len(maps) >= 20
    assert [p.name for p in tmp_path.iterdir()] == ["nearest.gif"]  # no temporary file left behind


@pytest.mark.parametrize("name", ["episode.avi", "episode.png", "episode", "episode.gif.txt"])
def test_unknown_extension_is_refused_before_playing(tmp_path, name):
    with pytest.raises(ValueError) as error:
        render_episode("nearest", TALENTS, "12x2", 0, tmp_path / name)
    assert "use .gif or .mp4" in str(error.value) and "\n" not in str(error.value)
    assert list(tmp_path.iterdir()) == []


def test_bad_arguments_are_refused(tmp_path):
    out = tmp_path / "e.gif"
    with pytest.raises(ValueError, match="fps"):
        render_episode("nearest", TALENTS, "12x2", 0, out, fps=0)
    with pytest.raises(ValueError, match="n_frames"):
        render_episode("nearest", TALENTS, "12x2", 0, out, n_frames=1)
    with pytest.raises(ValueError, match="needs talents"):
        render_episode("nearest", None, "12x2", 0, out)
    with pytest.raises(ValueError, match="one scale"):
        render_episode("nearest", TALENTS, "12x2,20x2", 0, out)
    with pytest.raises(ValueError, match="unknown policy 'greedy'"):
        render_episode("greedy", TALENTS, "12x2", 0, out)
    assert not out.exists()


def test_mp4_without_imageio_ffmpeg_is_refused_with_the_install_hint(tmp_path, monkeypatch):
    """Runs whether or not imageio-ffmpeg is installed: its import is made to fail."""
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # ``import imageio_ffmpeg`` raises ImportError
    with pytest.raises(ValueError) as error:
        render_episode("nearest", TALENTS, "12x2", 0, tmp_path / "episode.mp4")
    assert str(error.value) == MP4_MISSING and "imageio-ffmpeg" in str(error.value)
    assert list(tmp_path.iterdir()) == []


def test_mp4_frames_reach_the_encoder_with_a_stand_in_writer(tmp_path, monkeypatch):
    """The MP4 path without ffmpeg: a stand-in ``imageio_ffmpeg.write_frames`` receives every frame at the
    frame size, and the file it writes is moved into place atomically."""
    import types

    received: dict = {"frames": []}

    def write_frames(path, size, **kwargs):
        received.update(size=size, kwargs=kwargs)
        try:  # as imageio-ffmpeg's: send(None) runs to the first yield, each frame is sent to a yield
            while True:
                received["frames"].append((yield))
        finally:
            Path(path).write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"".join(received["frames"])[:64])

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", types.SimpleNamespace(write_frames=write_frames))
    out = render_episode("nearest", TALENTS, "12x2", 0, tmp_path / "episode.mp4", n_frames=5, fps=8)
    assert received["size"] == (480, 512) and received["kwargs"]["fps"] == 8.0
    assert ["-f", "mp4"] == received["kwargs"]["output_params"]
    assert len(received["frames"]) == 5 and all(len(f) == 480 * 512 * 3 for f in received["frames"])
    assert out.read_bytes()[4:8] == b"ftyp" and [p.name for p in tmp_path.iterdir()] == ["episode.mp4"]


def test_mp4_is_written_needs_imageio_ffmpeg(tmp_path):
    """Skipped (reported by pytest -ra) where the imageio-ffmpeg package is not installed."""
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="imageio-ffmpeg is not installed")
    out = render_episode("nearest", TALENTS, "12x2", 0, tmp_path / "episode.mp4", n_frames=8, fps=8)
    assert out.read_bytes()[4:8] == b"ftyp"
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 8


def test_side_by_side_shows_two_policies_on_one_clock(tmp_path):
    out = render_side_by_side("nearest", "edf", TALENTS, "12x2", 3, tmp_path / "pair.gif", n_frames=6)
    with Image.open(out) as image:
        assert image.size == (960, 512) and image.n_frames >= 2


def test_a_trained_policy_flies_its_own_talents(tmp_path):
    """A training folder renders; its pinned talents are flown, not the ones given."""
    torch = pytest.importorskip("torch")
    from codesign_core.config import TrainingConfig
    from codesign_core.evaluation.episode_recorder import make_actor
    from codesign_core.policy.network import ActorCritic, PolicyConfig

    settings = TrainingConfig(network={"width": 8, "moments": 1, "hops": 0, "encoder_layers": 1})
    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig.from_network(settings.network))
    state = {"kind": "codesign_checkpoint", "updates": 1, "num_timesteps": 64,
             "policy": {f"net.{k}": v for k, v in net.state_dict().items()},
             "optimizer": {"state": {}, "param_groups": []}, "settings": settings.model_dump(mode="json"),
             "codesign": False, "pinned_talents": [8.0, 30.0, 2.0], "boundary": {}}
    folder = tmp_path / "tiny"
    (folder / "checkpoints").mkdir(parents=True)
    torch.save(state, folder / "checkpoints" / "update_000001.pt")
    act, talents, label = make_actor(str(folder), SMALL, TALENTS, 5)
    np.testing.assert_array_equal(talents, [8.0, 30.0, 2.0])
    assert label == "tiny"
    rec = record_episode(act, SMALL, talents, 5)
    np.testing.assert_array_equal(rec.talents, [8.0, 30.0, 2.0])
    out = render_episode(str(folder), TALENTS, "12x2", 0, tmp_path / "tiny.gif", n_frames=4)
    assert out.is_file()


def test_render_imports_neither_prefect_nor_ray_nor_pyplot(tmp_path):
    """``codesign_core`` stays free of the orchestration; drawing uses the Agg canvas, no global backend."""
    code = ("import sys; from codesign_core.reporting.render import render_episode; "
            f"render_episode('nearest', [9.4, 33, 3], '12x2', 0, {str(tmp_path / 'e.gif')!r}, n_frames=3); "
            "print(sorted(m for m in ('prefect', 'ray', 'matplotlib.pyplot') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert result.stdout.strip() == "[]"


def test_an_episode_without_any_reachable_task_records_no_decision(tmp_path):
    """Range too short for any task: the core's no-op ends the episode at t = 0; it still animates."""
    rec = _recording("nearest", talents=[0.01, 33.0, 3.0])
    assert rec.n_decisions == 0 and rec.n_success == 0 and rec.last_h == 0.0
    state = interpolate(rec, frame_times(rec, 3))
    np.testing.assert_allclose(state.uav_xy_km, np.broadcast_to(rec.depot_xy_km, (3, 2, 2)))
    assert (state.task_state == OPEN).all()
    out = render_episode("nearest", [0.01, 33.0, 3.0], "12x2", 0, tmp_path / "idle.gif", n_frames=3)
    assert out.is_file()


def test_render_command_writes_an_animation_and_keeps_an_existing_file(tmp_path, capsys):
    from codesign_cli.app import main

    out = tmp_path / "nearest.gif"
    args = ["render", "--policy", "nearest", "--talents", "fixed:9.4,33,3", "--scales", "12x2", "--frames", "20",
            "--out", str(out)]
    assert main(args) == 0 and out.is_file()
    before = out.read_bytes()
    assert main([*args, "--versus", "edf"]) == 2  # OUT exists: refused, untouched
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before
    assert main([*args, "--versus", "edf", "--force"]) == 0 and out.read_bytes() != before
    assert main(["render", "--policy", "nearest", "--scales", "12x2", "--out", str(tmp_path / "x.gif")]) == 2
    assert main(["render", "--policy", "nowhere/at/all", "--out", str(tmp_path / "y.gif")]) == 2
    assert not (tmp_path / "x.gif").exists() and not (tmp_path / "y.gif").exists()
