"""Neural networks as data: the ``ss_taichi.network/1`` exchange format and its padded-array packing.

A :class:`Network` is the phenotype every controller is exchanged as: NEAT genomes compile to it,
network files load into it, and :func:`pack_networks` turns a batch of them into the padded arrays
that the maze kernel (``ss_taichi.physics.maze_raycaster``) consumes.

File format (JSON)::

    {"format": "ss_taichi.network/1",
     "nodes": [{"id": 0, "kind": "bias"|"input"|"hidden"|"output", "activation": "sigmoid"}, ...],
     "connections": [{"src": 0, "dst": 12, "weight": 0.5, "enabled": true}, ...]}

* Node order is significant: it is the order in which a network pass visits nodes (the benchmark's
  activity gating depends on it, see ``docs/maze.md``). Sensors (``bias``/``input``) are listed in
  sensor-slot order, outputs in output order.
* ``"sigmoid"`` is the benchmark's steepened sigmoid ``1 / (1 + exp(-4.924273 x))``; the other
  activations are listed in :data:`ACTIVATIONS`. Sensors pass their value through (``identity``).
* Recurrent connections (including self-loops) are allowed; disabled connections are kept in the
  file but are not part of the phenotype.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ss_taichi.errors import InputError

__all__ = [
    "FORMAT",
    "ACTIVATIONS",
    "NODE_KINDS",
    "SIGMOID_SLOPE",
    "Node",
    "Connection",
    "Network",
    "PackedNetworks",
    "FlatNetworks",
    "flatten_networks",
    "pack_networks",
    "activate_numpy",
    "round_weights_like_original",
    "random_network",
]

FORMAT = "ss_taichi.network/1"
NODE_KINDS = ("bias", "input", "hidden", "output")
#: Steepness of the benchmark's sigmoid (rtNEAT ``fsigmoid(x, 4.924273, 2.4621365)``; the shift is unused).
SIGMOID_SLOPE = 4.924273
#: Activation name -> integer code used inside kernels. Codes are part of the kernel ABI: append only.
ACTIVATIONS: dict[str, int] = {
    "identity": 0,
    "sigmoid": 1,
    "tanh": 2,
    "sine": 3,
    "cosine": 4,
    "gaussian": 5,
    "relu": 6,
    "abs": 7,
    "square": 8,
    "signed_sqrt": 9,
    "plain_sigmoid": 10,
    "signed_sigmoid": 11,
}
#: Kernel codes for node kinds (and the name -> code map :data:`KIND_CODES`).
KIND_SENSOR, KIND_HIDDEN, KIND_OUTPUT = 0, 1, 2
KIND_CODES = {"bias": KIND_SENSOR, "input": KIND_SENSOR, "hidden": KIND_HIDDEN, "output": KIND_OUTPUT}


def activate_numpy(code: np.ndarray | int, x: np.ndarray) -> np.ndarray:
    """Apply activation ``code`` (scalar or array broadcast against ``x``) elementwise, in float64.

    This is the NumPy twin of the kernel's ``activate`` function; both must stay in step.
    """
    x = np.asarray(x, dtype=np.float64)
    code = np.broadcast_to(np.asarray(code), x.shape)
    with np.errstate(over="ignore"):
        out = np.select(
            [code == 0, code == 1, code == 2, code == 3, code == 4, code == 5, code == 6, code == 7,
             code == 8, code == 9, code == 10, code == 11],
            [x,
             1.0 / (1.0 + np.exp(-SIGMOID_SLOPE * x)),
             np.tanh(x),
             np.sin(x),
             np.cos(x),
             np.exp(-x * x),
             np.maximum(x, 0.0),
             np.abs(x),
             x * x,
             np.sign(x) * np.sqrt(np.abs(x)),
             1.0 / (1.0 + np.exp(-x)),
             2.0 / (1.0 + np.exp(-x)) - 1.0],
            default=np.nan,
        )
    return out


@dataclass(frozen=True)
class Node:
    """One node: ``id`` (any int, unique), ``kind`` in :data:`NODE_KINDS`, ``activation`` name."""

    id: int
    kind: str
    activation: str = "sigmoid"

    @property
    def is_sensor(self) -> bool:
        return self.kind in ("bias", "input")


@dataclass(frozen=True)
class Connection:
    """A weighted link ``src -> dst`` (node ids); disabled links are not part of the phenotype."""

    src: int
    dst: int
    weight: float
    enabled: bool = True


@dataclass(frozen=True)
class Network:
    """A network phenotype: nodes in pass order and connections in accumulation order."""

    nodes: tuple[Node, ...]
    connections: tuple[Connection, ...] = field(default_factory=tuple)

    # ----------------------------------------------------------------- queries
    @property
    def sensors(self) -> list[Node]:
        return [n for n in self.nodes if n.is_sensor]

    @property
    def outputs(self) -> list[Node]:
        return [n for n in self.nodes if n.kind == "output"]

    @property
    def hidden(self) -> list[Node]:
        return [n for n in self.nodes if n.kind == "hidden"]

    @property
    def enabled_connections(self) -> list[Connection]:
        return [c for c in self.connections if c.enabled]

    # ----------------------------------------------------------- (de)serialise
    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "nodes": [{"id": n.id, "kind": n.kind, "activation": n.activation} for n in self.nodes],
            "connections": [
                {"src": c.src, "dst": c.dst, "weight": float(c.weight), "enabled": bool(c.enabled)}
                for c in self.connections
            ],
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Network:
        """Read a network file; raises :class:`InputError` naming the file and field on bad input."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise InputError(path, "", "no such file") from None
        except (OSError, UnicodeDecodeError) as error:
            raise InputError(path, "", f"cannot read file ({error})") from None
        except json.JSONDecodeError as error:
            raise InputError(path, f"line {error.lineno}", f"not valid JSON ({error.msg})") from None
        return cls.from_dict(data, source=path)

    @classmethod
    def from_dict(cls, data: object, *, source: object = "<network>") -> Network:
        """Validate and build a network from parsed JSON."""

        def fail(where: str, message: str):
            raise InputError(source, where, message)

        if not isinstance(data, dict):
            fail("", "expected a JSON object with 'format', 'nodes' and 'connections'")
        if data.get("format") != FORMAT:
            fail("field 'format'", f"expected {FORMAT!r}, got {data.get('format')!r}")
        unknown = set(data) - {"format", "nodes", "connections"}
        if unknown:
            fail(f"field {sorted(unknown)[0]!r}", "unknown field (expected format, nodes, connections)")
        raw_nodes = data.get("nodes")
        if not isinstance(raw_nodes, list) or not raw_nodes:
            fail("field 'nodes'", "expected a non-empty list of nodes")
        nodes: list[Node] = []
        seen: set[int] = set()
        for i, raw in enumerate(raw_nodes):
            where = f"nodes[{i}]"
            if not isinstance(raw, dict):
                fail(where, "expected an object with id, kind and activation")
            node_id = raw.get("id")
            if not isinstance(node_id, int) or isinstance(node_id, bool):
                fail(f"{where}.id", f"expected an integer, got {node_id!r}")
            if node_id in seen:
                fail(f"{where}.id", f"duplicate node id {node_id}")
            seen.add(node_id)
            kind = raw.get("kind")
            if kind not in NODE_KINDS:
                fail(f"{where}.kind", f"expected one of {', '.join(NODE_KINDS)}, got {kind!r}")
            default = "identity" if kind in ("bias", "input") else "sigmoid"
            activation = raw.get("activation", default)
            if activation not in ACTIVATIONS:
                fail(f"{where}.activation", f"expected one of {', '.join(ACTIVATIONS)}, got {activation!r}")
            if kind in ("bias", "input") and activation != "identity":
                fail(f"{where}.activation", "sensor nodes (bias, input) pass their value through: use 'identity'")
            nodes.append(Node(node_id, kind, activation))
        raw_conns = data.get("connections", [])
        if not isinstance(raw_conns, list):
            fail("field 'connections'", "expected a list of connections")
        kinds = {n.id: n.kind for n in nodes}
        conns: list[Connection] = []
        for i, raw in enumerate(raw_conns):
            where = f"connections[{i}]"
            if not isinstance(raw, dict):
                fail(where, "expected an object with src, dst, weight and enabled")
            src, dst, weight = raw.get("src"), raw.get("dst"), raw.get("weight")
            for name, value in (("src", src), ("dst", dst)):
                if not isinstance(value, int) or isinstance(value, bool) or value not in kinds:
                    fail(f"{where}.{name}", f"expected the id of a listed node, got {value!r}")
            if kinds[dst] in ("bias", "input"):
                fail(f"{where}.dst", f"node {dst} is a sensor and cannot receive connections")
            if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not math.isfinite(weight):
                fail(f"{where}.weight", f"expected a finite number, got {weight!r}")
            enabled = raw.get("enabled", True)
            if not isinstance(enabled, bool):
                fail(f"{where}.enabled", f"expected true or false, got {enabled!r}")
            conns.append(Connection(src, dst, float(weight), enabled))
        return cls(tuple(nodes), tuple(conns))

    def check_interface(self, n_sensors: int, n_outputs: int, *, source: object = "<network>") -> None:
        """Raise :class:`InputError` unless the network has the given sensor and output counts.

        The first sensor must be the bias (sensor slot 0 is the constant 1.0).
        """
        sensors = self.sensors
        if len(sensors) != n_sensors:
            raise InputError(source, "field 'nodes'", f"expected {n_sensors} sensor nodes (1 bias + "
                             f"{n_sensors - 1} inputs), found {len(sensors)}")
        if sensors[0].kind != "bias" or any(n.kind == "bias" for n in sensors[1:]):
            raise InputError(source, "field 'nodes'", "expected exactly one bias node, listed before the inputs")
        if len(self.outputs) != n_outputs:
            raise InputError(source, "field 'nodes'", f"expected {n_outputs} output nodes, found {len(self.outputs)}")


