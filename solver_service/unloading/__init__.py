"""Unloaded reference state (``../shared/docs/physiology.md`` §4): the Klotz EDPVR (:mod:`.klotz`)."""

from .klotz import KlotzEDPVR, klotz_edpvr

__all__ = ["KlotzEDPVR", "klotz_edpvr"]
