"""Which R–d curve a program compiles with (docs/language.md).

The CURVE statement's file; else the store's curve for this machine, material
and section (``--curves DIR``, ``RBCNC_CURVES``, or ``curves/`` beside the
program); else the physical prior, with warning W502.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

from rbcnc.forming.curve import Curve, Model, prior_material
from rbcnc.forming.materials import FormingError
from rbcnc.forming.prior import Prior
from rbcnc.forming.reach import reachable
from rbcnc.store.curves import find_in_store, read_curve
from rbcnc.store.document import DamagedStore

from .errors import BlockError
from .setup import check_identity

if TYPE_CHECKING:
    from rbcnc.forming.control import Controller

    from .setup import SetupState


@dataclass(slots=True)
class CurveChoice:
    model: Model
    path: str | None  # None: the physical prior alone
    source: str  # "CURVE statement", "store", "prior"
    _reach: tuple[float, tuple[float, float]] | None = None

    def reachable(self, tolerance_pct: float = 1.0) -> tuple[float, float]:
        """The reachable finished radii to hold ``tolerance_pct``, worked out once per compile."""
        if self._reach is None or self._reach[0] != tolerance_pct:
            self._reach = (tolerance_pct, reachable(self.model.prior, tolerance_pct))
        return self._reach[1]

    def describe(self) -> str:
        return self.path if self.path else "physical prior (no curve file)"

    def controller(self) -> Controller:
        """The force loop's controller for this curve (forming/control.py): its fitted parameters and
        the machine's force gain from the trials that carry their force."""
        from rbcnc.forming.control import controller_for

        model = self.model
        measured = tuple((t.d, t.F * 1000.0) for t in model.trials if t.F is not None)
        return controller_for(model.prior, model.params, measured)


def store_folder(base_dir: str, curves_dir: str | None) -> str:
    return curves_dir or os.environ.get("RBCNC_CURVES") or os.path.join(base_dir, "curves")


def choose(setup: SetupState, curves_dir: str | None, col: int) -> CurveChoice:
    machine = setup.machine
    material, section, _ = setup.piece()
    path, source = setup.curve_path, "CURVE statement"
    if path is None:
        try:
            path = find_in_store(store_folder(setup.base_dir, curves_dir), machine.name, material.name,
                                 section.to_json())
        except FormingError as exc:  # a damaged store, or one that cannot be reached: an error, never the prior
            hint = None if isinstance(exc, DamagedStore) else \
                "check the store's address, the server and the credentials (PGPASSWORD or ~/.pgpass)"
            raise BlockError("E508", col, str(exc), hint) from None
        source = "store"
    if path is None:
        curve = Curve(machine.name, material.name, section.to_json())
        return CurveChoice(Model(curve, Prior(machine.rolls, section, material)), None, "prior")
    try:
        curve = read_curve(path, machine.rolls.travel)
        check_identity(curve, path, machine.name, material, section, col)
        prior = Prior(machine.rolls, section, prior_material(curve, material))
        return CurveChoice(Model(curve, prior), path, source)
    except FormingError as exc:
        raise BlockError("E508", col, str(exc)) from None