def round_weights_like_original(weights: np.ndarray) -> np.ndarray:
    """The original phenotype rounding: ``trunc(w * 1000 + 0.5) / 1000`` (C truncation toward zero)."""
    return np.trunc(np.asarray(weights, dtype=np.float64) * 1000.0 + 0.5) / 1000.0


@dataclass(frozen=True)
class PackedNetworks:
    """A batch of ``B`` networks as padded arrays (``N`` = max nodes, ``L`` = max enabled links).

    Attributes:
        n_nodes: ``(B,)`` int32 node count of each network.
        node_kind: ``(B, N)`` int32, 0 sensor, 1 hidden, 2 output (padding: 0).
        node_activation: ``(B, N)`` int32 activation code (:data:`ACTIVATIONS`).
        sensor_slot: ``(B, N)`` int32 sensor slot of each sensor node (bias = 0), -1 otherwise.
        in_start: ``(B, N)`` int32 offset of each node's first incoming link in ``link_src``.
        in_count: ``(B, N)`` int32 number of incoming enabled links of each node.
        link_src: ``(B, L)`` int32 node *index* (not id) of each link's source, grouped by destination
            and in connection-list order within a destination.
        link_weight: ``(B, L)`` float64 weights.
        output_index: ``(B, n_outputs)`` int32 node index of each output, in output order.
        compute_order: ``(B, N)`` int32 indices of the non-sensor nodes in node-list order
            (the first ``n_compute[b]`` entries are valid).
        n_compute: ``(B,)`` int32 number of non-sensor nodes.
        sensor_index: ``(B, S)`` int32 node index of the sensor in each slot (S = max sensors).
        n_sensors: ``(B,)`` int32 number of sensor nodes.
    """

    n_nodes: np.ndarray
    node_kind: np.ndarray
    node_activation: np.ndarray
    sensor_slot: np.ndarray
    in_start: np.ndarray
    in_count: np.ndarray
    link_src: np.ndarray
    link_weight: np.ndarray
    output_index: np.ndarray
    compute_order: np.ndarray
    n_compute: np.ndarray
    sensor_index: np.ndarray
    n_sensors: np.ndarray

    @property
    def batch_size(self) -> int:
        return int(self.n_nodes.shape[0])

    @property
    def max_nodes(self) -> int:
        return int(self.node_kind.shape[1])


