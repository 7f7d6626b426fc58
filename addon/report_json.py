"""Bake reports as strict JSON: any parser reads them (no NaN or Infinity tokens)."""

import json
import math


def finite(value):
    """``value`` with every non-finite float inside it (dicts, lists, tuples) made None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(item) for item in value]
    return value


def strict_json(value, **options):
    """JSON text of a report (``json.dumps`` options pass through); NaN and infinities
    become null, and anything else that is not JSON raises ValueError or TypeError."""
    return json.dumps(finite(value), allow_nan=False, **options)
