"""The paper's Figure 5 as a runnable example: a point robot, door, key and lock, segmented.

A point robot goes through a door, to a key, then to a lock
(:func:`cst_bayes.domains.synthetic.point_robot`); three abstractions read its distance and
bearing to each object. CST segments the return into a chain of skills, one per object.
:func:`run` runs the online detector (Figure 4, the paper's method) and the exact offline
Viterbi, and writes into ``out``:

* ``chain.json``: the online chain (``SkillChain.to_json``);
* ``chain_exact.json``: the exact chain;
* ``chain.png``: its plot (return, state variables, dashed changepoints; Figure 5);
* ``report.md``: the segments, their abstractions and log evidence, and the comparison with the
  true segments and with the exact MAP;
* ``demo.csv`` and ``config.toml``: the inputs, so that
  ``cst-bayes segment out/demo.csv --config out/config.toml`` reproduces ``chain.json``.

``python -m cst_bayes.cli.demo --example figure5`` runs it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from cst_bayes.segmentation.chain import SkillChain

__all__ = ["compare_with_truth", "report", "run"]


def compare_with_truth(chain: SkillChain, truth: Sequence[tuple[int, int, str]]) -> list[dict]:
    """Match every true segment to the detected segment that overlaps it most.

    Returns one row per true segment: its start, end and object, the matched segment's start,
    end and abstraction, the changepoint offset (detected start - true start) and whether the
    abstraction is the true object's.
    """
    rows = []
    for s, e, name in truth:
        best = max(chain, key=lambda seg: min(e, seg.end) - max(s, seg.start))
        rows.append({"true_start": s, "true_end": e, "object": name, "start": best.start,
                     "end": best.end, "abstraction": best.abstraction,
                     "offset": best.start - s, "match": best.abstraction == name})
    return rows


_ROUNDING_NOTE = (
    "On one segmentation the two values can differ only by floating-point rounding: the "
    "detectors accumulate the same sufficient statistics in a different order (batched or "
    "not), and with near-exact fits (tiny residual y against a tiny noise-prior scale u) the "
    "evidence term -(n + v)/2 log(y + u) amplifies that rounding."
)


def _table(header: Sequence[str], rows: Sequence[Sequence]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(x) for x in row) + " |" for row in rows]
    return out


def report(chain: SkillChain, exact_chain: SkillChain, truth, config, seed: int) -> str:
    """The markdown report of one run."""
    T = chain.segments[-1].end
    lines = [
        "# CST demo: the paper's Figure 5 (door, key, lock)", "",
        f"A point robot (seed {seed}, {T} steps at 8 Hz, reward -1 per step) goes through a "
        "door, picks up a key and takes it to a lock. Abstractions: "
        + ", ".join(f"`{a['name']}` ({', '.join(a['columns'])}; {a['basis']} order "
                    f"{a.get('order', '-')})" for a in config.abstractions)
        + f". Expected skill length k = {config.expected_length:g}, N = "
          f"{config.max_particles}, M = {config.resample_to}, resampler "
          f"{config.resampler}.", "",
        f"## Skill chain (online detector, Figure 4): {len(chain)} skills, "
        f"log MAP {chain.log_map:.4f}", "",
    ]
    lines += _table(["#", "start", "end", "steps", "abstraction", "log evidence"],
                    [(i + 1, s.start, s.end, s.n, s.abstraction, f"{s.log_evidence:.3f}")
                     for i, s in enumerate(chain)])
    rows = compare_with_truth(chain, truth)
    n_match = sum(r["match"] for r in rows)
    worst = max(abs(r["offset"]) for r in rows[1:]) if len(rows) > 1 else 0
    lines += ["", "## Against the true segments", ""]
    lines += _table(["object", "true [start, end)", "detected [start, end)", "abstraction",
                     "changepoint offset", "right abstraction"],
                    [(r["object"], f"[{r['true_start']}, {r['true_end']})",
                      f"[{r['start']}, {r['end']})", r["abstraction"], r["offset"],
                      "yes" if r["match"] else "no") for r in rows])
    lines += ["", f"{n_match} of {len(rows)} true segments got the right abstraction; "
              f"{len(chain)} skills were found for {len(truth)} true segments; the largest "
              f"changepoint offset is {worst} steps.", ""]
    same = (exact_chain.changepoints == chain.changepoints
            and exact_chain.abstractions == chain.abstractions)
    lines += ["## Against the exact MAP (offline Viterbi, no pruning)", "",
              f"Exact: {len(exact_chain)} skills, changepoints {exact_chain.changepoints}, "
              f"abstractions {exact_chain.abstractions}, log MAP {exact_chain.log_map:.4f}.",
              "The online detector found " + ("the same segmentation" if same else
                                               "a different segmentation")
              + f" (log MAP difference {chain.log_map - exact_chain.log_map:+.2e}).", "",
              *([_ROUNDING_NOTE, ""] if same and chain.log_map != exact_chain.log_map else []),
              "![chain](chain.png)", "",
              "Reproduce with the command line:", "",
              "```", "cst-bayes segment demo.csv --config config.toml --out chain.json "
              "--plot chain.png", "```", ""]
    return "\n".join(lines)


def run(out: Path, seed: int = 0, quiet: bool = False) -> dict:
    """Generate, segment and write everything; returns the chains and the truth."""
    import matplotlib

    matplotlib.use("Agg")

    from cst_bayes.domains import synthetic
    from cst_bayes.output import figure_bytes, write_all
    from cst_bayes.plotting import plot_chain
    from cst_bayes.segmentation.pipeline import segment

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frame, truth = synthetic.point_robot(seed)
    config = synthetic.example_config().replace(seed=seed)
    demo = config.demonstration(frame, "demo")
    library = config.build_library()
    chain = segment(demo, config, method="online", library=library)
    exact_chain = segment(demo, config, method="exact", library=library)
    png = figure_bytes(plot_chain(chain, demo, library), "chain.png", dpi=120)
    text = report(chain, exact_chain, truth, config, seed)
    files = {
        "demo.csv": frame.to_csv(index=False),
        "config.toml": config.to_toml(),
        "chain.json": chain.to_json(),
        "chain_exact.json": exact_chain.to_json(),
        "chain.png": png,
        "report.md": text,
    }
    write_all((out / name, payload) for name, payload in files.items())
    if not quiet:
        print(f"CST demo (Figure 5, seed {seed}): {len(frame)} steps -> {len(chain)} skills")
        for s in chain:
            print(f"  [{s.start:4d}, {s.end:4d})  {s.abstraction:<6s} log evidence "
                  f"{s.log_evidence:9.3f}")
        print(f"  true segments: {[(s, e, o) for s, e, o in truth]}")
        print(f"  log MAP online {chain.log_map:.4f}, exact {exact_chain.log_map:.4f}")
        print(f"wrote {', '.join(str(out / n) for n in files)}")
    return {"chain": chain, "exact": exact_chain, "truth": truth, "files": list(files)}
