"""Every malformed input (maze, network, robot and experiment files, command-line values) is refused with exit
status 2 and one stderr line naming the file or the flag, never a traceback, and before Taichi starts or anything
is simulated (issue 21). Each case: its id, the command line (``{tmp}`` is the case's folder) and the files it
writes there first."""

from __future__ import annotations

import json

import pytest
from conftest import REPO

from ss_taichi import runtime
from ss_taichi.run import main

MAZE_TAIL = "30 22\n0\n270 100\n"  # start, heading, goal of a one-wall maze


def maze_text(*walls: str, count: str | None = None, head: str = MAZE_TAIL) -> str:
    return f"{len(walls) if count is None else count}\n{head}" + "".join(w + "\n" for w in walls)


def network(nodes=None, connections=None, **extra) -> str:
    """A network file: the maze controller's interface (bias, 10 inputs, 2 outputs) unless ``nodes`` is given."""
    if nodes is None:
        nodes = ([{"id": 0, "kind": "bias", "activation": "identity"}]
                 + [{"id": i, "kind": "input", "activation": "identity"} for i in range(1, 11)]
                 + [{"id": 11, "kind": "output", "activation": "sigmoid"},
                    {"id": 12, "kind": "output", "activation": "sigmoid"}])
    return json.dumps({"format": "ss_taichi.network/1", "nodes": nodes, "connections": connections or [], **extra})


def connection(src=0, dst=11, weight=0.5, **extra) -> dict:
    return {"src": src, "dst": dst, "weight": weight, **extra}


def robot(shape=(2, 1, 1), materials=(1, 2), **extra) -> str:
    return json.dumps({"format": "ss_taichi.robot/1", "shape": list(shape), "materials": list(materials), **extra})


def experiment(body: str = 'algorithms = ["ns"]\n[maze]\nmazes = ["medium"]\n', head: str = 'name = "x"\nseed = 1\n'):
    return head + body


REPLAY = ["replay", "--maze", "medium", "--network"]
SIMULATE = ["simulate", "--robot"]
EXPERIMENT = ["experiment", "{tmp}/x.toml", "--out", "{tmp}/exp"]
MAZE = ["maze", "--maze", "medium", "--no-progress", "--out", "{tmp}/run"]
SOFT = ["soft", "--no-progress", "--out", "{tmp}/run"]
WALKER = "examples/robots/walker.json"

