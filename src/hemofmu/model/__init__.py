"""The model stage: netlist, parameters, scenarios, flattening and tearing into the
flat Dae, and a loaded scenario (`Model`, `load_model`)."""

from hemofmu.model.loading import Model, load_model

__all__ = ["Model", "load_model"]
