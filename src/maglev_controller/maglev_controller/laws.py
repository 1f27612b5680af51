"""The per-frame control laws a controller node runs: :mod:`maglev_core.laws` (plain Python,
where the model core's own closed-loop simulations use them too). Subclass
:class:`ControlLaw` there, or import it from here: this module is its public name for
controller writers."""
from maglev_core.laws import LAWS, ControlLaw, PDLaw, PIDLaw, make_law

__all__ = ["LAWS", "ControlLaw", "PDLaw", "PIDLaw", "make_law"]
