"""CPPNs (Stanley 2007) on NEAT genomes, decoded into voxel robots (thesis §2.2.2, §4.2.1, Fig. 4.10).

A CPPN is a :class:`ss_taichi.evo.neat.Genome` with the :data:`CPPN_LAYOUT` node ids: bias (id 1), inputs
``x, y, z, d`` (ids 2..5), outputs 7..11 (id 6 is the maze layout's seed hidden node and stays unused) and hidden
nodes from id 12 on. The genome code is the maze work's; only the node activations are new. A hidden node's
activation is drawn once, when the node id is created (``softbody-domain.md`` §3: Cheney's "extra activation
functions"), from :data:`HIDDEN_ACTIVATIONS`; because node ids are run-wide historical markings (the innovation
tracker reuses the id of the same split), the activation is stored per run in a ``{node id: name}`` table
(:class:`ActivationTable`) rather than in each genome, and written beside the genome when it is saved.

Decoding (:func:`decode`): each voxel ``(i, j, k)`` of an ``n × n × n`` lattice is queried with
``x = -1 + 2i/(n-1)`` (likewise y, z; 0 when n = 1), ``d = sqrt(x² + y² + z²)`` (distance from the lattice
centre) and the bias input ``bias_value``. Outputs use the signed sigmoid ``2/(1+e^-x) - 1`` (Table A.5 "Signed
Activation 1"). Output 0 ≤ 0 means empty; otherwise the material is ``1 + argmax`` of outputs 1..4 (thesis
Fig. 4.10; ids of :mod:`ss_taichi.softbody.robot`: 1 soft, 2 stiff, 3 active, 4 counter-phase active). Only the
largest 6-connected component is kept; a lattice with no voxel decodes to an all-zero array (the caller gives it
the lowest score).

The network is feed-forward (recurrent links are never added, ``recur_only_prob = 0``), so one pass in
topological order is exact; Table A.5's "extra activation updates" only matter for recurrent networks. Add-link
alone cannot close a cycle, but crossover (A→B from one parent, B→A from the other) and re-enabling a disabled
link can: :func:`make_feed_forward` disables, in gene (innovation) order, every enabled link that would close one
— the older link wins — and the search applies it to every genome before decoding it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ss_taichi.evo.neat import Genome, Layout
from ss_taichi.softbody.robot import largest_component

__all__ = [
    "CPPN_LAYOUT", "ACTIVATIONS", "HIDDEN_ACTIVATIONS", "ActivationTable", "cppn_seed_genome", "lattice_inputs",
    "activate", "decode", "genome_to_dict", "genome_from_dict", "make_feed_forward",
]

#: bias 1, inputs x, y, z, d = 2..5, (unused seed-hidden id 6), outputs 7..11 (empty/filled, 4 materials).
CPPN_LAYOUT = Layout(n_inputs=4, n_outputs=5)


def _signed_sigmoid(x):
    return 2.0 / (1.0 + np.exp(-x)) - 1.0


#: Activation name -> vectorised function.
ACTIVATIONS = {
    "sigmoid": _signed_sigmoid,
    "sine": np.sin,
    "cosine": np.cos,
    "gaussian": lambda x: np.exp(-x * x),
    "linear": lambda x: x,
    "square": lambda x: x * x,
    "signed_sqrt": lambda x: np.sign(x) * np.sqrt(np.abs(x)),
}
#: Hidden-node activation set (softbody-domain.md §3, Cheney's set without one's complement).
HIDDEN_ACTIVATIONS = ("sigmoid", "sine", "cosine", "gaussian", "linear", "square", "signed_sqrt")


@dataclass
class ActivationTable:
    """Run-wide ``{hidden node id: activation name}``; new ids get a uniformly drawn activation."""

    names: dict[int, str] = field(default_factory=dict)
    choices: tuple[str, ...] = HIDDEN_ACTIVATIONS

    def assign(self, genome: Genome, rng: np.random.Generator) -> None:
        """Draw an activation for every hidden node of ``genome`` not seen before (ascending id order)."""
        for node in genome.hidden:
            if node not in self.names:
                self.names[node] = self.choices[int(rng.integers(len(self.choices)))]

    def of(self, genome: Genome) -> dict[int, str]:
        """The activations of ``genome``'s hidden nodes."""
        return {h: self.names[h] for h in genome.hidden}


def cppn_seed_genome(layout: Layout = CPPN_LAYOUT) -> Genome:
    """Minimal CPPN: every sensor (bias and inputs) linked to every output, zero weights, no hidden node.

    Innovations ``1..n_sensors·n_outputs`` in (output, sensor) order; weights are set by ``spawn_genome``.
    """
    sensors = list(range(1, layout.n_sensors + 1))
    src = [s for _ in layout.output_ids for s in sensors]
    dst = [o for o in layout.output_ids for _ in sensors]
    g = len(src)
    return Genome(np.arange(1, g + 1), src, dst, np.zeros(g), np.zeros(g), np.ones(g, bool), np.zeros(g, bool), (),
                  layout)


def lattice_inputs(res: int, bias_value: float = 1.0) -> np.ndarray:
    """``(res³, 5)`` CPPN inputs (bias, x, y, z, d) in voxel order x fastest, then y, then z.

    Row ``i + res·j + res²·k`` belongs to voxel ``[i, j, k]``.
    """
    c = np.zeros(1) if res == 1 else -1.0 + 2.0 * np.arange(res) / (res - 1)
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    x, y, z = x.ravel(), y.ravel(), z.ravel()
    d = np.sqrt(x * x + y * y + z * z)
    return np.column_stack([np.full(x.shape, float(bias_value)), x, y, z, d])


