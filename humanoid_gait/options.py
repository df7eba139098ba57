"""Command-line option types shared by the commands (bringup, replay, analyze, compare, sim): every
number is checked while the options are parsed, before anything starts, and a mistake is one line
naming the option ("humanoid-gait bringup: error: argument --startup-timeout: expected a number of
seconds > 0, got 'nan'"), exit code 2."""
from __future__ import annotations

import argparse
import math
import sys


class OneLineParser(argparse.ArgumentParser):
    """argparse without the usage block on an error: one line `<prog>: error: <message>`, exit 2.
    `raise_as` (an exception class): raise it with the message instead, for a caller that reports
    configuration errors itself."""

    def __init__(self, *args, raise_as: type[Exception] | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.raise_as = raise_as

    def error(self, message: str):
        message = " ".join(message.split())
        if self.raise_as is not None:
            raise self.raise_as(message)
        print(f"{self.prog}: error: {message}", file=sys.stderr, flush=True)
        sys.exit(2)


def _number(text: str, kind, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def positive_seconds(text: str) -> float:
    """A finite duration > 0 s."""
    value = _number(text, float, "a number of seconds > 0")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}")
    return value


def non_negative_seconds(text: str) -> float:
    """A finite duration >= 0 s."""
    value = _number(text, float, "a number of seconds >= 0")
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"expected a number of seconds >= 0, got {text!r}")
    return value


def non_negative_number(text: str) -> float:
    value = _number(text, float, "a finite number >= 0")
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def whole_number(low: int, high: int | None = None):
    """An int type in [low, high] (high None: no upper bound)."""
    what = f"a whole number >= {low}" if high is None else f"a whole number in {low}..{high}"

    def parse(text: str) -> int:
        value = _number(text, int, what)
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value
    parse.__name__ = "whole number"
    return parse


port_number = whole_number(0, 65535)
