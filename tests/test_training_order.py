"""The reproduction's trainings start in order (co-designs, then sequential baselines, then the baselines a
finished co-design picked), at most as many at a time as the runner has workers."""

from __future__ import annotations

import threading
import time

from prefect import task

from flows import reproduce
from orchestration.interruptible_runners import InterruptibleThreadPoolTaskRunner

PICKED = {"less-capacity": [8.0, 30.0, 2], "more-range": [11.0, 30.0, 3]}


def test_codesigns_start_first_and_no_more_trainings_run_than_slots(prefect_api, tmp_path, monkeypatch):
    started, lock, running = [], threading.Lock(), [0, 0]  # start order; (now, most) in flight

    @task
    def fake_train(settings, out_dir, boundary_path, pinned_talents, seed):
        with lock:
            started.append(out_dir)
            running[0] += 1
            running[1] = max(running)
        time.sleep(0.3)
        with lock:
            running[0] -= 1
        return out_dir

    monkeypatch.setattr(reproduce, "train_policy", fake_train)
    monkeypatch.setattr(reproduce, "learned_talents", lambda folder: [9.5, 30.6, 4.0])
    monkeypatch.setattr(reproduce, "pick_baselines", lambda front, talents, case, same: dict(PICKED))
    copied = []
    monkeypatch.setattr(reproduce, "copy_training", lambda source, target: copied.append((source, target)))
    cases = {case: {"settings": {}, "folder": case, "seeds": [0, 1],
                    "sequential": [8.0, 30.0, 2] if case == "mrta" else None} for case in ("mrta", "srta")}
    flow = reproduce.train_policies.with_options(task_runner=InterruptibleThreadPoolTaskRunner(max_workers=4))
    records = flow(cases, slots=2)

    assert set(started[:4]) == {f"{case}/seed-{s}/codesign" for case in cases for s in (0, 1)}
    assert set(started[4:6]) == {f"mrta/seed-{s}/baseline-sequential" for s in (0, 1)}  # known before training
    # the picked less-capacity team of MRTA is the sequential one: copied, not trained again
    assert sorted(started[6:]) == sorted([f"{case}/seed-{s}/baseline-more-range" for case in cases for s in (0, 1)]
                                         + [f"srta/seed-{s}/baseline-less-capacity" for s in (0, 1)])
    assert running[1] == 2
    assert sorted(target for _, target in copied) == [f"mrta/seed-{s}/baseline-less-capacity" for s in (0, 1)]
    assert [(r["case"], r["training_seed"]) for r in records] == [("mrta", 0), ("mrta", 1), ("srta", 0), ("srta", 1)]
    assert records[0]["baselines"] == {**PICKED, "less-capacity": [8.0, 30.0, 2], "sequential": [8.0, 30.0, 2]}
