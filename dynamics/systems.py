"""Registry of the systems studies can name, with their tracked point."""

from __future__ import annotations

from dataclasses import dataclass

from reduction.errors import UnknownNameError

from .model import two_link_arm


@dataclass(frozen=True)
class SystemEntry:
    """A named system: its factory, default parameters and tracked point."""

    name: str
    factory: object
    defaults: dict
    tracked_point: str
    description: str

    def build(self, **params):
        return self.factory(**{**self.defaults, **params})


SYSTEMS = {
    "two_link": SystemEntry(
        "two_link",
        two_link_arm,
        dict(m1=0.2, m2=0.2, L1=0.4, L2=0.4, gravity=0.0),
        "end",
        "the seed's two-link arm in natural coordinates (n=6, m=4, l=2)",
    ),
}


def get_system(name):
    """Look up a system by name; the error lists the available ones."""
    try:
        return SYSTEMS[name]
    except KeyError:
        raise UnknownNameError(f"unknown system {name!r}; available: {sorted(SYSTEMS)}") from None
