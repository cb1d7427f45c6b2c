"""The four-rooms hierarchy (paper sections 2.5.2, 2.6-2.8, Figures 1, 11-13) against a flat VIN.

    python -m experiments.four_rooms                     # quick preset (minutes on a laptop CPU)
    python -m experiments.four_rooms --preset paper      # 33x33, 5000 x 10 pairs, 20x20 kernels
    python -m experiments.four_rooms --preset tiny       # about a minute: every step on 9x9 maps (a plumbing check; too small to learn)
    python -m experiments.four_rooms --preset e2e        # quick, then both levels fine-tuned together
    python -m experiments.four_rooms --meta-kernel 31 --meta-epochs 20 --resume

Builds the data (:mod:`vin_jax.hierarchy.data`), trains the 9 sub-controllers (stacked, vmapped),
then the metacontroller (large kernels, options only), then a flat 8-move VIN on the same pairs
(``training.train``), with per-epoch learning curves on a validation split (held-out layouts and
pairs drawn by the same code, none equal to a training or test layout, ``--val-maps``), and
evaluates hierarchical rollouts once on the held-out test pairs: with both levels
learned, and with one or both levels replaced by the exact experts (to see where failures come
from). Writes under ``runs/four_rooms/<preset>/``: one folder per model (config, metrics,
checkpoints), ``results.json``, ``summary.md`` and the pictures (observation, the
metacontroller's reward and value images, a plan with its option boundaries, a sub-controller's
value image).
"""

from __future__ import annotations

import dataclasses
import logging
import sys
from pathlib import Path

from experiments import cli
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import evaluation as he
from vin_jax.hierarchy import train as ht
from vin_jax.models import vin
from vin_jax.pipelines import common, hierarchy
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)


FourRoomsExperiment = hierarchy.HierarchyConfig


PRESETS = {
    "quick": FourRoomsExperiment(
        maps=200,
        test_maps=50,
        val_maps=50,
        sub_l_h=32,
        sub_epochs=8,
        meta_l_h=32,
        meta_epochs=5,
        flat_l_h=32,
        flat_epochs=8,
    ),
    "paper": FourRoomsExperiment(test_maps=5000, flat_epochs=30),
    # Seconds on a CPU: every step of run() on 9x9 four-rooms maps (the tests run it end to end).
    "tiny": FourRoomsExperiment(
        size=9,
        max_gaps=2,
        maps=6,
        test_maps=6,  # as maps: the splits share one compiled data generator
        val_maps=3,
        pairs=2,
        sub_starts=2,
        sub_l_h=8,
        sub_epochs=1,
        sub_batch_size=4,
        meta_kernel=5,
        meta_k=3,
        meta_l_h=8,
        meta_epochs=1,
        meta_batch_size=4,
        flat_l_h=8,
        flat_epochs=1,
        flat_batch_size=4,
        e2e_epochs=1,
        e2e_batch_size=4,
        impl="reference",  # compiles faster than the fast paths
    ),
}
# The quick hierarchy, then both levels fine-tuned together (no flat VIN), on 200 test layouts.
PRESETS["e2e"] = dataclasses.replace(PRESETS["quick"], test_maps=200, e2e_epochs=4, flat=False)


