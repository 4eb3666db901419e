"""System identification of the PAM arm (``pamarm.identification``): numpy arrays in, models out.

Nothing here knows MuJoCo or MCAP; ``pamarm.trace`` is the adapter between traces and arrays.
"""

from pamarm.identification.fuzzy_narx import FuzzyNarx
from pamarm.identification.metrics import error_band, fit_percent, fitness, rmse
from pamarm.identification.mlp_narx import MlpNarx
from pamarm.identification.model_file import ModelFileError, load_model_file
from pamarm.identification.narx import Normaliser, Orders

__all__ = ["FuzzyNarx", "MlpNarx", "ModelFileError", "Normaliser", "Orders", "error_band", "fit_percent", "fitness",
           "load_model_file", "rmse"]
