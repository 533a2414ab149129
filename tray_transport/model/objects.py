"""The objects a tray carries."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class TransportedObject:
    """An object on the tray: centroid in the `tray` frame (m), mass (kg), static friction."""

    name: str
    centroid: tuple[float, float, float]
    mu_s: float
    mass: float = 0.1
    material: str = ""
