"""The renderer: pure, batched, differentiable functions (:mod:`.brdf`, :mod:`.flash`, :mod:`.thin_layer`).

``matforge.render(maps, ...)`` is also :func:`matforge.api.render` (see :mod:`matforge._callable`).
"""

from matforge._callable import make_callable
from matforge.render.flash import render_maps

make_callable(__name__, render_maps)