@dataclass(frozen=True)
class FlatNetworks:
    """A batch of ``B`` networks as concatenated per-node and per-link arrays (what :func:`pack_flat` packs).

    Nodes of network ``b`` are ``node_*[node_offset[b] : node_offset[b] + node_count[b]]`` in pass order;
    links likewise with ``link_count``. Node references in links are node *ids*.

    Attributes:
        node_count: ``(B,)`` int64.
        node_id, node_kind, node_activation: ``(sum node_count,)`` int64 ids, kind codes
            (``KIND_SENSOR`` / ``KIND_HIDDEN`` / ``KIND_OUTPUT``), activation codes (:data:`ACTIVATIONS`).
        link_count: ``(B,)`` int64.
        link_src, link_dst: ``(sum link_count,)`` int64 node ids; ``link_weight`` float64; ``link_enabled`` bool.
    """

    node_count: np.ndarray
    node_id: np.ndarray
    node_kind: np.ndarray
    node_activation: np.ndarray
    link_count: np.ndarray
    link_src: np.ndarray
    link_dst: np.ndarray
    link_weight: np.ndarray
    link_enabled: np.ndarray

    def __len__(self) -> int:
        return int(self.node_count.shape[0])


def flatten_networks(networks: Sequence[Network]) -> FlatNetworks:
    """The :class:`FlatNetworks` of a sequence of :class:`Network` objects."""
    nodes = [n for net in networks for n in net.nodes]
    links = [c for net in networks for c in net.connections]
    n_nodes, n_links = len(nodes), len(links)
    return FlatNetworks(
        node_count=np.fromiter((len(net.nodes) for net in networks), np.int64, len(networks)),
        node_id=np.fromiter((n.id for n in nodes), np.int64, n_nodes),
        node_kind=np.fromiter((KIND_CODES[n.kind] for n in nodes), np.int64, n_nodes),
        node_activation=np.fromiter((ACTIVATIONS[n.activation] for n in nodes), np.int64, n_nodes),
        link_count=np.fromiter((len(net.connections) for net in networks), np.int64, len(networks)),
        link_src=np.fromiter((c.src for c in links), np.int64, n_links),
        link_dst=np.fromiter((c.dst for c in links), np.int64, n_links),
        link_weight=np.fromiter((c.weight for c in links), np.float64, n_links),
        link_enabled=np.fromiter((c.enabled for c in links), bool, n_links),
    )


