"""The process-parallel driver gives exactly the in-process results (and resumes from its checkpoints)."""

from __future__ import annotations

import pickle

from ss_taichi.evo.lockstep import LockstepRuns, WeightHashEvaluator
from ss_taichi.evo.parallel import ParallelLockstepRuns
from ss_taichi.evo.params import apply_overrides
from ss_taichi.maze.params import defaults_for


def _key(res):
    return [(r.run_index, r.evaluations, r.evaluations_to_solve, r.champion.innov.tolist(),
             r.champion.weight.tolist(), r.positions.tobytes()) for r in res]


def test_parallel_equals_serial_and_resumes():
    p = apply_overrides(defaults_for("medium", "nss"),
                        {"population_size": 30, "generations": 5, "k_ss": 6, "n_ss": 2, "n_ns": 5})
    ev = WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5)
    serial = _key(LockstepRuns(p, ev, root_seed=21, n_runs=3).run())
    with ParallelLockstepRuns(p, ev, root_seed=21, n_runs=3, workers=2) as par:
        assert _key(par.run()) == serial
    with ParallelLockstepRuns(p, ev, root_seed=21, n_runs=3, workers=2) as par:
        par.run(max_rounds=40)
        state = pickle.loads(pickle.dumps(par.state_dict()))
    with ParallelLockstepRuns.from_state_dict(state, ev) as resumed:
        assert _key(resumed.run()) == serial


def test_pipelined_workers_report_progress_and_resume_from_any_round():
    p = apply_overrides(defaults_for("medium", "ns"), {"population_size": 20, "generations": 4, "n_ns": 5})
    ev = WeightHashEvaluator(goal=(299.0, 1.0), radius=0.5)
    serial_driver = LockstepRuns(p, ev, root_seed=5, n_runs=3)
    serial = _key(serial_driver.run())
    with ParallelLockstepRuns(p, ev, root_seed=5, n_runs=3, workers=2) as par:
        par.step()  # the initial populations: nothing is bred ahead yet
        early = par.state_dict()
        early["parallel"].pop("pending")  # as a checkpoint of the version before the pipeline
        for _ in range(7):
            par.step()
        progress = par.progress()  # as the workers last reported: at most a round behind
        assert 3 * 20 + 5 * 3 <= progress["evaluations"] <= 3 * 20 + 7 * 3 and progress["runs"] == 3
        assert par.evaluations == 3 * 20 + 7 * 3  # exact: waits for the workers
        assert par.progress()["evaluations"] == par.evaluations  # nothing in flight after waiting
        par.step()
        late = pickle.loads(pickle.dumps(par.state_dict()))  # with every worker's next offspring pending
        assert _key(par.run()) == serial
        assert par.evaluations == serial_driver.evaluations and not par.any_active
    for state in (early, late):
        with ParallelLockstepRuns.from_state_dict(pickle.loads(pickle.dumps(state)), ev) as resumed:
            assert _key(resumed.run()) == serial
