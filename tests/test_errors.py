"""One error hierarchy: every library error a user can fix is an O3DFaceError (a ValueError),
and the command maps it to one line on stderr and exit code 2."""

import pytest

from o3dface import cli
from o3dface.errors import O3DFaceError, UserError, message


def test_every_family_is_an_o3dface_error():
    from o3dface.capture import SourceError
    from o3dface.correspondence import CorrespondenceError
    from o3dface.correspondence.fit import FitError
    from o3dface.correspondence.pp import MeshlabPPError
    from o3dface.deform import DeformError
    from o3dface.deform.parts import PartError
    from o3dface.mesh import MeshError
    from o3dface.safeio import SafeReadError
    from o3dface.take import PipelineError
    from o3dface.target import TargetError
    from o3dface.tracking.checkpoint import CheckpointError

    for cls in (SourceError, CorrespondenceError, FitError, MeshlabPPError, DeformError, PartError, MeshError,
                SafeReadError, PipelineError, TargetError, CheckpointError, UserError):
        assert issubclass(cls, O3DFaceError) and issubclass(cls, ValueError), cls
    assert cli.UserError is UserError
    assert message(UserError("")) == "UserError" and message(UserError(" no such file \n")) == "no such file"


def test_a_library_error_leaving_a_command_is_one_line_and_exit_2(monkeypatch, capsys):
    from o3dface.mesh import MeshError

    def boom(argv):
        raise MeshError("head.obj: no triangles could be read")
    monkeypatch.setitem(cli.COMMANDS, ("boom",), ("o3dface.errors", "boom", ""))
    import o3dface.errors as errors_module

    monkeypatch.setattr(errors_module, "boom", boom, raising=False)
    assert cli.main(["boom"]) == 2
    assert capsys.readouterr().err.splitlines() == ["o3dface boom: error: head.obj: no triangles could be read"]


def test_a_bug_is_not_swallowed(monkeypatch):
    import o3dface.errors as errors_module

    def bug(argv):
        raise KeyError("a bug")
    monkeypatch.setitem(cli.COMMANDS, ("bug",), ("o3dface.errors", "bug", ""))
    monkeypatch.setattr(errors_module, "bug", bug, raising=False)
    with pytest.raises(KeyError):
        cli.main(["bug"])
