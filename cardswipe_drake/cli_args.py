"""Argument types and the help layout of the `cardswipe` command line: a bad number is refused by argparse
(exit 2, the option named) before anything is built or simulated."""

import argparse
import math

from cardswipe_drake.runs.simulation import describe_offset_range, offset_in_range


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Shows each option's default after its help (like ArgumentDefaultsHelpFormatter), except where there is
    none to show (flags, and options whose help says what their absence means), and keeps the examples'
    line breaks."""

    def _get_help_string(self, action):
        help_text = action.help or ""
        if ("%(default)" in help_text or "default" in help_text or action.default in (None, False, [])
                or action.default is argparse.SUPPRESS or not action.option_strings):
            return help_text
        return help_text + " (default: %(default)s)"


def _number(text: str, option_kind: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {option_kind}, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected {option_kind}, got {text!r}")
    return value


def float_in(low: float, high: float, unit: str = "", low_open: bool = False):
    """An argparse type: a finite float in [low, high] ((low, high] with low_open)."""
    kind = f"a finite number {'>' if low_open else '>='} {low:g} and <= {high:g}" + (f" {unit}" if unit else "")

    def parse(text: str) -> float:
        value = _number(text, kind)
        if value < low or (low_open and value == low) or value > high:
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}")
        return value
    parse.__name__ = "number"
    return parse


def int_in(low: int, high: int):
    """An argparse type: an integer in [low, high]."""
    kind = f"an integer from {low} to {high}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}")
        return value
    parse.__name__ = "integer"
    return parse


def offset_mm(text: str) -> tuple:
    """An argparse type: "DX,DY" in mm, inside simulation.OFFSET_RANGE_MM."""
    kind = f"two numbers DX,DY in mm ({describe_offset_range()}), e.g. 0.2,0"
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}")
    try:
        values = tuple(_number(part, kind) for part in parts)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
    if not offset_in_range(values):
        raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}")
    return values
