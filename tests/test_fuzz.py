"""Mutated shipped scenes through validate and a short run: only clean errors or acceptance.

The default is a short run for `make test`; `MJNAV_FUZZ=full` (or `make fuzz`) runs thousands.
"""

import os

import pytest

from mjnav import fuzz

FULL = os.environ.get("MJNAV_FUZZ") == "full"
CASES, SEED = (3000, 1) if FULL else (300, 0)


@pytest.mark.slow
def test_mutated_scenarios_give_clean_errors_or_are_accepted():
    outcomes = fuzz.run_cases(CASES, SEED, workers=2)
    tally = fuzz.counts(outcomes)
    print(" ".join(f"{kind}={n}" for kind, n in tally.items()))
    failures = [f"[{o.case.number}] {o.kind}: {o.case.mutation} {o.case.options}\n{o.detail}"
                for o in outcomes if o.kind in fuzz.FAILURES]
    assert not failures, "\n".join(failures[:10])
    assert tally["clean"] > CASES // 3 and tally["accepted"] > CASES // 10  # the mutator reaches both sides


def test_the_mutator_reaches_structure_names_included_mjcf_and_counts(tmp_path):
    made = list(fuzz.cases(300, 0, tmp_path))
    kinds = {case.mutation.split(":")[0] for case in made}
    assert kinds == set(fuzz.MUTATIONS)
    assert any(c.mutation.startswith("move:") and c.mutation.endswith("into <robot>") for c in made)
    assert any(c.mutation.startswith("mjcf: included") for c in made) and list(tmp_path.glob("inc_*.xml"))
