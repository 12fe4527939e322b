"""Unloaded reference state (``../shared/docs/physiology.md`` §4): the Klotz EDPVR (:mod:`.klotz`) and
the Klotz deflation / fixed-point backward-displacement unloading of a heart mesh (:mod:`.unload`,
imported on demand: it assembles FE models)."""

from .klotz import KlotzEDPVR, klotz_edpvr

__all__ = ["KlotzEDPVR", "klotz_edpvr"]
