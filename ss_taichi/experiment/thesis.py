"""What the thesis' text quotes for the shipped experiment files, so reports can print it next to the measurement.

Values are the mean evaluations to find a solution with their 95 % confidence half-width, as the text of the
dissertation states them for its efficiency figures (runs without a solution count at the budget, which is what
:func:`ss_taichi.experiment.analysis.efficiency` reports as ``mean_evaluations_unsolved_at_budget``). Only numbers
written in the text are here; algorithms shown in a figure only have no entry.

``THESIS_EFFICIENCY[experiment name] = (source, {(maze, algorithm): (mean, ci95)})``; the names are those of the
files in ``experiments/`` (``ch4_authored.toml`` is ``"ch4-authored"``, ...). ``THESIS_SUCCESSES`` holds the
successes the robustness paragraphs state, out of ``THESIS_RUNS`` runs per configuration.
"""

from __future__ import annotations

__all__ = ["THESIS_EFFICIENCY", "THESIS_RUNS", "THESIS_SUCCESSES", "thesis_efficiency", "thesis_successes"]

THESIS_EFFICIENCY: dict[str, tuple[str, dict[tuple[str, str], tuple[float, float]]]] = {
    # §4.1.3, text of Fig. 4.5 (100 runs; 75k evaluations on medium/hard, 250k on the two harder mazes)
    "ch4-authored": ("Fig. 4.5", {
        ("medium", "ss"): (16.0e3, 2.3e3), ("medium", "ns"): (19.8e3, 3.1e3),
        ("medium", "os"): (48.2e3, 4.7e3), ("medium", "ss-np"): (26.5e3, 4.24e3),
        ("hard", "ss"): (23.6e3, 3.2e3), ("hard", "ns"): (28.5e3, 4.0e3),
        ("hard", "ss-np"): (47.5e3, 5.1e3), ("hard", "os"): (73.6e3, 1.5e3),
        ("very_hard", "ss"): (76.3e3, 10.5e3), ("very_hard", "ns"): (115.6e3, 16.2e3),
        ("very_hard", "ss-np"): (117.6e3, 14.8e3),
        ("extremely_hard", "ss"): (154.8e3, 17.0e3), ("extremely_hard", "ns"): (178.1e3, 17.2e3),
        ("extremely_hard", "ss-np"): (200.2e3, 15.1e3),
    }),
    # §5.2, text of Fig. 5.2 (50 runs)
    "ch5-authored": ("Fig. 5.2", {
        ("medium", "nss"): (13.8e3, 2.4e3), ("medium", "ns-ss"): (13.7e3, 2.4e3),
        ("medium", "ns"): (19.0e3, 4.1e3), ("medium", "ss"): (15.6e3, 3.5e3),
        ("hard", "nss"): (19.6e3, 3.4e3), ("hard", "ns-ss"): (19.0e3, 4.9e3),
        ("very_hard", "nss"): (56.8e3, 1.2e3), ("very_hard", "ns-ss"): (53.0e3, 1.2e3),
        ("extremely_hard", "nss"): (130.0e3, 2.1e3), ("extremely_hard", "ns-ss"): (106.0e3, 1.7e3),
    }),
    # §6.2.2, text of Fig. 6.7 (50 runs)
    "ch6-qd-authored": ("Fig. 6.7", {
        ("medium", "ns-lc"): (9.8e3, 3.0e3), ("medium", "nss-lc"): (10.7e3, 2.3e3),
        ("hard", "ns-lc"): (18.6e3, 4.3e3), ("hard", "nss-lc"): (18.9e3, 4.2e3),
        ("very_hard", "nss-lc"): (52.0e3, 1.3e3),
        ("extremely_hard", "ns-lc"): (104.5e3, 2.0e3), ("extremely_hard", "nss-lc"): (104.2e3, 2.0e3),
    }),
}


#: runs per configuration: §4.1.3 (Fig. 4.5-4.6) 100; §5.2 (Fig. 5.2) and §6.2.2 (Fig. 6.7) 50.
THESIS_RUNS: dict[str, int] = {"ch4-authored": 100, "ch5-authored": 50, "ch6-qd-authored": 50}

#: successes out of ``THESIS_RUNS`` that the text states (§4.1.3 "Robustness", §5.2 "Robustness"); "fail to find
#: a single solution" is 0.
THESIS_SUCCESSES: dict[str, dict[tuple[str, str], int]] = {
    "ch4-authored": {
        ("medium", "ss"): 100, ("medium", "os"): 71, ("medium", "ss-np"): 93, ("hard", "ss-np"): 62,
        ("very_hard", "ss"): 99, ("very_hard", "ns"): 85, ("very_hard", "ss-np"): 88,
        ("very_hard", "os"): 0, ("very_hard", "rs"): 0, ("very_hard", "ss-r"): 0,
        ("extremely_hard", "ss"): 67, ("extremely_hard", "ns"): 48, ("extremely_hard", "ss-np"): 39,
        ("extremely_hard", "os"): 0, ("extremely_hard", "rs"): 0, ("extremely_hard", "ss-r"): 0,
    },
    "ch5-authored": {("extremely_hard", "ns-ss"): 48, ("extremely_hard", "nss"): 43},
}


def thesis_successes(experiment: str, maze: str, algorithm: str) -> tuple[int, int] | None:
    """``(successes, runs)`` the thesis states for ``algorithm`` on ``maze`` in ``experiment``, or ``None``."""
    got = THESIS_SUCCESSES.get(experiment, {}).get((maze, algorithm))
    return None if got is None else (got, THESIS_RUNS[experiment])


def thesis_efficiency(experiment: str, maze: str, algorithm: str) -> tuple[str, float, float] | None:
    """``(source, mean, ci95)`` the thesis quotes for ``algorithm`` on ``maze`` in ``experiment``, or ``None``."""
    source, values = THESIS_EFFICIENCY.get(experiment, ("", {}))
    got = values.get((maze, algorithm))
    return None if got is None else (source, *got)
