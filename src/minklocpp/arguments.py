"""The checks a constructor makes of its own arguments.

Each raises ``ValueError`` whose message names the argument by its parameter name, first
(``batch_size must be >= 4, got 2``); the task that built the object from a config prefixes the node's key
to every parameter named (``data.loader.batch_size must be >= 4, got 2``:
:func:`minklocpp.tasks.instantiate.build`), so a message names the full key without the class knowing
where in a config it sits.
"""

from __future__ import annotations

import math
import numbers
from typing import Any


def number(
    name: str,
    value: Any,
    *,
    integer: bool = False,
    minimum: float | None = None,
    maximum: float | None = None,
    strict_min: bool = False,
    nullable: bool = False,
) -> float | int | None:
    """``value`` checked to be a finite number (an integer if ``integer``; an integral float counts) within
    ``[minimum, maximum]`` (``minimum`` excluded if ``strict_min``); None passes if ``nullable``.

    Returns:
        the value as an ``int`` (``integer``) or a ``float``, or None.
    """
    if value is None and nullable:
        return None
    null = " or null" if nullable else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or (integer and not float(value).is_integer()):
        raise ValueError(f"{name} must be {'an integer' if integer else 'a number'}{null}, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if minimum is not None and (value <= minimum if strict_min else value < minimum):
        raise ValueError(f"{name} must be {'>' if strict_min else '>='} {minimum:g}{null}, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be <= {maximum:g}, got {value}")
    return int(value) if integer else float(value)
