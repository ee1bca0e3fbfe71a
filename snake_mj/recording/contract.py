"""The recording contract in code: entity paths, the timeline, and which columns of a run's sample table
go to which entity (``docs/recording.md`` documents it).

The signal entities are not listed here: they come from ``snake_mj.signals.SIGNALS``. Every signal that
declares an ``entity`` is sent there, one scalar series per column, its series named by the signal's
``series`` labels; signals that share an entity are its columns in the order ``SIGNALS`` declares them
(``signal_entities``). Besides them the recorder sends one derived series, the joint tracking errors
``JOINT_ERROR`` = q_ref - q (the paper's q~, Sec. 5), and draws one signal on the branch of another
(``SAME_BRANCH``: θ_d on the branch of θ̄, so that the two curves of Fig. 4 are not 2π apart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from snake_mj import signals as _signals

__all__ = [
    "APPLICATION_ID", "CM", "CM_TRAIL", "CROSS_TRACK", "FOLLOW", "FOLLOW_ARROWS", "GRID", "HEADING",
    "HEADING_ERROR", "JOINT_ERROR", "JOINT_Q", "JOINT_Q_REF", "OBSTACLES", "CONTACTS", "CONTACT_SCALE", "PATH", "PHI0", "RUN_LOG", "RUN_PARAMETERS",
    "RUN_STATUS", "SAME_BRANCH", "SNAKE", "SUM_BETA", "TIMELINE", "TORQUE", "WORLD", "EntityColumns",
    "derived_entities", "entity_columns", "same_branch", "series_names", "signal_entities",
]

APPLICATION_ID = "snake_mj"                     # every recording of the project (one blueprint per id)
TIMELINE = "sim_time"                           # duration timeline, simulated time [s] (1 ns resolution)

# --- signal entities (from SIGNALS; named here for the blueprint and for readers) -------------------
CM = "signals/cm"                               # [p_x, p_y] [m] (eq. 5)
HEADING = "signals/heading"                     # [θ̄, θ_d] [rad] (eq. 2, eq. 57)
HEADING_ERROR = "signals/heading_error"         # [θ̃] [rad], as given by the controller
CROSS_TRACK = "signals/cross_track"             # [e] [m], as given by the guidance
JOINT_Q = "signals/joints/q"                    # [q_1 .. q_{N-1}] [rad] (eq. 1)
JOINT_Q_REF = "signals/joints/q_ref"            # [q_ref,1 .. q_ref,N-1] [rad] (eq. 28)
JOINT_ERROR = "signals/joints/error"            # [q̃_1 .. q̃_{N-1}] = q_ref - q [rad] (derived here)
PHI0 = "signals/phi0"                           # [φ0] [rad], the gait's offset (eq. 28)
TORQUE = "signals/torque"                       # [τ_1 .. τ_{N-1}] [N m] (eq. 21)
SUM_BETA = "signals/sum_beta"                   # [Σβ] [-] (eq. 22b)

# --- geometry ----------------------------------------------------------------------------------------
WORLD = "world"                                 # z up, metres
SNAKE = "world/snake"                           # Capsules3D, one per link, tail first
PATH = "world/path"                             # static LineStrips3D at z = 0
GRID = "world/grid"                             # static LineStrips3D: a 1 m ground grid around the path
CM_TRAIL = "world/cm"                           # Points3D, one point per geometry sample
FOLLOW = "world/follow"                         # Transform3D: a frame that moves with the CM (no rotation)
FOLLOW_ARROWS = "world/follow/heading"          # Arrows3D from the CM: θ̄ (green) and θ_d (blue)
OBSTACLES = "world/obstacles"                   # static Capsules3D: pegs (vertical) and walls (in the plane)
CONTACTS = "world/contacts"                     # Arrows3D per geometry sample: each touching link's contact
                                                # force at its strongest contact's point, CONTACT_SCALE m/N

# --- what the run says about itself ----------------------------------------------------------------
RUN_PARAMETERS = "run/parameters"               # static TextDocument (Markdown): the run's parameters
RUN_STATUS = "run/status"                       # static TextDocument (Markdown): status, stop cause, numbers
RUN_LOG = "run/log"                             # TextLog on sim_time: start, warnings, the end or the stop

#: length of a contact force arrow per newton [m/N]
CONTACT_SCALE = 0.05

#: signal -> the signal on whose branch it is drawn: reference + wrap(angle - reference)
SAME_BRANCH = {"theta_d": "heading"}

#: the derived series: entity -> (series label pattern, minuend signal, subtrahend signal)
DERIVED = {JOINT_ERROR: ("q̃_{i}", "q_ref", "joint_angles")}


def same_branch(angle, reference):
    """``angle`` moved by a whole number of turns to lie within π of ``reference``:
    reference + wrap(angle - reference), wrap into [-π, π). NaN where either is NaN. Broadcasts."""
    angle = np.asarray(angle, float)
    reference = np.asarray(reference, float)
    return reference + (np.mod(angle - reference + math.pi, 2 * math.pi) - math.pi)


def signal_entities(layout=None) -> dict[str, tuple]:
    """entity -> the ``Signal``s sent to it, in the layout's order (default ``snake_mj.signals.SIGNALS``)."""
    layout = _signals.SIGNALS if layout is None else layout
    out: dict[str, list] = {}
    for s in layout:
        if s.entity:
            out.setdefault(s.entity, []).append(s)
    return {entity: tuple(sigs) for entity, sigs in out.items()}


