"""Click parameter types shared by the commands."""

from __future__ import annotations

import math

import click


class FiniteFloat(click.FloatRange):
    """A float in a range that is also finite: click's FloatRange lets ``nan`` through every bound (NaN
    compares false) and ``inf`` through an open-ended one, and either then fails deep inside the work."""

    name = "finite float"

    def _describe_range(self) -> str:
        return "" if self.min is None and self.max is None else super()._describe_range()  # not "x<=None"

    def convert(self, value, param, ctx):
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return number + 0.0  # -0 reads back as 0, not as "-0" in messages and reports


SEED = click.IntRange(0, 2**32 - 1)
"""A random seed, 0 to 2**32 - 1: NumPy's RandomState (the random baselines) takes no other, and a negative seed
fails every generator deep inside the work."""
