"""Watch a policy fly: animate a recorded MRTA-Flood episode as a GIF or an MP4.

The recording and the state at any clock time come from :mod:`codesign_core.evaluation.episode_recorder`.
:func:`render_episode` (and :func:`render_side_by_side`, two policies on the same instance) plays the episode,
draws evenly spaced frames with matplotlib's Agg canvas (no pyplot, so no global backend switch) and writes the
animation atomically.

Units: km, hours (h), km/h; the pictures show minutes. Shapes: K decisions, R UAVs, N tasks, F frames.
No Prefect, no Ray: this is part of ``codesign_core``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from codesign_core.errors import InputError
from codesign_core.evaluation.episode_recorder import (
    CLAIMED,
    MAX_FRAMES,
    OPEN,
    TASK_STATES,
    EpisodeRecording,
    FrameState,
    episode_instance_seed,
    interpolate,
    play_episode,
)
from codesign_core.evaluation.ortools_planner import PlannerConfig
from codesign_core.io import atomic_write
from codesign_core.vocabulary import Scale, parse_scales

#: colours of the task states (matplotlib's tab10 blue, orange, green, purple, red)
TASK_COLOURS: tuple[str, ...] = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#d62728")
FORMATS: tuple[str, ...] = (".gif", ".mp4")
MAX_FPS = 60.0
#: pixels per inch of the frames; the default figure is 6 x 6.4 in = 480 x 512 px (multiples of 16: no
#: rescaling by the H.264 encoder)
DPI = 80
#: above these team / task counts the UAV labels / deadline countdowns are left out (they would cover the map)
MAX_LABELLED_UAVS = 12
MAX_LABELLED_TASKS = 100
MP4_MISSING = "writing .mp4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); or write a .gif"

def _scale(scale: Scale | str) -> Scale:
    if isinstance(scale, Scale):
        return scale
    scales = parse_scales(str(scale))
    if len(scales) != 1:
        raise InputError(f"render needs one scale, got '{scale}'")
    return scales[0]


def _check_output(out: str | Path, fps: float, n_frames: int) -> Path:
    """Refuse, before any work, an unknown extension, an MP4 without imageio-ffmpeg, bad fps or frame counts."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"cannot write '{out.name}': unknown animation format '{suffix or '(none)'}'; "
                         "use .gif or .mp4")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise InputError(MP4_MISSING) from None
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not 0 < fps <= MAX_FPS:
        raise InputError(f"fps must be a number in (0, {MAX_FPS:g}], got {fps!r}")
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or not 2 <= n_frames <= MAX_FRAMES:
        raise InputError(f"n_frames must be an integer in [2, {MAX_FRAMES}], got {n_frames!r}")
    if out.exists() and not out.is_file():
        raise InputError(f"cannot write {out}: it exists and is not a regular file")
    return out