#: (case id, argv, {file name: text or bytes}, what the line must name)
CASES = [
    # maze files, through every command that reads one
    ("maze-empty", ["maze", "--maze", "{tmp}/m.txt"], {"m.txt": ""}, "m.txt"),
    ("maze-count-not-a-number", ["maze", "--maze", "{tmp}/m.txt"], {"m.txt": maze_text("0 0 9 9", count="one")},
     "m.txt"),
    ("maze-count-negative", ["maze", "--maze", "{tmp}/m.txt"], {"m.txt": maze_text("0 0 9 9", count="-1")}, "m.txt"),
    ("maze-count-fraction", ["maze", "--maze", "{tmp}/m.txt"], {"m.txt": maze_text("0 0 9 9", count="1.5")},
     "m.txt"),
    ("maze-fewer-walls-than-counted", ["maze", "--maze", "{tmp}/m.txt"],
     {"m.txt": maze_text("0 0 9 9", count="3")}, "m.txt"),
    ("maze-no-walls", ["maze", "--maze", "{tmp}/m.txt"], {"m.txt": maze_text()}, "m.txt"),
    ("maze-wall-nan", ["mazes", "path", "{tmp}/m.txt"], {"m.txt": maze_text("0 nan 9 9")}, "m.txt"),
    ("maze-wall-inf", ["mazes", "path", "{tmp}/m.txt"], {"m.txt": maze_text("0 0 inf 9")}, "m.txt"),
    ("maze-wall-huge", ["mazes", "path", "{tmp}/m.txt"], {"m.txt": maze_text("0 0 1e308 9")}, "m.txt"),
    ("maze-wall-three-numbers", ["mazes", "path", "{tmp}/m.txt"], {"m.txt": maze_text("0 0 9")}, "m.txt"),
    ("maze-start-not-a-number", ["replay", "--maze", "{tmp}/m.txt", "--network", "{tmp}/n.json"],
     {"m.txt": maze_text("0 0 300 0", head="x 22\n0\n270 100\n"), "n.json": network()}, "m.txt"),
    ("maze-heading-nan", ["replay", "--maze", "{tmp}/m.txt", "--network", "{tmp}/n.json"],
     {"m.txt": maze_text("0 0 300 0", head="30 22\nnan\n270 100\n"), "n.json": network()}, "m.txt"),
    ("maze-trailing-garbage", ["mazes", "show", "{tmp}/m.txt", "--out", "{tmp}/m.png"],
     {"m.txt": maze_text("0 0 300 0") + "5 5 5\n"}, "m.txt"),
    ("maze-binary", ["mazes", "show", "{tmp}/m.txt", "--out", "{tmp}/m.png"], {"m.txt": b"\xff\xfe\x00\x01"},
     "m.txt"),
    ("maze-is-a-folder", ["maze", "--maze", "{tmp}/folder.txt"], {"folder.txt/x": ""}, "folder.txt"),
    ("maze-missing-file", ["maze", "--maze", "{tmp}/none.txt"], {}, "none.txt"),
    ("maze-unknown-name", ["maze", "--maze", "mediumm"], {}, "--maze"),
    ("maze-empty-name", ["maze", "--maze", ""], {}, "--maze"),
    ("mazes-path-unknown-name", ["mazes", "path", "nowhere"], {}, "MAZE"),
    ("tournament-bad-maze", ["mazes", "tournament", "{tmp}/set", "--algos", "ns,ss", "--seed", "1", "--out",
                             "{tmp}/t"], {"set/a.txt": "2\n"}, "a.txt"),
    ("tournament-no-mazes", ["mazes", "tournament", "{tmp}/set", "--algos", "ns,ss", "--seed", "1", "--out",
                             "{tmp}/t"], {"set/a.csv": ""}, "set"),
    # network files
    ("network-invalid-json", [*REPLAY, "{tmp}/n.json"], {"n.json": "{"}, "n.json"),
    ("network-not-an-object", [*REPLAY, "{tmp}/n.json"], {"n.json": "[1, 2]"}, "n.json"),
    ("network-wrong-format", [*REPLAY, "{tmp}/n.json"], {"n.json": network().replace("network/1", "network/9")},
     "n.json"),
    ("network-unknown-field", [*REPLAY, "{tmp}/n.json"], {"n.json": network(weights=[1])}, "n.json"),
    ("network-no-nodes", [*REPLAY, "{tmp}/n.json"], {"n.json": network(nodes=[])}, "n.json"),
    ("network-duplicate-id", [*REPLAY, "{tmp}/n.json"],
     {"n.json": network(nodes=[{"id": 0, "kind": "bias"}, {"id": 0, "kind": "output"}])}, "n.json"),
    ("network-boolean-id", [*REPLAY, "{tmp}/n.json"], {"n.json": network(nodes=[{"id": True, "kind": "bias"}])},
     "n.json"),
    ("network-unknown-kind", [*REPLAY, "{tmp}/n.json"], {"n.json": network(nodes=[{"id": 0, "kind": "motor"}])},
     "n.json"),
    ("network-unknown-activation", [*REPLAY, "{tmp}/n.json"],
     {"n.json": network(nodes=[{"id": 0, "kind": "output", "activation": "swish"}])}, "n.json"),
    ("network-link-to-a-missing-node", [*REPLAY, "{tmp}/n.json"],
     {"n.json": network(connections=[connection(dst=99)])}, "n.json"),
    ("network-link-into-a-sensor", [*REPLAY, "{tmp}/n.json"], {"n.json": network(connections=[connection(dst=3)])},
     "n.json"),
    ("network-weight-nan", [*REPLAY, "{tmp}/n.json"],
     {"n.json": network(connections=[connection(weight=float("nan"))])}, "n.json"),
    ("network-weight-text", [*REPLAY, "{tmp}/n.json"], {"n.json": network(connections=[connection(weight="1")])},
     "n.json"),
    ("network-enabled-not-a-boolean", [*REPLAY, "{tmp}/n.json"],
     {"n.json": network(connections=[connection(enabled="yes")])}, "n.json"),
    ("network-wrong-interface", [*REPLAY, "{tmp}/n.json"],
     {"n.json": network(nodes=[{"id": 0, "kind": "bias"}, {"id": 1, "kind": "output"}])}, "n.json"),
    ("network-missing-file", [*REPLAY, "{tmp}/none.json"], {}, "none.json"),
    ("network-binary", [*REPLAY, "{tmp}/n.json"], {"n.json": b"\xff\xfe{"}, "n.json"),
    # robot files
    ("robot-invalid-json", [*SIMULATE, "{tmp}/r.json"], {"r.json": '{"format": '}, "r.json"),
    ("robot-not-an-object", [*SIMULATE, "{tmp}/r.json"], {"r.json": "3"}, "r.json"),
    ("robot-wrong-format", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot().replace("robot/1", "cppn/1")}, "r.json"),
    ("robot-shape-2d", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot(shape=(2, 1))}, "r.json"),
    ("robot-shape-zero", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot(shape=(2, 0, 1), materials=())}, "r.json"),
    ("robot-shape-fraction", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot(shape=(2.0, 1, 1))}, "r.json"),
    ("robot-shape-huge", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot(shape=(10**6, 10**6, 10**6))}, "r.json"),
    ("robot-too-few-materials", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot(materials=(1,))}, "r.json"),
    ("robot-unknown-material", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot(materials=(1, 7))}, "r.json"),
    ("robot-fractional-material", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot(materials=(1, 1.5))}, "r.json"),
    ("robot-no-voxel", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot(materials=(0, 0))}, "r.json"),
    ("robot-disconnected", [*SIMULATE, "{tmp}/r.json"], {"r.json": robot(shape=(3, 1, 1), materials=(1, 0, 1))},
     "r.json"),
    ("robot-missing-file", [*SIMULATE, "{tmp}/none.json"], {}, "none.json"),
    ("simulate-time-nan", [*SIMULATE, WALKER, "--time", "nan"], {}, "--time"),
    ("simulate-time-zero", [*SIMULATE, WALKER, "--time", "0"], {}, "--time"),
    ("simulate-time-inf", [*SIMULATE, WALKER, "--time", "inf"], {}, "--time"),
    ("simulate-sample-rate-negative", [*SIMULATE, WALKER, "--sample-rate", "-100"], {}, "--sample-rate"),
    # experiment files
    ("experiment-invalid-toml", EXPERIMENT, {"x.toml": "name = "}, "x.toml"),
    ("experiment-no-name", EXPERIMENT, {"x.toml": experiment(head="seed = 1\n")}, "x.toml"),
    ("experiment-unknown-key", EXPERIMENT, {"x.toml": experiment() + "[colour]\n"}, "x.toml"),
    ("experiment-unknown-domain", EXPERIMENT, {"x.toml": 'domain = "swarm"\n' + experiment()}, "x.toml"),
    ("experiment-no-seed", EXPERIMENT, {"x.toml": experiment(head='name = "x"\n')}, "x.toml"),
    ("experiment-negative-seed", EXPERIMENT, {"x.toml": experiment(head='name = "x"\nseed = -1\n')}, "x.toml"),
    ("experiment-zero-runs", EXPERIMENT, {"x.toml": "runs = 0\n" + experiment()}, "x.toml"),
    ("experiment-unknown-algorithm", EXPERIMENT,
     {"x.toml": experiment('algorithms = ["gs"]\n[maze]\nmazes = ["medium"]\n')}, "x.toml"),
    ("experiment-unknown-maze", EXPERIMENT,
     {"x.toml": experiment('algorithms = ["ns"]\n[maze]\nmazes = ["nowhere"]\n')}, "x.toml"),
    ("experiment-malformed-maze-file", EXPERIMENT,
     {"x.toml": experiment('algorithms = ["ns"]\n[maze]\nmazes = ["m.txt"]\n'), "m.txt": "1\n2\n"}, "m.txt"),
    ("experiment-negative-parameter", EXPERIMENT, {"x.toml": experiment() + "[params]\npopulation_size = -5\n"},
     "x.toml"),
    ("experiment-unknown-parameter", EXPERIMENT, {"x.toml": experiment() + "[params]\nspeed = 2\n"}, "x.toml"),
    ("experiment-parameter-nan", EXPERIMENT, {"x.toml": experiment() + "[params]\nlam = nan\n"}, "x.toml"),
    ("experiment-missing-file", ["experiment", "{tmp}/none.toml", "--out", "{tmp}/exp"], {}, "none.toml"),
    ("experiment-runs-zero", [*EXPERIMENT, "--runs", "0"], {"x.toml": experiment()}, "--runs"),
    ("experiment-batch-runs-zero", [*EXPERIMENT, "--batch-runs", "0"], {"x.toml": experiment()}, "--batch-runs"),
    ("experiment-checkpoint-nan", [*EXPERIMENT, "--checkpoint-every", "nan"], {"x.toml": experiment()},
     "--checkpoint-every"),
    ("experiment-checkpoint-inf", [*EXPERIMENT, "--checkpoint-every", "inf"], {"x.toml": experiment()},
     "--checkpoint-every"),
    ("experiment-unknown-instance", [*EXPERIMENT, "--instances", "hard"], {"x.toml": experiment()}, "--instances"),
    # command-line values of the evolution commands
    ("maze-runs-zero", [*MAZE, "--runs", "0"], {}, "--runs"),
    ("maze-runs-negative", [*MAZE, "--runs", "-3"], {}, "--runs"),
    ("maze-runs-not-a-number", [*MAZE, "--runs", "ten"], {}, "--runs"),
    ("maze-runs-empty", [*MAZE, "--runs", ""], {}, "--runs"),
    ("maze-population-zero", [*MAZE, "--population", "0"], {}, "--population"),
    ("maze-population-huge", [*MAZE, "--population", "1000000000000"], {}, "--population"),
    ("maze-generations-negative", [*MAZE, "--generations", "-1"], {}, "--generations"),
    ("maze-steps-zero", [*MAZE, "--steps", "0"], {}, "--steps"),
    ("maze-steps-huge", [*MAZE, "--steps", "100000000000"], {}, "--steps"),
    ("maze-unknown-algorithm", [*MAZE, "--algo", "gs"], {}, "--algo"),
    ("maze-lambda-nan", [*MAZE, "--algo", "nss", "--lam", "nan"], {}, "--lam"),
    ("maze-lambda-inf", [*MAZE, "--algo", "nss", "--lam", "inf"], {}, "--lam"),
    ("maze-archive-threshold-nan", [*MAZE, "--algo", "ns", "--archive-threshold", "nan"], {}, "--archive-threshold"),
    ("maze-archive-threshold-negative", [*MAZE, "--algo", "ns", "--archive-threshold", "-1"], {},
     "--archive-threshold"),
    ("maze-checkpoint-every-nan", [*MAZE, "--checkpoint-every", "nan"], {}, "--checkpoint-every"),
    ("maze-checkpoint-every-inf", [*MAZE, "--checkpoint-every", "inf"], {}, "--checkpoint-every"),
    ("maze-population-beyond-memory", [*MAZE, "--population", "2000000"], {}, "--population"),
    ("maze-workers-zero", [*MAZE, "--workers", "0"], {}, "--workers"),
    ("maze-max-rounds-negative", [*MAZE, "--max-rounds", "-1"], {}, "--max-rounds"),
    ("maze-seed-negative", [*MAZE, "--seed", "-1"], {}, "--seed"),
    ("maze-threads-zero", [*MAZE, "--threads", "0"], {}, "--threads"),
    ("maze-set-without-value", [*MAZE, "--set", "k_ss"], {}, "--set"),
    ("maze-set-without-name", [*MAZE, "--set", "=5"], {}, "--set"),
    ("maze-set-unknown-name", [*MAZE, "--set", "speed=5"], {}, "--set"),
    ("maze-set-text-for-a-number", [*MAZE, "--set", "k_ss=many"], {}, "k_ss"),
    ("maze-set-nan", [*MAZE, "--set", "mutate_add_node_prob=NaN"], {}, "mutate_add_node_prob"),
    ("maze-set-unknown-initial-update", [*MAZE, "--set", "surprise_initial_update=thrice"], {},
     "surprise_initial_update"),
    ("maze-set-unknown-moea-breeding", [*MAZE, "--algo", "ns-lc", "--set", "moea_breeding=roulette"], {},
     "moea_breeding"),
    ("soft-res-zero", [*SOFT, "--res", "0"], {}, "--res"),
    ("soft-res-beyond-memory", [*SOFT, "--res", "1000"], {}, "--res"),
    ("soft-empty-algorithm", [*SOFT, "--algo", ""], {}, "--algo"),
    ("soft-algorithm-twice", [*SOFT, "--algo", "ns,ns"], {}, "--algo"),
    ("soft-maze-algorithm", [*SOFT, "--algo", "ns-lc"], {}, "--algo"),
    ("soft-population-one", [*SOFT, "--population", "1"], {}, "--population"),
    ("soft-generations-zero", [*SOFT, "--generations", "0"], {}, "--generations"),
    ("soft-lambda-two", [*SOFT, "--lam", "2"], {}, "--lam"),
    ("soft-archive-threshold-nan", [*SOFT, "--archive-threshold", "nan"], {}, "--archive-threshold"),
    ("soft-max-generations-negative", [*SOFT, "--max-generations", "-1"], {}, "--max-generations"),
    ("soft-set-algorithm", [*SOFT, "--set", "algorithm=ns"], {}, "--set"),
    ("soft-set-unknown-name", [*SOFT, "--set", "colour=red"], {}, "--set"),
    ("soft-unknown-model", [*SOFT, "--model", "sph"], {}, "--model"),
    ("replay-steps-negative", [*REPLAY, "{tmp}/n.json", "--steps", "-1"], {"n.json": network()}, "--steps"),
    ("replay-steps-huge", [*REPLAY, "{tmp}/n.json", "--steps", "100000000000"], {"n.json": network()}, "--steps"),
    ("mazes-path-clearance-nan", ["mazes", "path", "medium", "--clearance", "nan"], {}, "--clearance"),
    ("mazes-generate-count-zero", ["mazes", "generate", "--count", "0", "--seed", "1", "--out", "{tmp}/g"], {},
     "--count"),
    ("mazes-generate-cell-nan", ["mazes", "generate", "--cell", "nan", "--seed", "1", "--out", "{tmp}/g"], {},
     "--cell"),
    ("mazes-generate-subdivisions-reversed", ["mazes", "generate", "--subdivisions", "6-2", "--seed", "1", "--out",
                                              "{tmp}/g"], {}, "--subdivisions"),
    ("mazes-select-candidates-zero", ["mazes", "select", "--candidates", "0", "--seed", "1", "--out", "{tmp}/s"], {},
     "--candidates"),
    ("tournament-one-algorithm", ["mazes", "tournament", "mazes", "--algos", "ns", "--seed", "1", "--out", "{tmp}/t"],
     {}, "--algos"),
]


