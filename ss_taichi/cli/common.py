"""Flags and helpers shared by several commands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from contextlib import contextmanager

from ss_taichi import runtime
from ss_taichi.errors import InputError, OutputError, flag_of
from ss_taichi.runtime import ARCHES

__all__ = ["OneLineErrorParser", "build_dispatcher", "dispatch", "add_arch_flag", "start_runtime", "print_json",
           "parse_int_range", "require_positive", "add_search_flags", "parse_overrides", "override_key", "set_items_named",
           "at_least_one", "seed_value"]


class OneLineErrorParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr and exit status 2."""

    def error(self, message: str):  # noqa: D102
        sys.stderr.write(f"error: {self.prog}: {message} (see --help)\n")
        sys.exit(2)


def build_dispatcher(prog: str, description: str, registry: dict[str, str], metavar: str) -> argparse.ArgumentParser:
    """A parser with one subcommand per ``registry`` entry (name -> module exposing ``add_parser``)."""
    import importlib  # noqa: PLC0415

    parser = OneLineErrorParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", metavar=metavar, required=True)
    for module_name in registry.values():
        importlib.import_module(module_name).add_parser(sub)
    return parser


def dispatch(parser: argparse.ArgumentParser, argv) -> int:
    """Parse ``argv`` and run the chosen command: :class:`InputError` -> one line and exit status 2; a file that
    could not be written (:class:`OutputError`, or any ``OSError`` naming a file) -> one line and exit status 1."""

    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except OutputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except OSError as error:  # any other file a command reads or writes (results, figures, meshes): one line too
        if error.filename is None:
            raise
        print(f"error: {error.filename}: {error.strerror or type(error).__name__}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        lock = getattr(args, "run_dir_lock", None)  # taken by cli.run_dir: the run directory is ours until here
        if lock is not None:
            lock.release()


def at_least_one(text: str) -> int:
    """argparse type: an integer >= 1 (a bad value is one usage line and exit 2)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def seed_value(text: str) -> int:
    """argparse type of ``--seed``: an integer in [0, 2^63) (NumPy's ``SeedSequence`` takes no negative seed)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2^63), got {value}")
    return value


def add_arch_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--arch",
        choices=ARCHES,
        default="cpu",
        help="Taichi backend: cpu (default) or gpu (CUDA, else Vulkan, else CPU with a warning)",
    )
    parser.add_argument("--threads", type=at_least_one, default=None, help="cap on CPU threads (default: all cores)")


#: The birth operators' implementations (:data:`ss_taichi.evo.engines.ENGINES`; named here so that parsing
#: the command line does not load Numba).
ENGINE_CHOICES = ("compiled", "reference")
#: The maze algorithms (:data:`ss_taichi.evo.algorithms.ALGORITHMS`) and behaviour distances of ``run maze --metric``
#: (:data:`ss_taichi.evo.novelty.METRICS`' first two), named here so that parsing the command line does not load
#: SciPy (a refusal of a bad flag takes well under a second).
MAZE_ALGORITHM_CHOICES = ("os", "rs", "ns", "ss", "ss-r", "ss-np", "nss", "ns-ss", "ns-lc", "ss-lc", "nss-lc",
                          "ns-ss-lc", "ssa-lc",
                          "me", "ns-me", "ss-me")  # the MAP-Elites ones: ss_taichi.evo.algorithms.MAP_ELITES
BEHAVIOUR_METRIC_CHOICES = ("euclidean", "mean_abs")
#: The surprise variants of issue 22 (:data:`ss_taichi.evo.surprise.SURPRISE_MODELS`, ``SURPRISE_DEVIATIONS`` and
#: :data:`ss_taichi.evo.local_competition.LC_SPACES`), named here for the same reason.
SURPRISE_MODEL_CHOICES = ("linear", "quadratic", "ensemble")
SURPRISE_DEVIATION_CHOICES = ("distance", "heatmap")
LC_SPACE_CHOICES = ("behaviour", "prediction")


def add_engine_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--engine", choices=ENGINE_CHOICES, default="compiled",
                        help="NEAT birth operators: compiled (Numba, default) or reference (the NumPy oracle); "
                             "both make the same decisions from the same seed")


def start_runtime(args: argparse.Namespace):
    return runtime.init(args.arch, threads=getattr(args, "threads", None))


def print_json(obj) -> None:
    """``obj`` as one line of strict JSON on stdout (NaN and infinities, e.g. the interval of a single run, as
    null)."""
    json.dump(_strict_json(obj), sys.stdout, allow_nan=False)
    sys.stdout.write("\n")


def _strict_json(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _strict_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_strict_json(v) for v in obj]
    return obj


def parse_int_range(text: str) -> tuple[int, int]:
    """Parse ``"A-B"`` or ``"A"`` into an inclusive ``(lo, hi)`` range for argparse."""
    parts = text.split("-")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or A-B with integers, got {text!r}") from None
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or values[0] > values[1] or values[0] < 0:
        raise argparse.ArgumentTypeError(f"expected N or A-B with 0 <= A <= B, got {text!r}")
    return values[0], values[1]


