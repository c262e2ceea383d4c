"""The ``--formation SPEC`` option of every command line, and its circle aliases.

``emcon-simhost plan | mission | reproduce``, ``emcon-companion`` and ``emcon-inspect`` all take
``--formation SPEC`` (:func:`protocol.formation_spec.parse_formation`: ``circle:N:R``, a JSON
file or inline JSON) through :func:`add_formation_arguments`, and read it back with
:func:`formation_from_args`. The older circle options stay as aliases, spelled as each tool always
spelled them (``--radius`` / ``--formation-radius-m`` / ``--radius-m``, and ``--n-circle``, the
drones on the circle): ``circle:<n_circle + 1>:<radius>``. Giving both forms is an error.

A bad spec raises :class:`~protocol.geometry.InvalidFormation` (a ValueError naming the entry,
e.g. ``desired_xy[3]``, and the file); each CLI turns it into exit status 2 before it opens any
socket or starts any process.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from protocol.formation_spec import DEFAULT_FORMATION_SPEC, parse_formation
from protocol.geometry import Formation

FORMATION_HELP = (
    "circle:N:R (N drones in all, FY00 at the centre, radius R m) | <file.json> | inline JSON "
    f'{{"desired_xy": [[x, y], ...]}} (docs/frames.md; default {DEFAULT_FORMATION_SPEC})'
)

#: Defaults of the circle aliases when only one of them is given (the paper's circle).
DEFAULT_RADIUS_M = 100.0
DEFAULT_N_CIRCLE = 9


def add_formation_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    *,
    radius_flags: Sequence[str] = ("--radius",),
    n_circle_flags: Sequence[str] = ("--n-circle",),
) -> None:
    """``--formation SPEC`` and the circle aliases (``dest`` ``formation``,
    ``formation_radius_m`` and ``formation_n_circle``; every default None)."""
    parser.add_argument("--formation", default=None, metavar="SPEC", help=FORMATION_HELP)
    parser.add_argument(
        *radius_flags,
        dest="formation_radius_m",
        type=float,
        default=None,
        metavar="R",
        help="alias: circle of radius R m (circle:<n_circle + 1>:R)",
    )
    parser.add_argument(
        *n_circle_flags,
        dest="formation_n_circle",
        type=int,
        default=None,
        metavar="N",
        help=f"alias: N drones on the circle, FY00 not counted (default {DEFAULT_N_CIRCLE})",
    )


def formation_from_args(args: argparse.Namespace) -> Formation:
    """``--formation SPEC``, else the circle of the aliases, else ``circle:10:100``.

    :class:`~protocol.geometry.InvalidFormation` (a ValueError) for a bad spec or when both forms
    are given."""
    spec = getattr(args, "formation", None)
    radius = getattr(args, "formation_radius_m", None)
    n_circle = getattr(args, "formation_n_circle", None)
    if spec is not None:
        if radius is not None or n_circle is not None:
            raise ValueError(
                "give --formation or the circle options (radius, --n-circle), not both"
            )
        return parse_formation(spec)
    if radius is None and n_circle is None:
        return parse_formation(DEFAULT_FORMATION_SPEC)
    r = DEFAULT_RADIUS_M if radius is None else radius
    n = DEFAULT_N_CIRCLE if n_circle is None else n_circle
    return parse_formation(f"circle:{n + 1}:{r!r}")
