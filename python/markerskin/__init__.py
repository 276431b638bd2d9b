"""markerskin: projects facial motion capture directly onto arbitrary 3D faces.

Each call is a stage of the pipeline with the library's own types, arrays as NumPy:

    take = markerskin.read_take(markerskin.asset("assets/takes/CheeksMoCap.trc"))
    clean, head, report = markerskin.clean(take)
    mesh = markerskin.load_mesh(markerskin.asset("assets/LeePerrySmith.glb"))
    r = markerskin.retarget(clean, mesh, markerskin.asset("assets/correspondences/LeePerrySmith.toml"))
    b = markerskin.bind(mesh, r)
    frames = markerskin.Engine(mesh, b, r, gpu=False).deform(clean, head_track=head)

Errors are raised as ``MarkerskinError`` with the command line's one-line messages; an invalid
input also says which stage refused it and the field at fault (``e.input``, ``e.field``: ``"bind"``,
``"k"``; ``field`` is None where the input is wrong as a whole, both None for files and GPU faults).
"""

import os as _os

# The embedded default data (the head, its correspondence, the AnimFace takes, with their
# licences) travels inside the package; the library reads it from here, not from the machine
# the wheel was built on.
_os.environ.setdefault("MARKERSKIN_DATA", _os.path.dirname(_os.path.abspath(__file__)))

from ._markerskin import (  # noqa: E402
    Binding,
    Engine,
    HeadTrack,
    MarkerskinError,
    Mesh,
    Retarget,
    Take,
    asset,
    bind,
    clean,
    load_mesh,
    prepare,
    read_take,
    render_experiment,
    retarget,
)

# What an invalid input named, set on each raised error that has it (see MarkerskinError).
MarkerskinError.input = None
MarkerskinError.field = None

__all__ = [
    "Binding",
    "Engine",
    "HeadTrack",
    "MarkerskinError",
    "Mesh",
    "Retarget",
    "Take",
    "asset",
    "bind",
    "clean",
    "load_mesh",
    "prepare",
    "read_take",
    "render_experiment",
    "retarget",
]
