"""The campus simulation: areas (one ``AreaSpec`` each, ``sim.areas``), the world built
from PyMJCF parts (``sim.world``), patrols, offscreen cameras (``sim.simulation``) and
datasets recorded by seed (``sim.dataset``), the features a memory learns from a frame
(``sim.features``), footage and bags imported as datasets (``sim.importer``), and datasets
as MCAP files (``sim.export``) and ROS 2 bags (``sim.rosbag``). Knows nothing of memories or
teams.

The public names are exported here::

    import sim
    path = sim.record(sim.SimConfig(seed=0, frames=300, robots=(1, 2, 3)), "dataset")
    dataset = sim.open_dataset(path)
    frames = dataset.load(1)["frames"]      # uint8 (300, 60, 80)

Each module is imported when one of its names is first used (:mod:`common.exports`): a
sweep's worker, which reads datasets, loads neither the footage importer nor the MCAP export,
and a robot's process not the importer.
"""

from common.exports import lazy_exports

_EXPORTS = {
    "AreaSpec": "areas", "area_specs": "areas",
    "CameraConfig": "config", "ConfigError": "config", "PatrolConfig": "config", "SimConfig": "config",
    "Dataset": "dataset", "DatasetError": "dataset", "open_dataset": "dataset", "record": "dataset",
    "verify": "dataset",
    "export_dataset": "export",
    "DEFAULT_FEATURE": "features", "FEATURES": "features", "Feature": "features", "FeatureError": "features",
    "dataset_features": "features", "get_feature": "features",
    "import_dataset": "importer",
    "export_bag": "rosbag",
    "CampusSim": "simulation", "Frame": "simulation", "preprocess": "simulation", "to_float": "simulation",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
