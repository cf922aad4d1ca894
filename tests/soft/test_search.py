"""Generational CPPN-NEAT for soft robots: reproducibility, batching, resume, NEAT bookkeeping, the CLI."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO
from soft_fakes import FakeEvaluator, S

from ss_taichi.errors import InputError
from ss_taichi.evo.generational import GenerationalNEAT, GenerationalParams, soft_neat_params
from ss_taichi.evo.params import apply_overrides
from ss_taichi.softbody.cppn import cppn_seed_genome
from ss_taichi.softbody.search import SOFT_ALGORITHMS, SoftRun, SoftSearch, SoftSearchParams, validate_soft


def _params(algo, **kw):
    base = dict(algorithm=algo, resolution=3, population_size=12, generations=6, k_ss=4, n_ss=2)
    base.update(kw)
    return SoftSearchParams(**base)


def _fingerprint(search):
    return [(r.history, [g.weight.tolist() for g in r.ask()], r.best_fitness) for r in search.runs]


def test_seeded_generations_are_reproducible_and_all_runs_share_one_evaluator_call():
    ev = FakeEvaluator()
    a = SoftSearch([_params(x) for x in SOFT_ALGORITHMS], root_seed=7)
    while not a.done:
        a.step(ev)
    assert len(ev.calls) == 6                                        # one batched call per generation
    assert all(r.generation == 6 and r.evaluations == 72 for r in a.runs)
    b = SoftSearch([_params(x) for x in SOFT_ALGORITHMS], root_seed=7)
    while not b.done:
        b.step(FakeEvaluator())
    assert _fingerprint(a) == _fingerprint(b)
    c = SoftSearch([_params(x) for x in SOFT_ALGORITHMS], root_seed=8)
    while not c.done:
        c.step(FakeEvaluator())
    assert _fingerprint(a) != _fingerprint(c)
    for run in a.runs:
        assert [h["generation"] for h in run.history] == list(range(6))
        assert run.best_fitness == max(h["best_fitness"] for h in run.history)
        assert run.best_robot is not None and run.best_genome["format"] == "ss_taichi.cppn/1"
        assert len(run.features) == 1 and len(run.features[0]["filled"]) == 12   # generation 0 (every 10th)


def test_pickled_search_resumes_exactly():
    full = SoftSearch([_params("ns-ss"), _params("nss")], root_seed=3)
    while not full.done:
        full.step(FakeEvaluator())
    part = SoftSearch([_params("ns-ss"), _params("nss")], root_seed=3)
    for _ in range(3):
        part.step(FakeEvaluator())
    resumed = pickle.loads(pickle.dumps(part))
    while not resumed.done:
        resumed.step(FakeEvaluator())
    assert _fingerprint(resumed) == _fingerprint(full)


def test_cache_does_not_change_results():
    a = SoftSearch([_params("os")], root_seed=5, cache_size=0)
    b = SoftSearch([_params("os")], root_seed=5)
    ev_a, ev_b = FakeEvaluator(), FakeEvaluator()
    while not a.done:
        a.step(ev_a)
        b.step(ev_b)
    assert _fingerprint(a) == _fingerprint(b)
    assert sum(ev_b.calls) < sum(ev_a.calls)       # the champion copy and unchanged mutants are not re-simulated


def test_empty_robots_get_the_lowest_score():
    run = SoftRun(_params("ns"), np.random.SeedSequence(1))
    genomes = run.ask()
    robots = [np.zeros((3, 3, 3), np.int8)] * 12
    run.tell(genomes, robots, np.zeros(12), np.zeros((12, 2 * S)))   # no voxel anywhere: no crash
    assert run.history[0]["empty"] == 12 and run.history[0]["mean_score"] == 0.0
    assert len(run.ask()) == 12


def test_generational_neat_keeps_size_copies_champion_and_steers_species(rng):
    neat = GenerationalNEAT(soft_neat_params(), GenerationalParams(population_size=30), cppn_seed_genome(), rng)
    scores = rng.random(30)
    best = neat.population[int(np.argmax(scores))].copy()
    new = neat.reproduce(scores)
    assert len(new) == 30 and new[0] == best                          # force-copied champion, unchanged
    assert len({id(g) for g in new}) == 30
    # one species at first (all genomes are copies of the seed with random weights): δ_t moves down by 0.3
    assert neat.threshold == pytest.approx(6.0 - 0.3 * (len(neat.species) < 8) + 0.3 * (len(neat.species) > 8))
    with pytest.raises(ValueError):
        neat.reproduce(-np.ones(30))


def test_table_a5_defaults_and_validation():
    p = SoftSearchParams()
    n = p.neat
    assert (p.population_size, p.generations, p.n_ns, p.k_ss, p.n_ss, p.history, p.lam) == (30, 1000, 10, 15, 4, 2, 0.6)
    assert (n.disjoint_coeff, n.excess_coeff, n.mutdiff_coeff, n.compat_threshold, n.compat_step) == (2, 2, 1, 6, 0.3)
    assert (n.species_target, n.mutate_add_link_prob, n.mutate_add_node_prob) == (8, 0.05, 0.03)
    assert (n.mutate_link_weights_prob, n.weight_mut_power, n.mutate_only_prob, n.survival_thresh) == (0.8, 2.5, 0.25, 0.2)
    assert (p.dropoff_age, p.elitism_min_size, p.copy_champion) == (15, 5, True)
    q = apply_overrides(p, {"body_length": "bbox", "mutate_add_node_prob": 0.1}, validate_soft)
    assert q.body_length == "bbox" and q.neat.mutate_add_node_prob == 0.1
    for bad in ({"k_ss": 40}, {"body_length": "x"}, {"nope": 1}, {"lam": 2.0}, {"recur_only_prob": 0.2}):
        with pytest.raises(InputError):
            apply_overrides(p, bad, validate_soft)


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "ss_taichi.run", "soft", *args], cwd=REPO, capture_output=True,
                          text=True, **kw)


def test_cli_bad_flags_give_one_error_line():
    for args in (["--algo", "os,bogus"], ["--res", "0"], ["--set", "k_ss=99"], ["--set", "oops"]):
        proc = _cli(*args, "--out", "/nonexistent/x")
        assert proc.returncode == 2, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("error:")


def test_cli_run_and_resume(tmp_path):
    common = ["--res", "2", "--algo", "os,ns-ss", "--runs", "1", "--population", "4", "--generations", "2",
              "--k-ss", "2", "--n-ss", "1", "--seed", "11", "--no-progress", "--threads", "1"]
    full, part = tmp_path / "full", tmp_path / "part"
    proc = _cli(*common, "--out", str(full))
    assert proc.returncode == 0, proc.stderr
    proc = _cli(*common, "--out", str(part), "--max-generations", "1")
    assert proc.returncode == 0 and "resume" in proc.stderr
    assert _cli(*common, "--out", str(part)).returncode == 2              # refuses to overwrite
    proc = _cli(*common, "--out", str(part), "--resume")
    assert proc.returncode == 0, proc.stderr
    a, b = (json.loads((d / "results.json").read_text()) for d in (full, part))
    assert a["complete"] and b["complete"] and a["runs"] == b["runs"]
    config = json.loads((full / "config.json").read_text())
    assert config["seed"] == 11 and set(config["params"]) == {"os", "ns-ss"}
    run_dir = full / "runs" / "000-os"
    hist = (run_dir / "history.csv").read_text().splitlines()
    assert hist[0].startswith("generation") and len(hist) == 3
    assert np.load(run_dir / "behaviours.npz")["behaviours"].shape == (2, 4, 2 * S)
    feats = json.loads((run_dir / "features.json").read_text())
    assert feats["bins"] == 27 and len(feats["samples"]) == 1
    checked = 0
    for d in sorted((full / "runs").iterdir()):  # the champion's trail is the behaviour it was scored with
        if (d / "best_robot.json").exists():
            trail = np.loadtxt(d / "best_trajectory.csv", delimiter=",", skiprows=1)
            assert trail.shape == (S, 3) and trail[0, 0] == 0.0
            behaviours = np.load(d / "behaviours.npz")["behaviours"].reshape(-1, S, 2)
            assert np.abs(behaviours - trail[None, :, 1:]).max(axis=(1, 2)).min() < 1e-6
            checked += 1
    assert checked >= 1