def _offsets(counts: np.ndarray) -> np.ndarray:
    """Exclusive prefix sums: ``(B,)`` start of each group in a concatenation."""
    out = np.zeros(len(counts), np.int64)
    np.cumsum(counts[:-1], out=out[1:])
    return out


def _rank_in_row(mask: np.ndarray, row: np.ndarray, row_start: np.ndarray) -> np.ndarray:
    """For grouped elements, the rank of each ``mask`` element among the masked ones of its row."""
    before = np.concatenate([[0], np.cumsum(mask)])
    return before[1:][mask] - 1 - before[row_start][row[mask]]


def pack_networks(
    networks: Sequence[Network] | FlatNetworks,
    *,
    n_outputs: int = 2,
    round_weights: bool = False,
    min_nodes: int = 1,
    min_links: int = 1,
) -> PackedNetworks:
    """Pack ``networks`` into :class:`PackedNetworks` (see its docstring for shapes).

    Args:
        networks: the batch — :class:`Network` objects, a :class:`FlatNetworks`, or any object with a
            ``to_flat()`` method returning one (NEAT genome batches use this to skip building objects);
            each network must have exactly ``n_outputs`` output nodes.
        round_weights: apply the original code's phenotype weight rounding
            (:func:`round_weights_like_original`).
        min_nodes, min_links: lower bounds on the padded widths (keeps kernel shapes stable).
    """
    if isinstance(networks, FlatNetworks):
        flat = networks
    elif hasattr(networks, "to_flat"):
        flat = networks.to_flat()
    else:
        flat = flatten_networks(networks)
    batch = len(flat)
    if batch == 0:
        raise ValueError("pack_networks needs at least one network")
    # All networks at once with NumPy: a per-network Python loop cost ~30 µs each and dominated launches.
    n_nodes = flat.node_count.astype(np.int64)
    node_start = _offsets(n_nodes)
    node_row = np.repeat(np.arange(batch), n_nodes)
    node_col = np.arange(node_row.size) - node_start[node_row]
    width_nodes = max(min_nodes, int(n_nodes.max()))
    kind = flat.node_kind

    def scatter(rows, cols, values, width, dtype, fill=0):
        out = np.full((batch, width), fill, dtype)
        out[rows, cols] = values
        return out

    def ranked(mask):
        """``(rank within row, count per row)`` of the nodes selected by ``mask``."""
        return _rank_in_row(mask, node_row, node_start), np.bincount(node_row[mask], minlength=batch)

    is_sensor = kind == KIND_SENSOR
    sensor_rank, n_sensors = ranked(is_sensor)
    compute_rank, n_compute = ranked(~is_sensor)
    is_output = kind == KIND_OUTPUT
    output_rank, outputs = ranked(is_output)
    wrong = np.flatnonzero(outputs != n_outputs)
    if wrong.size:
        b = int(wrong[0])
        raise ValueError(f"network {b} has {int(outputs[b])} outputs, expected {n_outputs}")

    # Links: enabled only, node ids -> node indices, grouped by destination in connection-list order.
    link_row = np.repeat(np.arange(batch), flat.link_count.astype(np.int64))
    enabled = flat.link_enabled.astype(bool)
    link_row = link_row[enabled]
    id_span = int(max(flat.node_id.max(initial=0), flat.link_src.max(initial=0), flat.link_dst.max(initial=0))) + 1
    node_key = node_row * id_span + flat.node_id
    by_key = np.argsort(node_key, kind="stable")
    sorted_key = node_key[by_key]

    def local_index(ids):
        key = link_row * id_span + ids
        pos = np.minimum(np.searchsorted(sorted_key, key), max(sorted_key.size - 1, 0))
        if key.size and not np.array_equal(sorted_key[pos], key):
            b = int(link_row[np.flatnonzero(sorted_key[pos] != key)[0]])
            raise ValueError(f"network {b} has a connection to or from an unknown node id")
        return by_key[pos] - node_start[link_row]

    src = local_index(flat.link_src[enabled])
    dst = local_index(flat.link_dst[enabled])
    grouped = np.lexsort((dst, link_row))  # stable: connection-list order within a destination
    n_links = np.bincount(link_row, minlength=batch)
    width_links = max(min_links, int(n_links.max(initial=0)))
    link_col = np.arange(link_row.size) - _offsets(n_links)[link_row[grouped]]
    in_count = np.bincount(link_row * width_nodes + dst, minlength=batch * width_nodes).reshape(batch, width_nodes)
    in_start = np.cumsum(in_count, axis=1) - in_count
    in_start[np.arange(width_nodes)[None, :] >= n_nodes[:, None]] = 0

    link_weight = scatter(link_row[grouped], link_col, flat.link_weight[enabled][grouped], width_links, np.float64)
    if round_weights:
        link_weight = round_weights_like_original(link_weight)
    return PackedNetworks(
        n_nodes=n_nodes.astype(np.int32),
        node_kind=scatter(node_row, node_col, kind, width_nodes, np.int32),
        node_activation=scatter(node_row, node_col, flat.node_activation, width_nodes, np.int32),
        sensor_slot=scatter(node_row[is_sensor], node_col[is_sensor], sensor_rank, width_nodes, np.int32, -1),
        in_start=in_start.astype(np.int32),
        in_count=in_count.astype(np.int32),
        link_src=scatter(link_row[grouped], link_col, src[grouped], width_links, np.int32),
        link_weight=link_weight,
        output_index=scatter(node_row[is_output], output_rank, node_col[is_output], n_outputs, np.int32),
        compute_order=scatter(node_row[~is_sensor], compute_rank, node_col[~is_sensor], width_nodes, np.int32),
        n_compute=n_compute.astype(np.int32),
        sensor_index=scatter(node_row[is_sensor], sensor_rank, node_col[is_sensor], max(1, int(n_sensors.max())),
                             np.int32),
        n_sensors=n_sensors.astype(np.int32),
    )


