"""One pandapower AC power flow of the same feeder, for comparison with the steps/s of
steps_per_second.py (run in a separate environment: `pip install pandapower`).

    python python/bench/pandapower_pf.py [--runs 200]"""

import argparse
import statistics
import time

import pandapower as pp
import pandapower.networks as pn


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=200)
    args = p.parse_args()
    net = pn.case33bw()
    pp.runpp(net)  # warm: imports, numba compilation if present
    loss_kw = float(net.res_line.pl_mw.sum()) * 1e3
    times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        pp.runpp(net)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    try:
        import numba  # noqa: F401
        jit = "with numba"
    except ImportError:
        jit = "without numba"
    print(f"pandapower {pp.__version__} runpp(case33bw) {jit}: median {med * 1e3:.2f} ms "
          f"({1 / med:,.0f} power flows/s, {args.runs} runs); loss {loss_kw:.2f} kW, "
          f"vmin {net.res_bus.vm_pu.min():.5f} p.u.")


if __name__ == "__main__":
    main()
