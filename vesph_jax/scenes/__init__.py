"""Scenes: each builds a static `SolverConfig` and an initial `ParticleState`, and switches on
only the physics, boundaries and particles it needs."""

from .drop import DropImpact

__all__ = ["DropImpact"]
