"""Schemes by name: ``register`` one, ``get`` it back; the config's scheme is ``scheme_name(cfg)``."""

from __future__ import annotations

from ismpc_jax.config import Config, ConfigError

__all__ = ["register", "get", "names", "scheme_name"]

_SCHEMES: dict = {}


def register(scheme, replace: bool = False):
    """Register a scheme under ``scheme.name``; returns it (usable as a class decorator on an instance factory)."""
    name = getattr(scheme, "name", None)
    if not isinstance(name, str) or not name:
        raise ValueError(f"a scheme needs a non-empty string name, got {name!r}")
    if name in _SCHEMES and not replace:
        raise ValueError(f"scheme {name!r} is already registered (pass replace=True to replace it)")
    _SCHEMES[name] = scheme
    return scheme


def names() -> tuple[str, ...]:
    """The registered scheme names, sorted."""
    return tuple(sorted(_SCHEMES))


def get(name: str):
    """The scheme registered as ``name``; an unknown name is an error that lists the registered ones."""
    try:
        return _SCHEMES[name]
    except KeyError:
        raise ValueError(f"scheme = {name!r}: not registered; registered schemes: {', '.join(names())}") from None


def scheme_name(cfg: Config, override: str | None = None) -> str:
    """The scheme a config runs: ``override`` if given; "ismpc3d" on uneven ground (``terrain.enabled``);
    "two_mass" with two_mass.enabled ("two_mass_placement" with automatic footstep placement too); "placement"
    with automatic footstep placement; else mpc.scheme."""
    if override is not None:
        return override
    if cfg.terrain.enabled:
        # Sect. 8.2: the 3-D IS-MPC walks on planned footsteps that stay fixed, with the IS-MPC cost
        if cfg.footstep_placement.automatic:
            raise ConfigError("footstep_placement.automatic = True: must be false when terrain.enabled = true "
                              "(the 3-D IS-MPC of Sect. 8.2 keeps the planned footsteps fixed)")
        if cfg.mpc.scheme != "ismpc":
            raise ConfigError(f"mpc.scheme = {cfg.mpc.scheme!r}: must be 'ismpc' when terrain.enabled = true "
                              "(the 3-D scheme of Sect. 8.2 is IS-MPC)")
        return "ismpc3d"
    if cfg.two_mass.enabled:
        return "two_mass_placement" if cfg.footstep_placement.automatic else "two_mass"
    return "placement" if cfg.footstep_placement.automatic else cfg.mpc.scheme
