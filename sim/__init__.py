"""The campus simulation: areas (one ``AreaSpec`` each, ``sim.areas``), the world built
from PyMJCF parts (``sim.world``), patrols, offscreen cameras (``sim.simulation``) and
datasets recorded by seed (``sim.dataset``). Knows nothing of memories or teams."""