# ------------------------------------------------------------------------------------------------ drawing
class _Panel:
    """One recording drawn on one matplotlib axes; :meth:`draw` sets frame i's artists."""

    def __init__(self, ax, recording: EpisodeRecording, states: FrameState, label: str):
        from matplotlib.collections import LineCollection
        from matplotlib.patches import Circle

        self.ax, self.rec, self.states, self.label = ax, recording, states, label
        rec = recording
        area = rec.area_km
        ax.set_xlim(-0.15, area + 0.15)
        ax.set_ylim(-0.15, area + 0.15)
        ax.set_aspect("equal")
        ax.set_xlabel("km", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.2)
        depot = rec.depot_xy_km
        self.ring = Circle(depot, 0.22, fill=False, edgecolor="gold", linewidth=3, zorder=2)
        ax.add_patch(self.ring)
        ax.scatter([depot[0]], [depot[1]], marker="s", s=90, c="black", zorder=3)
        self.depot_text = ax.text(depot[0], depot[1] - 0.3, "", fontsize=7, ha="center", va="top", color="#8a6d00",
                                  zorder=6, fontweight="bold")
        self.tasks = ax.scatter(rec.task_xy_km[:, 0], rec.task_xy_km[:, 1], s=34, zorder=4, linewidths=0.5,
                                edgecolors="black")
        self.task_text = [ax.text(x + 0.07, y + 0.07, "", fontsize=5.5, color="#333333", zorder=5)
                          for x, y in rec.task_xy_km] if rec.n_tasks <= MAX_LABELLED_TASKS else []
        self.legs = LineCollection([], colors="#555555", linestyles="dashed", linewidths=0.8, zorder=3)
        ax.add_collection(self.legs)
        self.uavs = ax.scatter(np.full(rec.n_uavs, depot[0]), np.full(rec.n_uavs, depot[1]), marker="^", s=70,
                               c="black", edgecolors="white", linewidths=0.8, zorder=7)
        self.uav_text = [ax.text(0, 0, "", fontsize=6.5, zorder=8, color="black",
                                 bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7})
                         for _ in range(rec.n_uavs)] if rec.n_uavs <= MAX_LABELLED_UAVS else []
        self.title = ax.set_title("", fontsize=9)
        self.rgba = np.array([_rgba(c) for c in TASK_COLOURS])

    def draw(self, i: int) -> None:
        s, rec = self.states, self.rec
        state = s.task_state[i]
        colours = self.rgba[state].copy()
        live = (state == OPEN) | (state == CLAIMED)
        # urgency: an open task gets more opaque as its deadline nears (faint with >= 60 min left)
        urgency = np.clip(1.0 - s.minutes_left[i] / 60.0, 0.0, 1.0)
        colours[:, 3] = np.where(state == OPEN, 0.3 + 0.7 * urgency, 1.0)
        self.tasks.set_facecolors(colours)
        for j, text in enumerate(self.task_text):
            text.set_text(f"{s.minutes_left[i, j]:.0f}" if live[j] else "")
        xy = s.uav_xy_km[i]
        self.uavs.set_offsets(xy)
        charging = s.uav_charging[i]
        self.uavs.set_edgecolors(np.where(charging[:, None], _rgba("gold"), _rgba("white")))
        flying = s.uav_flying[i]
        self.legs.set_segments([np.stack([xy[u], s.uav_target_xy_km[i, u]]) for u in np.flatnonzero(flying)])
        depot = rec.depot_xy_km
        waiting = 0
        for u, text in enumerate(self.uav_text):
            words = f"U{u + 1} {s.uav_range_km[i, u]:.1f}km {s.uav_load[i, u]}/{int(rec.talents[2])}"
            if s.uav_at_depot[i, u] and not flying[u]:  # stack the labels of UAVs at the depot beside it
                text.set_position((depot[0] + 0.28, depot[1] + 0.28 - 0.25 * waiting))
                waiting += 1
            else:
                text.set_position((xy[u, 0] + 0.1, xy[u, 1] - 0.2))
            text.set_text(words + (" +" if charging[u] else ""))
        n_charging = int(charging.sum())
        self.ring.set_visible(n_charging > 0)
        self.depot_text.set_text(f"charging {n_charging}" if n_charging else "")
        talents = rec.talents
        self.title.set_text(f"{self.label}  (R {talents[0]:.3g} km, v {talents[1]:.3g} km/h, C {int(talents[2])})\n"
                            f"completion {s.completion_rate[i]:.0%}  ({s.n_served[i]}/{rec.n_tasks} served)")


def _rgba(colour) -> np.ndarray:
    from matplotlib.colors import to_rgba

    return np.array(to_rgba(colour))


def _legend_handles():
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], marker="o", linestyle="", markerfacecolor=c, markeredgecolor="black", markersize=6,
                      label=name) for name, c in zip(TASK_STATES, TASK_COLOURS, strict=True)]
    handles.append(Line2D([], [], marker="^", linestyle="", color="black", markersize=7,
                          label="UAV: range km, load/capacity"))
    handles.append(Line2D([], [], marker="s", linestyle="", color="black", markersize=6, label="depot"))
    handles.append(Line2D([], [], marker="o", linestyle="", markerfacecolor="none", markeredgecolor="gold",
                          markeredgewidth=2, markersize=9, label="recharging (+)"))
    return handles