def make_feed_forward(genome: Genome) -> int:
    """Disable the enabled links that close a cycle, in place; returns how many were disabled.

    Links are accepted in gene order (innovation order, oldest first); a link ``a → b`` is disabled when ``a == b``
    or ``a`` is already reachable from ``b`` through accepted links. A genome without cycles is left unchanged.
    """
    children: dict[int, list[int]] = {}

    def reaches(start: int, goal: int) -> bool:
        stack, seen = [start], {start}
        while stack:
            node = stack.pop()
            if node == goal:
                return True
            for nxt in children.get(node, ()):
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append(nxt)
        return False

    disabled = 0
    for i in np.flatnonzero(genome.enabled):
        a, b = int(genome.src[i]), int(genome.dst[i])
        if reaches(b, a):          # also true for a self-loop (a == b)
            genome.enabled[i] = False
            disabled += 1
        else:
            children.setdefault(a, []).append(b)
    return disabled


def _topological_order(genome: Genome) -> list[int]:
    """Hidden and output node ids in an order where every enabled link goes forward (Kahn's algorithm)."""
    lay = genome.layout
    targets = [*genome.hidden, *lay.output_ids]
    mask = genome.enabled
    src, dst = genome.src[mask].tolist(), genome.dst[mask].tolist()
    sensors = set(range(1, lay.n_sensors + 1))
    indeg = {n: 0 for n in targets}
    out: dict[int, list[int]] = {}
    for a, b in zip(src, dst):
        if a in sensors:
            continue
        indeg[b] = indeg.get(b, 0) + 1
        out.setdefault(a, []).append(b)
    ready = sorted(n for n in targets if indeg[n] == 0)
    order = []
    while ready:
        n = ready.pop(0)
        order.append(n)
        for b in out.get(n, ()):
            indeg[b] -= 1
            if indeg[b] == 0:
                ready.append(b)
        ready.sort()
    if len(order) != len(targets):
        raise ValueError("CPPN genome has a cycle among its enabled links; CPPNs must be feed-forward")
    return order


def activate(genome: Genome, activations: dict[int, str], inputs: np.ndarray) -> np.ndarray:
    """Evaluate the CPPN on ``(q, 5)`` inputs (bias, x, y, z, d); returns ``(q, n_outputs)`` float64.

    A node's value is its activation applied to the weighted sum of its enabled incoming links; sensors pass their
    input through; outputs use the signed sigmoid.
    """
    lay = genome.layout
    inputs = np.asarray(inputs, np.float64)
    q = inputs.shape[0]
    values: dict[int, np.ndarray] = {i + 1: inputs[:, i] for i in range(lay.n_sensors)}
    mask = genome.enabled
    incoming: dict[int, list[tuple[int, float]]] = {}
    for a, b, w in zip(genome.src[mask].tolist(), genome.dst[mask].tolist(), genome.weight[mask].tolist()):
        incoming.setdefault(b, []).append((a, w))
    outputs = set(lay.output_ids)
    for node in _topological_order(genome):
        total = np.zeros(q)
        for a, w in incoming.get(node, ()):
            total += w * values[a]
        name = "sigmoid" if node in outputs else activations[node]
        values[node] = ACTIVATIONS[name](total)
    return np.column_stack([values[o] for o in lay.output_ids])


def decode(genome: Genome, activations: dict[int, str], res: int, bias_value: float = 1.0,
           inputs: np.ndarray | None = None) -> np.ndarray:
    """Decode a CPPN into an ``(res, res, res)`` int8 material lattice indexed ``[x, y, z]`` (0 = empty).

    Keeps the largest 6-connected component (:func:`ss_taichi.softbody.robot.largest_component`); returns all
    zeros when no voxel is filled. ``inputs`` may pass a cached :func:`lattice_inputs` array.
    """
    if inputs is None:
        inputs = lattice_inputs(res, bias_value)
    out = activate(genome, activations, inputs)
    filled = out[:, 0] > 0.0
    material = (1 + np.argmax(out[:, 1:], axis=1)).astype(np.int8)
    flat = np.where(filled, material, 0).astype(np.int8)
    lattice = flat.reshape(res, res, res).transpose(2, 1, 0)  # rows are x fastest -> [z, y, x] -> [x, y, z]
    return largest_component(np.ascontiguousarray(lattice))


def genome_to_dict(genome: Genome, activations: dict[int, str]) -> dict:
    """A JSON document of a CPPN genome (format ``ss_taichi.cppn/1``) with its hidden-node activations."""
    return {
        "format": "ss_taichi.cppn/1",
        "layout": {"n_inputs": genome.layout.n_inputs, "n_outputs": genome.layout.n_outputs},
        "inputs": ["bias", "x", "y", "z", "d"],
        "output_ids": list(genome.layout.output_ids),
        "hidden": [{"id": int(h), "activation": activations[h]} for h in genome.hidden],
        "genes": [{"innovation": int(i), "src": int(s), "dst": int(d), "weight": float(w), "mutnum": float(m),
                   "enabled": bool(e)}
                  for i, s, d, w, m, e in zip(genome.innov, genome.src, genome.dst, genome.weight, genome.mutnum,
                                              genome.enabled)],
    }


def genome_from_dict(doc: dict) -> tuple[Genome, dict[int, str]]:
    """Inverse of :func:`genome_to_dict`: ``(genome, {hidden id: activation})``."""
    lay = Layout(**doc["layout"])
    genes = doc["genes"]
    cols = {k: [g[k] for g in genes] for k in ("innovation", "src", "dst", "weight", "mutnum", "enabled")}
    hidden = {int(h["id"]): str(h["activation"]) for h in doc["hidden"]}
    genome = Genome(cols["innovation"], cols["src"], cols["dst"], cols["weight"], cols["mutnum"], cols["enabled"],
                    np.zeros(len(genes), bool), tuple(hidden), lay)
    return genome, hidden
