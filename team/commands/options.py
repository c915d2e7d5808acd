"""Argument types and shared options of the command line: each error names the option."""

from __future__ import annotations

import argparse
import math


def whole(name, minimum=None):
    """A whole number (at least ``minimum`` when given)."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a whole number, got {text!r}") from None
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"{name} must be at least {minimum}, got {value}")
        return value
    return parse


def positive(name):
    return whole(name, minimum=1)


def finite(name):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number, got {text!r}")
        return value
    return parse


def positive_number(name):
    """A finite number above zero (a fraction allowed)."""
    number = finite(name)

    def parse(text):
        value = number(text)
        if value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a number above 0, got {text!r}")
        return value
    return parse


def int_list(name, minimum=1):
    """Comma-separated whole numbers, each at least ``minimum``, none twice."""
    def parse(text):
        try:
            values = [int(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a comma-separated list of whole numbers, got {text!r}") from None
        if not values:
            raise argparse.ArgumentTypeError(f"{name} is empty: give at least one value, e.g. 1,2,3")
        for v in values:
            if v < minimum:
                raise argparse.ArgumentTypeError(f"{name} must be at least {minimum}, got {v}")
        dup = [v for k, v in enumerate(values) if v in values[:k]]
        if dup:
            raise argparse.ArgumentTypeError(f"{name} lists {dup[0]} twice: give each value once")
        return values
    return parse


def add_jobs(p, default, what="processes"):
    p.add_argument("--jobs", type=positive("--jobs"), default=default, help=f"{what} (default {default})")


def add_quiet(p):
    p.add_argument("--quiet", action="store_true", help="no progress bar")
