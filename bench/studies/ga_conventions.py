"""Why the GA's throughput differs from the published 295.9 Mbit: the authors' GA-code conventions.

MODEL.md section 9 lists two places where the authors' GA code evaluates the model differently
from skycache (and from their own BCD code): it checks (29d) only for the whole horizon instead of
cumulatively, and it takes the channel of slot n at the slot's start point q[n-1] instead of its
end point q[n]. This diagnostic runs the numpy GA with the fitness of MODEL.md section 6 evaluated
under those conventions, composed from the reference functions of :mod:`kernels.numpy_backend`
(nothing new is modelled), and prints the best total throughput of each variant::

    python -m skycache.bench.studies.ga_conventions --generations 10000 --seeds 0

The variant is passed to the GA as its ``evaluate`` (initial population, fitness of the numpy
engine, choice of the returned individuals); each result's ``evaluation`` is still the unmodified
reference's, so the table shows how far a point that is optimal under the authors' conventions is
from feasible under MODEL.md.
"""

from __future__ import annotations

import argparse

import numpy as np

import skycache.kernels.numpy_backend as nb
from skycache.evaluation import Evaluation
from skycache.ga import GAConfig, run_ga_batch
from skycache.scenario import Scenario

VARIANTS = {
    "skycache (docs/model.md)": (True, "end"),
    "(29d) total only": (False, "end"),
    "channel at slot start": (True, "start"),
    "both (authors' GA code)": (False, "start"),
}
"""Variant -> ((29d) cumulative?, channel point of slot n)."""


def variant_evaluate(cumulative: bool, channel: str):
    """:func:`kernels.numpy_backend.evaluate` with (29d) total-only and/or the channel at q[n-1]."""

    def evaluate(sc: Scenario, q, tau, Pu, Ps) -> Evaluation:
        ref = nb.evaluate(sc, q, tau, Pu, Ps)
        q = np.asarray(q, dtype=float)
        dsu, ddu = nb.distances(sc, q[..., :-1, :] if channel == "start" else q[..., 1:, :])
        Rd = nb.sink_rate(sc, Ps, Pu, dsu, ddu)
        F = np.sum(tau * sc.dt * Rd, axis=-1)
        uplink = np.sum(tau * sc.dt * nb.uplink_rate(sc, Ps, dsu), axis=-1)
        spent = sc.flight_energy_scale * ref.E_fly + nb.radio_energy(sc, tau, Pu)
        gained = nb.harvested_energy(sc, tau, dsu)
        if cumulative:
            slack = nb.relaxed(np.cumsum(spent, -1), sc.E0 + np.cumsum(gained, -1)).min(axis=-1)
        else:
            slack = nb.relaxed(spent.sum(-1), sc.E0 + gained.sum(-1))
        tol = ref.tol
        ok = {k: ref.margins[k] >= -tol for k in ("speed", "endpoints", "box", "bounds")}
        ok["energy"] = slack >= -tol
        ok["29b"] = nb.relaxed(F, uplink + sc.c_r * sc.S) >= -tol
        ok["29c"] = nb.relaxed(sc.S, F) >= -tol
        hard = np.logical_and.reduce(
            [ok[k] for k in ("speed", "endpoints", "box", "bounds", "energy", "29b")]
        )
        fitness = np.where(hard, np.where(ok["29c"], F, sc.penalty * F), 0.0)
        return Evaluation(
            Ru=ref.Ru,
            Rd=Rd,
            E_fly=ref.E_fly,
            E_tx=ref.E_tx,
            E_h=gained,
            D=ref.D,
            throughput=F,
            uplink=uplink,
            fitness=fitness,
            feasible=hard & ok["29c"],
            constraints=ok,
            margins={**ref.margins, "energy": slack},
            first_violation_29d=ref.first_violation_29d,
            tol=tol,
        )

    return evaluate


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--generations", type=int, default=10_000)
    parser.add_argument("--seeds", default="0", help="comma-separated seeds")
    parser.add_argument("--T", type=float, default=20.0)
    args = parser.parse_args(argv)
    sc = Scenario.preset("reference", T=args.T)
    seeds = [int(s) for s in args.seeds.split(",")]
    cfg = GAConfig(operators="paper", max_generations=args.generations, history_every=100)
    print(f"GA numpy, reference preset, T = {args.T:g} s, {args.generations} generations, seeds {seeds}")
    print(
        "| variant | its own best total [Mbit] | re-evaluated by docs/model.md [Mbit] | feasible under docs/model.md |"
    )
    print("|---|---|---|---|")
    for name, (cumulative, channel) in VARIANTS.items():
        fn = variant_evaluate(cumulative, channel)
        results = run_ga_batch([sc], cfg, seeds, evaluate=fn)
        own = [
            float(fn(sc, r.solution.q, r.solution.tau, r.solution.Pu, r.solution.Ps).fitness.sum()) / 1e6
            for r in results
        ]
        ref = [r.evaluation for r in results]
        print(
            f"| {name} | {np.mean(own):.2f} | {np.mean([e.fitness.sum() / 1e6 for e in ref]):.2f} | "
            f"{sum(bool(e.feasible.all()) for e in ref)}/{len(ref)} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