def test_there_are_at_least_sixty_cases():
    assert len(CASES) >= 60 and len({case[0] for case in CASES}) == len(CASES)


def write_files(folder, files: dict) -> None:
    for name, content in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def exit_status(argv: list[str]) -> int:
    """``run``'s exit status for ``argv`` (a usage error exits through argparse)."""
    try:
        return main(argv)
    except SystemExit as stop:
        return stop.code


@pytest.fixture
def taichi_must_not_start(monkeypatch):
    """A bad input is refused before the runtime starts (so before anything is compiled or simulated)."""

    def refuse(*args, **kwargs):
        raise AssertionError("Taichi was started for an input that should have been refused")

    monkeypatch.setattr(runtime, "init", refuse)


@pytest.mark.parametrize("case, argv, files, named", CASES, ids=[case[0] for case in CASES])
def test_a_malformed_input_is_one_line_naming_it_and_exit_status_2(tmp_path, capsys, monkeypatch,
                                                                    taichi_must_not_start, case, argv, files, named):
    write_files(tmp_path, files)
    monkeypatch.chdir(REPO)
    status = exit_status([a.replace("{tmp}", str(tmp_path)) for a in argv])
    out = capsys.readouterr()
    lines = [line for line in out.err.splitlines() if line.strip() and not line.startswith("[Taichi]")]
    assert status == 2, out.err
    assert len(lines) == 1 and "Traceback" not in out.err + out.out, out.err
    assert lines[0].startswith("error: ") and named in lines[0], lines[0]


def test_the_parsers_choices_are_the_algorithms_and_metrics_of_evo():
    """``cli.common`` names the maze algorithms and metrics so that parsing loads no SciPy; they must stay evo's."""
    from ss_taichi.cli.common import BEHAVIOUR_METRIC_CHOICES, MAZE_ALGORITHM_CHOICES
    from ss_taichi.evo.algorithms import ALGORITHMS, MAP_ELITES
    from ss_taichi.evo.novelty import METRICS

    assert MAZE_ALGORITHM_CHOICES == ALGORITHMS + MAP_ELITES and BEHAVIOUR_METRIC_CHOICES == METRICS[:2]