@dataclass(frozen=True)
class EntityColumns:
    """Where one signal entity's series come from in a row of the sample table.

    Attributes:
        entity: the entity path.
        signals: the names of its signals, in column order.
        columns: the table columns, concatenated in that order (an index array).
        labels: one series label per column.
    """

    entity: str
    signals: tuple[str, ...]
    columns: np.ndarray
    labels: tuple[str, ...]


#: labels as the viewer can draw them. Rerun 0.41's font drops a combining macron or tilde over θ
#: (θ̄, θ̃ show as a bare θ; measured in the web viewer, while q̃ shows its tilde): θ̄ is written with the
#: combining overline, which it draws, and θ̃ by its definition θ_d − θ̄ (eq. 33)
VIEWER_LABELS = {"θ̄": "θ̅", "θ̃": "θ_d − θ̅"}


def viewer_text(text: str) -> str:
    """``text`` with the glyphs of ``VIEWER_LABELS`` replaced."""
    for paper, shown in VIEWER_LABELS.items():
        text = text.replace(paper, shown)
    return text


def entity_columns(n_links: int, layout=None) -> tuple[EntityColumns, ...]:
    """The signal entities for N = ``n_links``, each with its table columns and series labels (as the
    viewer draws them, ``viewer_text``)."""
    layout = _signals.SIGNALS if layout is None else layout
    offsets = layout.offsets(n_links)
    out = []
    for entity, sigs in signal_entities(layout).items():
        cols = np.concatenate([np.arange(*offsets[s.name]) for s in sigs])
        labels = tuple(viewer_text(label) for s in sigs for label in s.labels(n_links))
        out.append(EntityColumns(entity, tuple(s.name for s in sigs), cols, labels))
    return tuple(out)


def series_names(n_links: int, layout=None) -> dict[str, list[str]]:
    """The names of the scalar series of each signal entity (the derived ones included), in column order."""
    layout = _signals.SIGNALS if layout is None else layout
    names = {e.entity: list(e.labels) for e in entity_columns(n_links, layout)}
    for entity, (pattern, minuend, subtrahend) in derived_entities(layout).items():
        names[entity] = [pattern.format(i=i) for i in range(1, layout[minuend].size(n_links) + 1)]
    return names


def derived_entities(layout=None) -> dict[str, tuple[str, str, str]]:
    """The entries of ``DERIVED`` whose two signals the layout has."""
    layout = _signals.SIGNALS if layout is None else layout
    return {e: d for e, d in DERIVED.items() if d[1] in layout and d[2] in layout}
