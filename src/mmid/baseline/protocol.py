"""The reporting protocols: which epoch's generator is reported, on which split, and how a run
compares with the dataset paper's training.

- ``paper``: as the dataset paper's Tables IV and V, the generator of the final epoch, on the
  validation split. With the paper's training (Table III: 100 epochs, batch 8, Adam 2e-4 for G
  and D, betas 0.5 and 0.999; config/baseline_full.yaml) it is the paper's protocol; a run with
  other settings is a *reduced* paper protocol, and every table says so and how.
- ``best_on_val``: the epoch chosen on the validation split by ``select_metric`` (the last
  epoch where that split is empty), reported on the test split.
"""

from __future__ import annotations

from dataclasses import dataclass

# The dataset paper's Table III.
PAPER_TRAINING = {"epochs": 100, "batch_size": 8, "lr_g": 2e-4, "lr_d": 2e-4, "beta1": 0.5,
                  "beta2": 0.999}
# What else the paper's run was: every train sample, the CycleGAN reference's networks
# (resnet_9blocks, ngf 64; the 70x70 PatchGAN, ndf 64; history pools of 50).
PAPER_RUN = {"train_every": 1, "ngf": 64, "ndf": 64, "n_blocks": 9, "n_layers_d": 3,
             "pool_size": 50}


@dataclass(frozen=True)
class Protocol:
    name: str
    split: str    # the split the results are reported on
    final: bool   # the final epoch's generator (else the epoch chosen on val)


PROTOCOLS = {"paper": Protocol("paper", "val", final=True),
             "best_on_val": Protocol("best_on_val", "test", final=False)}


def protocol(options: dict) -> Protocol:
    return PROTOCOLS[options["protocol"]]


def reductions(options: dict) -> list[str]:
    """How the run's settings differ from the paper's run, e.g. ``"epochs 3 (paper 100)"``."""
    return [f"{k} {options[k]:g} (paper {v:g})" for k, v in {**PAPER_TRAINING, **PAPER_RUN}.items()
            if options[k] != v]


def statement(options: dict, split_recordings: str) -> str:
    """The line each results table carries: protocol, split, epochs, seed, reduced or not."""
    p = protocol(options)
    epoch = ("the final epoch's generator" if p.final
             else f"the epoch chosen on val by {options['select_metric']}")
    cut = reductions(options)
    reduced = (f"; **reduced** (a quick run, not the paper's training): {', '.join(cut)}"
               if cut else "; the paper's training (Table III)")
    return (f"Protocol **{p.name}**: {epoch}, reported on the **{p.split}** split "
            f"({split_recordings}); {options['epochs']} epoch(s), seed {options['seed']}"
            f"{reduced}.")
