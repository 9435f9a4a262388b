"""ARKit's 52 blendshape names, Live Link Face's orders, and name normalisation.

Three spellings are in use for the same shape and all are read:

    'arkit'   eyeBlinkLeft      Apple's ARKit, MediaPipe, VRM perfect sync, glTF morph names
    'pascal'  EyeBlinkLeft      Live Link Face's CSV columns and curve names
    'ict'     eyeBlink_L        ICT-FaceKit, many Blender rigs (_L / _R)

"Left" is the face's own left (ARKit's convention; ICT-FaceKit's _L is the same side, +x).

Orders (both checked against public Live Link Face readers, see docs/arkit.md):
ARKIT_NAMES is the ARKit / Live Link UDP packet order (jawLeft before jawRight);
LIVELINK_CSV_NAMES is the order of a Live Link Face CSV take's columns, which is not the same
(JawRight before JawLeft, MouthRight before MouthLeft). POSE_NAMES are the 9 head and eye values
that follow the 52 in both (radians).
"""

from __future__ import annotations

import re

__all__ = ["ARKIT_NAMES", "LIVELINK_CSV_NAMES", "POSE_NAMES", "LIVELINK_NAMES", "normalise_name", "styled",
           "STYLES", "mirror_pairs", "region_of", "REGIONS"]

ARKIT_NAMES = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft", "eyeSquintLeft",
    "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight",
    "eyeSquintRight", "eyeWideRight", "jawForward", "jawLeft", "jawRight", "jawOpen", "mouthClose",
    "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight", "mouthSmileLeft", "mouthSmileRight",
    "mouthFrownLeft", "mouthFrownRight", "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft",
    "mouthStretchRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
    "mouthUpperUpRight", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft", "noseSneerRight", "tongueOut",
)

# the CSV's order differs from the packet's only in these two swaps
_CSV = list(ARKIT_NAMES)
for _a, _b in (("jawLeft", "jawRight"), ("mouthLeft", "mouthRight")):
    _i, _j = _CSV.index(_a), _CSV.index(_b)
    _CSV[_i], _CSV[_j] = _CSV[_j], _CSV[_i]
LIVELINK_CSV_NAMES = tuple(n[0].upper() + n[1:] for n in _CSV)

POSE_NAMES = ("HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
              "RightEyeYaw", "RightEyePitch", "RightEyeRoll")
LIVELINK_NAMES = LIVELINK_CSV_NAMES + POSE_NAMES        # the 61 columns after Timecode, BlendShapeCount

STYLES = ("arkit", "pascal", "ict")
_LOWER = {n.lower(): n for n in ARKIT_NAMES}
_SIDE = re.compile(r"[_.\-\s]?([LR])$", re.IGNORECASE)


def normalise_name(name):
    """ARKit's spelling ('eyeBlinkLeft') of any of the three styles, or None if it is not one of
    the 52. Case does not matter; '_L' / '.L' / '_l' mean Left."""
    s = str(name).strip()
    hit = _LOWER.get(s.lower())
    if hit:
        return hit
    m = _SIDE.search(s)
    if m and not s.lower().endswith(("left", "right")):
        side = "Left" if m.group(1).upper() == "L" else "Right"
        return _LOWER.get((s[:m.start()] + side).lower())
    return None


def styled(name, style="arkit"):
    """`name` (any style) spelled in `style` ('arkit' | 'pascal' | 'ict'); ValueError if unknown."""
    if style not in STYLES:
        raise ValueError(f"unknown name style {style!r}; known: {', '.join(STYLES)}")
    n = normalise_name(name)
    if n is None:
        raise ValueError(f"{name!r} is not one of ARKit's 52 blendshape names")
    if style == "pascal":
        return n[0].upper() + n[1:]
    if style == "ict":
        for side, tag in (("Left", "_L"), ("Right", "_R")):
            if n.endswith(side):
                return n[: -len(side)] + tag
    return n


def mirror_pairs(names=ARKIT_NAMES):
    """[(i, j)] index pairs of the mirrored Left / Right halves of `names` (ARKit spelling): 18
    pairs. jawLeft / jawRight and mouthLeft / mouthRight are opposite motions, not halves."""
    idx = {n: i for i, n in enumerate(names)}
    return [(i, idx[n[:-4] + "Right"]) for i, n in enumerate(names)
            if n.endswith("Left") and n[:-4] + "Right" in idx and n[:-4] not in ("jaw", "mouth")]


REGIONS = ("eyes", "brows", "mouth")


def region_of(name):
    """'eyes' | 'brows' | 'mouth' (jaw, mouth, cheeks, nose, tongue): the temporal filter groups."""
    n = normalise_name(name) or str(name)
    if n.startswith("eye"):
        return "eyes"
    if n.startswith("brow"):
        return "brows"
    return "mouth"