def _frames(recordings: Sequence[EpisodeRecording], labels: Sequence[str], n_frames: int, dpi: int):
    """Yield the RGB frames (H, W, 3) uint8 of the recordings side by side on one shared clock."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    last = max(rec.last_h for rec in recordings)
    times = np.linspace(0.0, last, int(n_frames))
    fig = Figure(figsize=(6.0 * len(recordings), 6.4), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    axes = [fig.add_axes(((i + 0.1) / len(recordings), 0.14, 0.85 / len(recordings), 0.74))
            for i in range(len(recordings))]
    panels = [_Panel(ax, rec, interpolate(rec, times), label)
              for ax, rec, label in zip(axes, recordings, labels, strict=True)]
    fig.legend(handles=_legend_handles(), loc="lower center", ncol=4 if len(recordings) == 1 else 8, fontsize=7,
               frameon=False, handletextpad=0.3, columnspacing=1.0)
    clock = fig.text(0.5, 0.975, "", ha="center", va="top", fontsize=11, fontweight="bold")
    for i, t in enumerate(times):
        for panel in panels:
            panel.draw(i)
        clock.set_text(f"t = {t * 60.0:5.1f} min")
        canvas.draw()
        yield np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _write_gif(path: Path, frames, fps: float) -> None:
    from PIL import Image

    images = [Image.fromarray(frame).quantize(colors=128, method=Image.Quantize.FASTOCTREE,
                                              dither=Image.Dither.NONE) for frame in frames]
    duration = max(round(1000.0 / fps), 20)
    atomic_write(path, lambda tmp: images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                                                   duration=duration, loop=0))


def _write_mp4(path: Path, frames, fps: float) -> None:
    try:
        import imageio_ffmpeg
    except ImportError:
        raise InputError(MP4_MISSING) from None

    def write(tmp: Path) -> None:
        writer = None
        for frame in frames:
            if writer is None:
                height, width = frame.shape[:2]
                writer = imageio_ffmpeg.write_frames(str(tmp), (int(width), int(height)), fps=float(fps),
                                                     codec="libx264", pix_fmt_out="yuv420p", macro_block_size=16,
                                                     ffmpeg_timeout=300.0, output_params=["-f", "mp4"])
                writer.send(None)  # start the generator (and ffmpeg)
            writer.send(np.ascontiguousarray(frame).tobytes())
        if writer is not None:
            writer.close()  # waits for ffmpeg to finish the file
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise ValueError(f"ffmpeg wrote no video for {path}")

    atomic_write(path, write)


def _write(out: Path, frames, fps: float) -> Path:
    if out.suffix.lower() == ".gif":
        _write_gif(out, frames, fps)
    else:
        _write_mp4(out, frames, fps)
    return out


def write_animation(recordings: EpisodeRecording | Sequence[EpisodeRecording], out: str | Path, *,
                    labels: Sequence[str] | None = None, fps: float = 15.0, n_frames: int = 150,
                    dpi: int = DPI) -> Path:
    """Animate one recording (or several side by side on a shared clock) into ``out`` (.gif or .mp4),
    written atomically; returns the path. ``n_frames`` evenly spaced clock times, played at ``fps``."""
    recordings = [recordings] if isinstance(recordings, EpisodeRecording) else list(recordings)
    labels = [f"policy {i + 1}" for i in range(len(recordings))] if labels is None else list(labels)
    if not recordings or len(labels) != len(recordings):
        raise ValueError("need one label per recording and at least one recording")
    out = _check_output(out, fps, n_frames)
    return _write(out, _frames(recordings, labels, n_frames, dpi), float(fps))


def render_episode(policy: str, talents, scale: Scale | str, seed: int, out: str | Path, *, fps: float = 15.0,
                   n_frames: int = 150, allow_late_arrivals: bool = False,
                   planner: PlannerConfig = PlannerConfig()) -> Path:
    """Animate ``policy`` flying the first evaluation instance of master ``seed`` at ``scale`` into ``out``.

    ``policy``: anything ``codesign evaluate`` accepts (``nearest``, ``edf``, ``feas-rnd``, ``ortools``, or
    a trained checkpoint / training folder, which flies its own talents). ``talents``: (3,) = (range km,
    speed km/h, capacity) or ``"fixed:R,V,C"``, required for the built-in policies. ``scale``: a
    :class:`Scale` or ``"50x5"``. The instance is :func:`episode_instance_seed` (``seed``, ``scale``), the
    one the first row of an evaluation with master seed ``seed`` plays; ``feas-rnd`` is seeded as in that
    evaluation's first chunk, but plays alone here, so its random draws (not the instance) differ.
    ``out``: ``.gif`` (Pillow) or ``.mp4`` (needs imageio-ffmpeg), written atomically; any other extension,
    or an ``.mp4`` without imageio-ffmpeg, raises ``ValueError`` before the episode is played. Returns ``out``.
    """
    scale = _scale(scale)
    out = _check_output(out, fps, n_frames)
    recording, label = play_episode(policy, talents, scale, episode_instance_seed(seed, scale), seed,
                                    allow_late_arrivals, planner)
    return write_animation(recording, out, labels=[label], fps=fps, n_frames=n_frames)


def render_side_by_side(left: str, right: str, talents, scale: Scale | str, seed: int, out: str | Path, *,
                        fps: float = 15.0, n_frames: int = 150, allow_late_arrivals: bool = False,
                        planner: PlannerConfig = PlannerConfig()) -> Path:
    """Two policies on the same instance in one animation (left | right, one clock); arguments as in
    :func:`render_episode` (``talents`` is used by whichever side is a built-in policy; None: the trained
    side's talents). Frames are 960 x 512 px."""
    scale = _scale(scale)
    out = _check_output(out, fps, n_frames)
    if talents is None:  # a built-in side flies the trained side's talents (as evaluate gives the heuristics)
        from codesign_core.evaluation.policies import POLICIES
        from codesign_core.learning.trained_policy import TrainedPolicy

        trained = [str(p) for p in (left, right) if str(p) not in POLICIES]
        talents = TrainedPolicy(trained[0]).talents if trained else None
    instance_seed = episode_instance_seed(seed, scale)
    played = [play_episode(p, talents, scale, instance_seed, seed, allow_late_arrivals, planner) for p in (left, right)]
    return write_animation([rec for rec, _ in played], out, labels=[label for _, label in played], fps=fps,
                           n_frames=n_frames)
