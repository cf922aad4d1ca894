"""Random maze controllers for kernel tests: hidden nodes, recurrent links, self-loops, odd activations."""

from __future__ import annotations

import numpy as np

from ss_taichi.networks import Connection, Network, Node

HIDDEN_ACTIVATIONS = ("sigmoid", "sigmoid", "sigmoid", "tanh", "gaussian", "sine")


def random_network(rng: np.random.Generator, *, max_hidden: int = 6, max_links: int = 40,
                   unreachable_output: bool = False) -> Network:
    """A random 11-sensor, 2-output network. Node ids are shuffled; non-sensor order is random."""
    n_hidden = int(rng.integers(0, max_hidden + 1))
    sensors = [Node(0, "bias", "identity")] + [Node(i, "input", "identity") for i in range(1, 11)]
    others = [Node(100 + i, "hidden", str(rng.choice(HIDDEN_ACTIVATIONS))) for i in range(n_hidden)]
    others += [Node(200, "output", "sigmoid"), Node(201, "output", "sigmoid")]
    order = rng.permutation(len(others))
    nodes = sensors + [others[i] for i in order]
    ids = [n.id for n in nodes]
    targets = [n.id for n in others if not (unreachable_output and n.id == 201)]
    conns = []
    for _ in range(int(rng.integers(5, max_links + 1))):
        src = int(rng.choice(ids))
        if unreachable_output and src == 201:
            continue
        dst = int(rng.choice(targets))
        conns.append(Connection(src, dst, float(rng.uniform(-3, 3)), bool(rng.random() > 0.1)))
    if rng.random() < 0.3 and others:
        node = others[int(rng.integers(len(others)))].id
        if not (unreachable_output and node == 201):
            conns.append(Connection(node, node, float(rng.uniform(-2, 2))))
    return Network(tuple(nodes), tuple(conns))
