"""An independent AC power flow for the tests: the MATPOWER file read with a few regular
expressions and a backward/forward sweep in NumPy (exact for a radial feeder with
constant-power loads), sharing no code with the Rust core."""

import pathlib
import re

import numpy as np


def read_case33bw(path: pathlib.Path):
    """Buses (number, Pd MW, Qd MVAr) and in-service branches (from, to, r p.u., x p.u.)
    of case33bw.m, with the file's own conversions (kW -> MW, ohm -> p.u.)."""
    text = pathlib.Path(path).read_text()

    def table(name):
        body = re.search(r"mpc\.%s\s*=\s*\[(.*?)\];" % name, text, re.S).group(1)
        rows = []
        for line in body.splitlines():
            line = line.split("%")[0].strip().rstrip(";")
            if line:
                rows.append([float(x) for x in line.split()])
        return np.array(rows)

    bus = table("bus")
    branch = table("branch")
    base_mva = float(re.search(r"mpc\.baseMVA\s*=\s*([\d.]+)", text).group(1))
    base_kv = bus[0, 9]
    z_base = (base_kv * 1e3) ** 2 / (base_mva * 1e6)
    live = branch[:, 10] == 1
    return {
        "base_mva": base_mva,
        "bus": bus[:, 0].astype(int),
        "pd_mw": bus[:, 2] / 1e3,
        "qd_mvar": bus[:, 3] / 1e3,
        "f": branch[live, 0].astype(int),
        "t": branch[live, 1].astype(int),
        "r": branch[live, 2] / z_base,
        "x": branch[live, 3] / z_base,
    }


def sweep(case, p_net_mw, q_net_mvar, tol=1e-14, max_iter=200):
    """Voltages (complex p.u., bus order) and series loss (kW) of the radial feeder with
    net injections `p_net_mw`, `q_net_mvar` per bus (generation positive), slack bus
    first at 1.0 p.u."""
    n = len(case["bus"])
    index = {b: i for i, b in enumerate(case["bus"])}
    children = [[] for _ in range(n)]
    z_to = np.zeros(n, dtype=complex)
    for f, t, r, x in zip(case["f"], case["t"], case["r"], case["x"]):
        children[index[f]].append(index[t])
        z_to[index[t]] = r + 1j * x
    order, stack = [], [0]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(children[i])
    assert len(order) == n, "not a connected radial feeder"
    s = (np.asarray(p_net_mw) + 1j * np.asarray(q_net_mvar)) / case["base_mva"]
    v = np.ones(n, dtype=complex)
    for _ in range(max_iter):
        i_inj = np.conj(s / v)  # injected current
        j = np.zeros(n, dtype=complex)  # current into each bus from its parent
        for i in reversed(order):
            j[i] = -i_inj[i] + sum(j[c] for c in children[i])
        v_new = v.copy()
        for i in order:
            for c in children[i]:
                v_new[c] = v_new[i] - z_to[c] * j[c]
        done = np.max(np.abs(v_new - v)) < tol
        v = v_new
        if done:
            break
    loss_kw = float(np.sum(np.abs(j[1:]) ** 2 * z_to[1:].real)) * case["base_mva"] * 1e3
    return v, loss_kw


def violation(vm, lo=0.95, hi=1.05):
    vm = np.asarray(vm)
    return float(np.sum(np.maximum(vm - hi, 0.0) + np.maximum(lo - vm, 0.0)))
