import pytest

from o3dface.arkit.names import (ARKIT_NAMES, LIVELINK_CSV_NAMES, LIVELINK_NAMES, POSE_NAMES, mirror_pairs,
                                 normalise_name, region_of, styled)

# A real Live Link Face take's header, as public Live Link readers spell it (e.g. the CSV readers
# built on JimWest/PyLiveLinkFace and pixel-toolkit style importers; see docs/arkit.md).
LIVE_LINK_HEADER = (
    "Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,EyeLookOutLeft,EyeLookUpLeft,"
    "EyeSquintLeft,EyeWideLeft,EyeBlinkRight,EyeLookDownRight,EyeLookInRight,EyeLookOutRight,EyeLookUpRight,"
    "EyeSquintRight,EyeWideRight,JawForward,JawRight,JawLeft,JawOpen,MouthClose,MouthFunnel,MouthPucker,"
    "MouthRight,MouthLeft,MouthSmileLeft,MouthSmileRight,MouthFrownLeft,MouthFrownRight,MouthDimpleLeft,"
    "MouthDimpleRight,MouthStretchLeft,MouthStretchRight,MouthRollLower,MouthRollUpper,MouthShrugLower,"
    "MouthShrugUpper,MouthPressLeft,MouthPressRight,MouthLowerDownLeft,MouthLowerDownRight,MouthUpperUpLeft,"
    "MouthUpperUpRight,BrowDownLeft,BrowDownRight,BrowInnerUp,BrowOuterUpLeft,BrowOuterUpRight,CheekPuff,"
    "CheekSquintLeft,CheekSquintRight,NoseSneerLeft,NoseSneerRight,TongueOut,HeadYaw,HeadPitch,HeadRoll,"
    "LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll")


def test_the_orders_are_live_links():
    assert ["Timecode", "BlendShapeCount", *LIVELINK_NAMES] == LIVE_LINK_HEADER.split(",")
    assert len(ARKIT_NAMES) == 52 == len(set(ARKIT_NAMES)) and len(POSE_NAMES) == 9
    # the packet order (ARKit's) has jawLeft before jawRight, the CSV the other way round
    assert ARKIT_NAMES.index("jawLeft") < ARKIT_NAMES.index("jawRight")
    assert LIVELINK_CSV_NAMES.index("JawRight") < LIVELINK_CSV_NAMES.index("JawLeft")
    assert sorted(n.lower() for n in LIVELINK_CSV_NAMES) == sorted(n.lower() for n in ARKIT_NAMES)


@pytest.mark.parametrize("given", ["eyeBlinkLeft", "EyeBlinkLeft", "eyeBlink_L", "eyeblink_l", "eyeBlink.L",
                                   "EYEBLINKLEFT", " eyeBlinkLeft "])
def test_three_styles_name_the_same_shape(given):
    assert normalise_name(given) == "eyeBlinkLeft"


def test_unknown_names_and_styles():
    assert normalise_name("mouthOpen") is None and normalise_name("browInnerUp_L") is None
    assert normalise_name("jawOpen") == "jawOpen" and normalise_name("mouthSmile_R") == "mouthSmileRight"
    assert styled("mouthSmile_R", "pascal") == "MouthSmileRight"
    assert styled("MouthSmileRight", "ict") == "mouthSmile_R" and styled("jawOpen", "ict") == "jawOpen"
    with pytest.raises(ValueError, match="unknown name style 'x'; known: arkit, pascal, ict"):
        styled("jawOpen", "x")
    with pytest.raises(ValueError, match="'mouthOpen' is not one of ARKit's 52"):
        styled("mouthOpen")


def test_pairs_and_regions():
    pairs = mirror_pairs()
    assert len(pairs) == 18 and (ARKIT_NAMES.index("jawLeft"), ARKIT_NAMES.index("jawRight")) not in pairs
    assert all(ARKIT_NAMES[i][:-4] == ARKIT_NAMES[j][:-5] for i, j in pairs)
    assert region_of("eyeBlink_L") == "eyes" and region_of("browInnerUp") == "brows" and region_of("jawOpen") == "mouth"
