"""Ground-truth isolation of PRPSearcher: its trajectory depends only on what its sensors show.

Perturbing the task's target position and extras, and adding an object to the simulator's
object list where no camera can see it, must not change a single action or pose.
"""
import dataclasses

import numpy as np
import pytest

import avos_testkit
from avos_core.tasks import load_task_file
from test_prpsearcher_agent import red_car_tasks, testkit, worker  # noqa: F401 (testkit: autouse fixture)

from avos_core.runner import run_episode


def flown(tasks, monkeypatch, agent, perturb: bool):
    w = worker(tasks, monkeypatch, f"agent={agent}")
    sim, ag = w.slots[0]
    out = []
    for t in load_task_file(tasks).tasks[:2]:
        if perturb:
            t = dataclasses.replace(t, target_position=(-30.0, -40.0, 12.0), optimal_path_length=1.0,
                                    extras=dict(t.extras, target_instance=1, target_id=77))
        res = run_episode(t, sim, ag, w.rc)
        out.append([(s["action"], s["pose"], s["identified"]) for s in res.trace])
    w.close()
    return out


@pytest.mark.parametrize("agent", ["prpsearcher", "prpsearcher_wo_exploitation"])
def test_trajectory_ignores_target_position_and_object_list(agent, tmp_path, monkeypatch):
    tasks = red_car_tasks(tmp_path)
    base = flown(tasks, monkeypatch, agent, perturb=False)
    hidden = np.array([[0, 0, -40, 5, 5, -30, 2]], float)  # a car buried under the ground plane
    monkeypatch.setattr(avos_testkit, "BOXES", np.concatenate([avos_testkit.BOXES, hidden]))
    assert flown(tasks, monkeypatch, agent, perturb=True) == base
    assert all(len(t) >= 1 for t in base)
