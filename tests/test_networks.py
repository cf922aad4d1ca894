"""The network exchange format and its packing for kernels."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ss_taichi.errors import InputError
from ss_taichi.networks import (
    ACTIVATIONS,
    Connection,
    Network,
    Node,
    activate_numpy,
    pack_networks,
    random_network,
    round_weights_like_original,
)


def seed_like_network(weight=0.5):
    nodes = [Node(1, "bias", "identity")] + [Node(i, "input", "identity") for i in range(2, 12)]
    nodes += [Node(12, "hidden"), Node(13, "output"), Node(14, "output")]
    conns = [Connection(i, 12, weight) for i in range(1, 12)] + [Connection(12, 13, 1.0), Connection(12, 14, -1.0)]
    return Network(tuple(nodes), tuple(conns))


def test_json_round_trip(tmp_path):
    net = random_network(np.random.default_rng(0))
    path = tmp_path / "net.json"
    net.save(path)
    assert Network.load(path) == net
    assert json.loads(path.read_text())["format"] == "ss_taichi.network/1"


@pytest.mark.parametrize("mutate, where", [
    (lambda d: d.update(format="other"), "field 'format'"),
    (lambda d: d["nodes"][0].update(kind="sensor"), "nodes[0].kind"),
    (lambda d: d["nodes"][12].update(activation="softplus"), "nodes[12].activation"),
    (lambda d: d["nodes"][3].update(id=1), "nodes[3].id"),
    (lambda d: d["connections"][0].update(src=99), "connections[0].src"),
    (lambda d: d["connections"][0].update(dst=1), "connections[0].dst"),
    (lambda d: d["connections"][0].update(weight="NaN"), "connections[0].weight"),
    (lambda d: d["connections"][0].update(enabled="yes"), "connections[0].enabled"),
    (lambda d: d.update(extra=1), "field 'extra'"),
])
def test_bad_network_files_name_the_field(tmp_path, mutate, where):
    data = seed_like_network().to_dict()
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(InputError) as info:
        Network.load(path)
    assert str(info.value).startswith(f"{path}: {where}: "), str(info.value)


def test_invalid_json_reports_the_line(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"format": "ss_taichi.network/1",\n "nodes": [}\n')
    with pytest.raises(InputError, match="line 2"):
        Network.load(path)


def test_interface_check():
    seed_like_network().check_interface(11, 2)
    with pytest.raises(InputError, match="expected 3 output nodes, found 2"):
        seed_like_network().check_interface(11, 3)
    with pytest.raises(InputError, match="expected 12 sensor nodes"):
        seed_like_network().check_interface(12, 2)


def test_packing_groups_links_by_destination_in_connection_order():
    nodes = (Node(0, "bias", "identity"), Node(5, "output"), Node(3, "hidden"), Node(7, "output"))
    conns = (Connection(0, 3, 1.0), Connection(3, 5, 2.0), Connection(0, 5, 3.0, enabled=False),
             Connection(5, 3, 4.0), Connection(3, 7, 5.0), Connection(3, 3, 6.0))
    packed = pack_networks([Network(nodes, conns)])
    # node indices: 0 bias, 1 output(5), 2 hidden(3), 3 output(7)
    assert packed.in_count[0].tolist() == [0, 1, 3, 1]
    start = packed.in_start[0]
    assert packed.link_src[0, start[2]:start[2] + 3].tolist() == [0, 1, 2]
    assert packed.link_weight[0, start[2]:start[2] + 3].tolist() == [1.0, 4.0, 6.0]
    assert packed.output_index[0].tolist() == [1, 3]
    assert packed.compute_order[0, :packed.n_compute[0]].tolist() == [1, 2, 3]
    assert packed.sensor_index[0, :packed.n_sensors[0]].tolist() == [0]


def test_original_weight_rounding_truncates_toward_zero():
    assert round_weights_like_original(np.array([-1.234, 1.2345, 0.0004, -0.0006])).tolist() == [
        -1.233, 1.235, 0.0, 0.0]


def test_activation_codes_match_their_formulas():
    x = np.linspace(-2, 2, 9)
    assert np.allclose(activate_numpy(ACTIVATIONS["sigmoid"], x), 1 / (1 + np.exp(-4.924273 * x)))
    assert np.allclose(activate_numpy(ACTIVATIONS["signed_sqrt"], x), np.sign(x) * np.sqrt(np.abs(x)))
    assert np.allclose(activate_numpy(ACTIVATIONS["gaussian"], x), np.exp(-x * x))
    assert activate_numpy(ACTIVATIONS["sigmoid"], 0.0) == 0.5


def reference_pack(networks, n_outputs=2, min_nodes=1, min_links=1):
    """One network at a time, straight from the PackedNetworks docstring (the vectorised packer's oracle)."""
    kind_code = {"bias": 0, "input": 0, "hidden": 1, "output": 2}
    rows = []
    for net in networks:
        index = {n.id: i for i, n in enumerate(net.nodes)}
        sensors = [i for i, n in enumerate(net.nodes) if n.is_sensor]
        incoming = [[c for c in net.connections if c.enabled and index[c.dst] == i] for i in range(len(net.nodes))]
        starts = np.cumsum([0] + [len(x) for x in incoming])[:-1]
        rows.append(dict(
            kind=[kind_code[n.kind] for n in net.nodes], act=[ACTIVATIONS[n.activation] for n in net.nodes],
            slot=[sensors.index(i) if i in sensors else -1 for i in range(len(net.nodes))],
            start=list(starts), count=[len(x) for x in incoming],
            src=[index[c.src] for x in incoming for c in x], weight=[c.weight for x in incoming for c in x],
            out=[i for i, n in enumerate(net.nodes) if n.kind == "output"],
            order=[i for i, n in enumerate(net.nodes) if not n.is_sensor], sensors=sensors))
    width_n = max(min_nodes, max(len(r["kind"]) for r in rows))
    width_l = max(min_links, max(len(r["src"]) for r in rows))
    width_s = max(len(r["sensors"]) for r in rows)

    def pad(key, width, fill=0, dtype=np.int32):
        return np.array([r[key] + [fill] * (width - len(r[key])) for r in rows], dtype)

    return dict(node_kind=pad("kind", width_n), node_activation=pad("act", width_n), sensor_slot=pad("slot", width_n, -1),
                in_start=pad("start", width_n), in_count=pad("count", width_n), link_src=pad("src", width_l),
                link_weight=pad("weight", width_l, dtype=np.float64), output_index=pad("out", n_outputs),
                compute_order=pad("order", width_n), sensor_index=pad("sensors", width_s),
                n_nodes=np.array([len(r["kind"]) for r in rows], np.int32),
                n_compute=np.array([len(r["order"]) for r in rows], np.int32),
                n_sensors=np.array([len(r["sensors"]) for r in rows], np.int32))


@pytest.mark.parametrize("seed", range(6))
def test_vectorised_packing_matches_per_network_reference(seed):
    rng = np.random.default_rng(seed)
    nets = [random_network(rng, unreachable_output=bool(rng.random() < 0.2)) for _ in range(int(rng.integers(1, 40)))]
    if seed == 0:
        nets[0] = Network(nets[0].nodes, ())  # no links at all
    min_nodes, min_links = int(rng.integers(1, 25)), int(rng.integers(1, 45))
    packed = pack_networks(nets, min_nodes=min_nodes, min_links=min_links)
    expected = reference_pack(nets, min_nodes=min_nodes, min_links=min_links)
    for name, want in expected.items():
        got = getattr(packed, name)
        assert got.dtype == want.dtype and np.array_equal(got, want), name


def test_packing_rejects_wrong_output_count():
    with pytest.raises(ValueError, match="network 1 has 1 outputs, expected 2"):
        net = seed_like_network()
        pack_networks([net, Network(net.nodes[:-1], net.connections[:-1])])
