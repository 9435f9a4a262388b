"""The correspondence stage: which target vertex matches each source point.

    files.py    Correspondences, JSON files (data_schema/correspondences.schema.json)
    suggest.py  auto-suggest the unpicked points from a few picked pairs
    pp.py       MeshLab .pp picked points and .pptpl templates
    session.py  the picking session behind the app (undo/redo, autosave) and its playback clock

The names most callers need are re-exported here.
"""

from .files import (FORMAT, SCHEMA_VERSION, CorrespondenceError, Correspondences, from_dict,
                    load_correspondences, new_correspondences, save_correspondences, to_dict)
from .suggest import suggest

__all__ = ["CorrespondenceError", "Correspondences", "new_correspondences", "load_correspondences",
           "save_correspondences", "to_dict", "from_dict", "suggest", "FORMAT", "SCHEMA_VERSION"]
