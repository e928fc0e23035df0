"""Materials: bilinear hardening data from the library, with per-program overrides."""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

from rbcnc.files import packaged


class FormingError(ValueError):
    """Input the forming model cannot use; the message says what and where."""


@dataclass(frozen=True, slots=True)
class Material:
    name: str
    modulus: float  # E, MPa
    poisson: float
    yield_stress: float  # sigma_y, MPa
    hardening: float  # E_t, MPa
    # the plant's (the simulator's) own material model, docs/forming.md "The plant"
    swift_n: float = 0.1  # Swift hardening exponent
    swift_e0: float = 0.005  # Swift prestrain
    scatter_pct: float = 1.0  # piece-to-piece yield scatter, % (s.d.)
    source: str = ""  # where the values come from

    @property
    def yield_strain(self) -> float:
        return self.yield_stress / self.modulus


@lru_cache(maxsize=1)
def library() -> dict[str, Material]:
    from rbcnc.files.safeyaml import load

    # the one YAML reader, though this file ships with rbcnc
    doc = load(packaged.read_bytes("rbcnc.forming", "materials.yaml"), "materials.yaml", 1 << 20)
    found = {}
    for name, row in doc["materials"].items():
        name = str(name)
        plant = row.get("plant", {})
        found[name.upper()] = Material(name, row["modulus"] * 1000.0, row["poisson"], row["yield"], row["hardening"],
                                       plant.get("swift_n", 0.1), plant.get("swift_e0", 0.005),
                                       plant.get("scatter_pct", 1.0), str(row.get("source", "")))
    return found


def material(
    name: str,
    yield_stress: float | None = None,
    modulus_gpa: float | None = None,
    hardening: float | None = None,
) -> Material:
    """A library material by name (case-insensitive), with optional overrides."""
    found = library().get(name.strip().upper())
    if found is None:
        from rbcnc.text.suggest import did_you_mean

        names = [m.name for m in library().values()]
        guess = did_you_mean(name.strip(), names)
        raise FormingError(f"unknown material {name!r}; {guess + ' The' if guess else 'the'} library has: {', '.join(names)}")
    for label, value in (("YIELD", yield_stress), ("MODULUS", modulus_gpa), ("HARDENING", hardening)):
        if value is not None and not value > 0 and not (label == "HARDENING" and value == 0):
            raise FormingError(f"{label}= must be positive, not {value:g}")
    if yield_stress is not None:
        found = replace(found, yield_stress=float(yield_stress))
    if modulus_gpa is not None:
        found = replace(found, modulus=float(modulus_gpa) * 1000.0)
    if hardening is not None:
        found = replace(found, hardening=float(hardening))
    if found.hardening >= found.modulus:
        raise FormingError(f"the hardening modulus ({found.hardening:g} MPa) must be below Young's modulus")
    return found