#: Hidden activations :func:`random_network` draws from (all bounded, so recurrent nets stay finite).
RANDOM_HIDDEN_ACTIVATIONS = ("sigmoid", "sigmoid", "sigmoid", "tanh", "gaussian", "sine")


def random_network(rng: np.random.Generator, *, n_inputs: int = 10, n_outputs: int = 2, max_hidden: int = 6,
                   max_links: int = 40, unreachable_output: bool = False,
                   hidden_activations: Sequence[str] = RANDOM_HIDDEN_ACTIVATIONS) -> Network:
    """A random controller for tests and benchmarks: bias + ``n_inputs`` sensors, ``n_outputs`` outputs.

    Up to ``max_hidden`` hidden nodes in random positions of the node list (so the pass order is
    not topological), 5..``max_links`` random links (recurrent ones and self-loops included; about
    10 % disabled), weights uniform in [-3, 3], hidden activations drawn from ``hidden_activations``.
    With ``unreachable_output`` the last output gets no incoming link, which makes every activation
    call run the maximum number of passes.
    """
    n_hidden = int(rng.integers(0, max_hidden + 1))
    sensors = [Node(0, "bias", "identity")] + [Node(i, "input", "identity") for i in range(1, n_inputs + 1)]
    others = [Node(100 + i, "hidden", str(rng.choice(hidden_activations))) for i in range(n_hidden)]
    outputs = [Node(1000 + o, "output", "sigmoid") for o in range(n_outputs)]
    shuffled = others + outputs
    order = rng.permutation(len(shuffled))
    nodes = sensors + [shuffled[i] for i in order]
    ids = [n.id for n in nodes]
    dead = outputs[-1].id if unreachable_output else None
    targets = [n.id for n in shuffled if n.id != dead]
    conns = []
    for _ in range(int(rng.integers(5, max_links + 1))):
        src = int(rng.choice(ids))
        if src == dead:
            continue
        conns.append(Connection(src, int(rng.choice(targets)), float(rng.uniform(-3, 3)), bool(rng.random() > 0.1)))
    if rng.random() < 0.3:
        node = int(rng.choice(targets))
        conns.append(Connection(node, node, float(rng.uniform(-2, 2))))
    return Network(tuple(nodes), tuple(conns))
