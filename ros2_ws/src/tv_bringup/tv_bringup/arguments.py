"""argparse ``type=`` helpers shared by the ``tv`` subcommands: clear error texts, and nothing
heavier than argparse imported until an option is parsed (``tv COMMAND --help`` stays fast)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tv_rl_tuner.env.reward import ErrorWeights


def error_weights_arg(text: str) -> ErrorWeights:
    """argparse ``type=`` for ``--reward-weights`` / ``--cost-weights``: ``"WX,WY,WMZ"`` →
    validated error weights (`tv_rl_tuner.env.reward.parse_error_weights`)."""
    from tv_rl_tuner.env.reward import parse_error_weights

    try:
        return parse_error_weights(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
