"""Controllers, one module per method."""

from .cao2021 import CaoController, ErrorFactor, FixedFactor, InteractionFactor, TorqueFactor
from .han2023 import HanController, HanGains
from .pehlivan2016 import MinimalAANController
from .admittance import AdmittanceController, AdmittanceGains
from .xu2023 import NoEstimate, TabulatedEstimate, XuController, XuGains

__all__ = ["CaoController", "ErrorFactor", "FixedFactor", "InteractionFactor", "TorqueFactor", "MinimalAANController",
           "HanController", "HanGains", "XuController", "XuGains", "NoEstimate", "TabulatedEstimate",
           "AdmittanceController", "AdmittanceGains"]
