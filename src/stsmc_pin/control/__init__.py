"""Controllers: BF-STA-TSMC and its baselines, sharing :class:`Controller`."""

from stsmc_pin.control.base import Controller, ControllerSignals

__all__ = ["Controller", "ControllerSignals"]