def require_positive(args: argparse.Namespace, *names: str) -> None:
    """Raise ``InputError("--name", ...)`` unless every named flag is a positive (finite) number."""

    for name in names:
        value = getattr(args, name)
        if not (value > 0 and math.isfinite(value)):
            kind = "integer" if isinstance(value, int) else "finite number"
            raise InputError("--" + name.replace("_", "-"), "", f"expected a positive {kind}, got {value}")


def add_search_flags(group, defaults: dict[str, str] | None = None) -> None:
    """The divergent-search parameter flags shared by the evolution commands (``--n-ns`` ... ``--lam``).

    ``defaults`` maps a destination (``n_ns``, ``k_ss``, ``n_ss``, ``history``, ``lam``) to the text shown as its
    default in ``--help``; the flags themselves default to None (= the algorithm's thesis value).
    """
    defaults = defaults or {}

    def text(dest: str, what: str) -> str:
        return f"{what} ({defaults[dest]})" if dest in defaults else what

    group.add_argument("--n-ns", dest="n_ns", type=int, help=text("n_ns", "novelty: nearest neighbours n_NS"))
    group.add_argument("--k-ss", dest="k_ss", type=int, help=text("k_ss", "surprise: clusters k_SS"))
    group.add_argument("--n-ss", dest="n_ss", type=int, help=text("n_ss", "surprise: nearest predictions n_SS"))
    group.add_argument("--history", type=int, help=text("history", "surprise: past generations h of the prediction"))
    group.add_argument("--surprise-model", dest="surprise_model", choices=SURPRISE_MODEL_CHOICES,
                       help=text("surprise_model", "surprise: prediction model m (linear = thesis; quadratic needs "
                                 "--history >= 3; ensemble weights persistence, linear, quadratic by accuracy)"))
    group.add_argument("--lam", "--lambda", dest="lam", type=float,
                       help=text("lam", "novelty-surprise weight lambda in [0, 1]"))


def parse_overrides(items: list[str]) -> dict:
    """``--set NAME=VALUE`` items as a dict (values parsed as JSON where they are, else kept as strings)."""
    out = {}
    for item in items:
        name, sep, raw = item.partition("=")
        if not sep or not name:
            raise InputError("--set", "", f"expected NAME=VALUE, got {item!r}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out[name.strip()] = value
    return out


def override_key(name: str) -> str:
    """The parameter field a ``--set NAME=VALUE`` item sets (``mutate-add-node-prob`` and
    ``neat.mutate_add_node_prob`` -> ``mutate_add_node_prob``)."""
    return name.replace("-", "_").removeprefix("neat.")


@contextmanager
def set_items_named(overrides: dict):
    """Inside, an :class:`InputError` about a parameter that ``overrides`` (:func:`parse_overrides`) set names
    ``--set NAME``, the flag the user typed, rather than the parameter's own flag (which may not exist)."""
    try:
        yield
    except InputError as error:
        given = {flag_of(override_key(name)): name for name in overrides}
        if error.source not in given:
            raise
        raise InputError(f"--set {given[error.source]}", error.where, error.message) from None


def progress_bar(total: int, initial: int = 0, *, disable: bool = False, desc: str = "", unit: str = "eval"):
    """A tqdm progress bar on stderr with rate and ETA (``unit="eval"`` counts evaluations, scaled: 12.3k)."""
    from tqdm import tqdm  # noqa: PLC0415  (import cost)

    return tqdm(total=total, initial=initial, disable=disable, desc=desc, unit=unit, unit_scale=unit == "eval",
                dynamic_ncols=True, mininterval=0.5, file=sys.stderr)


def show_driver_progress(bar, counters: dict) -> None:
    """Point ``bar`` at a driver's ``progress()`` counters: evaluations done of what is left to do (a run that
    stopped early needs no more), runs stopped and runs solved."""
    bar.total = counters["evaluations"] + counters["left"]
    bar.n = counters["evaluations"]
    runs = counters["runs"]
    bar.set_postfix_str(f"runs {runs - counters['active']}/{runs} solved {counters['solved']}/{runs}", refresh=False)
    bar.update(0)


class PhaseProgress:
    """A progress bar per phase of a multi-phase job (``mazes select`` / ``tournament``: one per algorithm and
    chunk), fed ``(phase, counters)`` by the job's ``on_step``; a new phase closes the previous bar."""

    def __init__(self, *, disable: bool) -> None:
        self.disable = disable
        self.phase: str | None = None
        self.bar = None

    def __call__(self, phase: str, counters: dict) -> None:
        if phase != self.phase:
            self.close()
            self.phase = phase
            self.bar = progress_bar(counters["evaluations"] + counters["left"], counters["evaluations"],
                                    disable=self.disable, desc=phase)
        show_driver_progress(self.bar, counters)

    def log(self, line: str) -> None:
        """Print a job's line (stdout) below the finished phase's bar rather than through it."""
        self.close()
        print(line, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