def run(exp: FourRoomsExperiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """:func:`vin_jax.pipelines.hierarchy.train_and_evaluate`, then ``summary.md`` (printed)."""
    results = hierarchy.train_and_evaluate(exp, out_dir, resume=resume, command=command)
    (out_dir / "summary.md").write_text(summary_markdown(results))
    print(summary_markdown(results))
    return results


def _at_most(x: float | None, bound: float) -> bool:
    """``x <= bound``; False for a missing value (None, or NaN: no successes)."""
    return x is not None and x <= bound


def _validation_line(r: dict) -> list[str]:
    """The summary's note on the validation split (none for a run without one)."""
    pairs = r.get("data", {}).get("validation_pairs")
    if not pairs:
        return []
    return [
        f"Learning curves on a validation split ({r['experiment']['val_maps']} layouts, {pairs} "
        "pairs, none equal to a training or test layout); the held-out test pairs below are read "
        "once, by the final evaluation.",
        "",
    ]


def summary_markdown(r: dict) -> str:
    """The summary of ``results.json``: targets, hierarchical rollouts, the flat VIN."""
    exp = r["experiment"]
    h = r["hierarchy"]
    learned = h["learned"]
    lines = [
        f"# Four rooms {exp['size']}x{exp['size']}: {exp['maps']}x{exp['pairs']} train pairs, "
        f"{learned['pairs']} held-out pairs ({r['date']}, {r['machine']})",
        "",
        f"Metacontroller: {exp['meta_kernel']}x{exp['meta_kernel']} kernels, K={exp['meta_k']}, "
        f"l_h={exp['meta_l_h']}; sub-controllers: 3x3, K={exp['sub_k'] or exp['size'] // 2 + 4}, "
        f"l_h={exp['sub_l_h']}; option cap {r['option_cap']} moves; budget 2 x the option-level optimum.",
        "",
        *_validation_line(r),
        "## Targets",
        "",
        f"- success >= 99% on held-out pairs: **{common.pct(learned['success'])}** "
        f"({'met' if learned['success'] >= 0.99 else 'not met'})",
        f"- mean primitive length <= 1.05 x BFS (mean over solved pairs of length / BFS "
        f"length): **{common.num(learned['length_ratio_bfs'])}** "
        f"(standard error {common.num(learned.get('length_ratio_bfs_se'))}) "
        f"({'met' if _at_most(learned['length_ratio_bfs'], 1.05) else 'not met'}); the option-level "
        f"optimum's own ratio: {common.num(h['expert']['length_ratio_bfs'])} (all pairs), "
        f"{common.num(learned['smdp_ratio_bfs_on_successes'])} (on the pairs the hierarchy solved). "
        f"Total moves / total BFS moves: {common.num(learned['length_ratio_bfs_of_means'])} (option-level "
        f"optimum: {common.num(h['expert']['length_ratio_bfs_of_means'])}).",
        "- against the option-level optimum, pair by pair: "
        f"{learned.get('pairs_longer_than_option_level', '-')} solved pairs longer, "
        f"{learned.get('pairs_shorter_than_option_level', '-')} shorter; excess of the ratio "
        f"{common.num(learned.get('ratio_excess_over_option_level'), '+.4f')}, of which "
        f"{common.num(learned.get('ratio_excess_from_worst_1pct'), '+.4f')} from the worst 1% "
        "of pairs.",
        "",
        "## Hierarchical rollouts",
        "",
        "| plan | success | length / BFS | length / option-level | = BFS length | option acc. "
        "| option acc. (>1 choice) | decisions | failures: hit / strayed / stuck / cap / sub "
        "detour / wrong option / budget |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    names = {
        "learned": "learned meta + learned subs",
        "expert_meta": "expert meta + learned subs",
        "expert_sub": "learned meta + BFS subs",
        "expert": "expert meta + BFS subs",
    }
    for key, v in h.items():
        f = v["failure_breakdown"]
        lines.append(
            f"| {names[key]} | {common.pct(v['success'])} | {common.num(v['length_ratio_bfs'])} | "
            f"{common.num(v['length_ratio_smdp'])} | {common.pct(v['bfs_length_fraction'])} | "
            f"{common.pct(v['option_accuracy'])} | {common.pct(v['option_accuracy_with_choice'])} | "
            f"{v['decisions_per_pair']:.2f} | " + " / ".join(str(f[k]) for k in he.FAILURES) + " |"
        )
    m = r["metacontroller"]
    lines += [
        "",
        f"Metacontroller at the expert's decision states ({m['decision_states']}): label "
        f"{common.pct(m['label_accuracy'])}, optimal option {common.pct(m['optimal_accuracy'])}; with more "
        f"than one available option ({m['states_with_choice']}): "
        f"{common.pct(m['optimal_accuracy_with_choice'])}; at the pairs' starts ({m['start_states']}): "
        f"{common.pct(m['optimal_accuracy_start'])}, at later decision states ({m['later_states']}): "
        f"{common.pct(m['optimal_accuracy_later'])}.",
        "",
        "| sub-controller | held-out starts | reaches a target | in BFS distance | state acc. |",
        "|---|---|---|---|---|",
    ]
    for s in r["subcontrollers"]:
        lines.append(
            f"| {s['option']} | {s['pairs']} | {common.pct(s['success'])} | "
            f"{common.pct(s['strict_success'])} | {common.pct(s['state_accuracy'])} |"
        )
    ts = r["train_seconds"]
    lines += _end_to_end_lines(r)
    lines += ["", "## Flat VIN on the same pairs", ""]
    if "flat" in r:
        f = r["flat"]
        lines += [
            f"Flat VIN (3x3, 8 moves, K={f['k']}, l_h={exp['flat_l_h']}): loose success (goal "
            f"within 2 x BFS) {common.pct(f['loose_success'])}, strict (exactly BFS) "
            f"{common.pct(f['strict_success'])}, length / BFS {common.num(f['length_ratio'])}; hierarchy: "
            f"{common.pct(learned['success'])} and {common.pct(learned['bfs_length_fraction'] * learned['success'])}.",
            "",
            f"Training time (wall clock, shared CPU): sub-controllers {ts['sub'] / 60:.1f} min + "
            f"metacontroller {ts['meta'] / 60:.1f} min vs flat VIN {ts['flat'] / 60:.1f} min.",
        ]
    else:
        lines.append("(not trained: --flat false)")
    return "\n".join(lines) + "\n"


def _end_to_end_lines(r: dict) -> list[str]:
    """The summary's end-to-end section (none for a run without it)."""
    e = r.get("end_to_end")
    if e is None:
        return []
    exp, ts = r["experiment"], r["train_seconds"]
    rows = [("separate (test)", r["hierarchy"]["learned"]), ("end to end (test)", e["test"])]
    if "validation" in e:
        rows = [
            ("separate (validation)", e["validation"]["separate"]),
            ("end to end (validation)", e["validation"]["end_to_end"]),
            *rows,
        ]
    lines = [
        "",
        f"## Both levels fine-tuned end to end ({exp['e2e_epochs']} epochs, lr {exp['e2e_lr']})",
        "",
        "| hierarchy | success | length / BFS | = BFS length | option acc. | decisions |",
        "|---|---|---|---|---|---|",
    ]
    for name, v in rows:
        lines.append(
            f"| {name} | {common.pct(v['success'])} | {common.num(v['length_ratio_bfs'])} | "
            f"{common.pct(v['bfs_length_fraction'])} | {common.pct(v['option_accuracy'])} | "
            f"{v['decisions_per_pair']:.2f} |"
        )
    lines += [
        "",
        f"Training time (wall clock): separately {(ts['sub'] + ts['meta']) / 60:.1f} min "
        f"(sub-controllers + metacontroller), then end to end {e['train_seconds'] / 60:.1f} min.",
    ]
    return lines


def parse_args(argv: list[str] | None = None) -> tuple[FourRoomsExperiment, Path, bool]:
    return cli.parse_experiment(
        FourRoomsExperiment,
        PRESETS,
        argv,
        name="four_rooms",
        description=__doc__,
        choices={
            "sub_supervision": ht.SUPERVISION,
            "sub_init": hier.SUB_INITS,
            "meta_states": ht.META_STATES,
            "loss": training_config.LOSSES,
            "impl": vin.IMPLS,
        },
    )


main = cli.experiment_main("experiments.four_rooms", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
