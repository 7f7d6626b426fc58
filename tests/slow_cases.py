"""Parametrized cases of which ``make test`` runs only a few: the rest carry the ``slow``
marker, so ``make test-all`` still runs every one."""

import pytest


def all_but_first_slow(cases, fast=2, ids=None):
    """``cases`` as pytest params, all but the first ``fast`` of them marked slow (for cases
    that each start a CLI process or bake a whole sample)."""
    params = []
    for index, case in enumerate(cases):
        values = case if isinstance(case, tuple) else (case,)
        params.append(pytest.param(*values, marks=[pytest.mark.slow] if index >= fast else [],
                                   id=None if ids is None else ids[index]))
    return params
